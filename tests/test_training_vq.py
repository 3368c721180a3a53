"""VQ-VAE side: 6D rotations, parts, the EMA quantiser's dead-code reset, training quality."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

torch = pytest.importorskip("torch")

from dyadbot import smplx_layout as L  # noqa: E402
from dyadbot.modelformat import rotation6d as R  # noqa: E402
from dyadbot.modelformat.parts import part_dim, part_features, write_part  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.curves import read_curve  # noqa: E402
from dyadbot.training.loop import LoopSettings  # noqa: E402
from dyadbot.training.quantizer import EMAQuantizer  # noqa: E402
from dyadbot.training.toy import toy_clips, toy_motion  # noqa: E402
from dyadbot.training.train_vqvae import load_vqvae, run  # noqa: E402

torch.set_num_threads(1)


def test_sixd_round_trip():
    rv = np.random.default_rng(0).normal(0, 1.0, (50, 3))
    sixd = R.rotvec_to_sixd(rv)
    np.testing.assert_allclose(R.sixd_to_rotvec(sixd), rv, atol=1e-9)
    np.testing.assert_allclose(R.sixd_to_matrix(sixd), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
    # any 6 numbers give a proper rotation
    m = R.sixd_to_matrix(np.random.default_rng(1).normal(size=(20, 6)))
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-9)


@pytest.mark.parametrize("part,n_expr,dim", [("body", 10, 6 * len(L.UPPER_BODY)),
                                             ("hands", 10, 6 * len(L.HANDS)),
                                             ("face", 10, 16), ("face", 100, 106)])
def test_part_features_round_trip(part, n_expr, dim):
    motion, _ = toy_motion(2.0, seed=3)
    poses, expr = motion.poses[0], motion.expressions[0]
    feats = part_features(poses, expr, part, n_expr)
    assert feats.shape == (motion.n_frames, dim) == (motion.n_frames, part_dim(part, n_expr))
    out_p, out_e = np.zeros_like(poses), np.zeros((motion.n_frames, 10))
    write_part(out_p, out_e, part, feats)
    from dyadbot.modelformat.parts import PART_JOINTS

    cols = L.pose_columns(PART_JOINTS[part])
    np.testing.assert_allclose(out_p[:, cols], poses[:, cols], atol=1e-5)
    assert not np.any(np.delete(out_p, cols, axis=1))
    if part == "face":
        np.testing.assert_allclose(out_e, expr, atol=1e-5)  # E=100 rows are zero-padded


def test_dead_codes_are_reset_from_batch_outputs():
    torch.manual_seed(0)
    q = EMAQuantizer(codebook_size=16, code_dim=4, decay=0.9, dead_after=5).train()
    x = torch.randn(8, 4, 32) * 0.1  # data near the origin
    q(x)  # initialises from the batch
    with torch.no_grad():  # send half of the codes far away: nothing will ever pick them
        q.codebook[8:] = 100.0
        q.ema_sum[8:] = 100.0
    resets = [q(torch.randn(8, 4, 32) * 0.1).resets for _ in range(8)]
    assert sum(resets) >= 8 and int(q.total_resets) == sum(resets)
    assert float(q.codebook[8:].abs().max()) < 1.0  # re-initialised from encoder outputs
    out = q(x)
    assert 1.0 <= float(out.perplexity) <= 16 and 0 < float(out.used_fraction) <= 1
    assert out.indices.shape == (8, 32) and out.quantized.shape == x.shape


def test_eval_mode_leaves_the_codebook_alone():
    q = EMAQuantizer(8, 3).train()
    q(torch.randn(2, 3, 10))
    q.eval()
    before = q.codebook.clone()
    q(torch.randn(2, 3, 10) + 5)
    assert torch.equal(before, q.codebook)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    cfg = load_config("tiny", ["vq.optim.steps=300", "val_every=100", "ckpt_every=300"])
    clips = toy_clips(5, 8.0, seed=10, audio=False)
    run_dir = tmp_path_factory.mktemp("vq") / "speaker_body"
    return run(cfg, clips, "speaker_body", run_dir, LoopSettings.of(cfg, progress=False)), run_dir


def test_tiny_vq_loss_falls_and_beats_mean_pose_on_held_out_motion(trained):
    result, run_dir = trained
    rows = read_curve(run_dir / "train.csv")
    assert rows[-1]["step"] == 300
    assert np.mean([r["loss"] for r in rows[-3:]]) < 0.85 * np.mean([r["loss"] for r in rows[:3]])
    val = result.val
    assert val["val_rec_l1"] < 0.85 * val["val_mean_pose_l1"], val
    assert (run_dir / "loss.png").stat().st_size > 1000


def test_codebook_usage_is_logged(trained):
    _, run_dir = trained
    rows = read_curve(run_dir / "train.csv")
    for key in ("perplexity", "used", "resets"):
        assert key in rows[0]
    assert all(1 <= r["perplexity"] <= 32 for r in rows)
    assert sum(r["resets"] for r in rows) > 0  # tiny data leaves codes unused: they get reset
    assert "val_perplexity" in read_curve(run_dir / "val.csv")[0]


def test_trained_vq_round_trips_through_codes(trained):
    _, run_dir = trained
    vq, ckpt = load_vqvae(run_dir)
    assert ckpt.meta["stream"] == "speaker_body" and ckpt.step == 300
    x = torch.randn(2, 32, vq.dim) * vq.std + vq.mean
    idx = vq.encode(x)
    assert idx.shape == (2, 8) and idx.dtype == torch.int64
    assert vq.decode(idx).shape == (2, 32, vq.dim)


def test_one_level_tokenizer_keeps_the_plain_state():
    """`vq.levels = 1` (every shipped model) has no residual codebooks: checkpoints of the
    plain tokenizer load unchanged and level 0 is the whole code."""
    from dyadbot.training.vqvae import MotionVQVAE

    cfg = load_config("tiny").vq
    vq = MotionVQVAE(12, cfg)
    assert not any(k.startswith("residual.") for k in vq.state_dict())
    x = torch.randn(2, 16, 12)
    levels = vq.encode_levels(x)
    assert levels.shape == (2, 16 // cfg.window, 1)
    assert torch.equal(levels[..., 0], vq.encode(x))
    assert torch.equal(vq.decode(levels), vq.decode(vq.encode(x)))


@pytest.fixture(scope="module")
def trained_residual(tmp_path_factory):
    """600 steps: at 300 the residual levels had barely started to help on a fresh install of
    2026-12-18 (held-out ratio 0.605 → 0.597 → 0.596, on the edge of the 3 % below; at 600:
    0.353 → 0.277 → 0.270)."""
    cfg = load_config("tiny", ["vq.optim.steps=600", "val_every=600", "ckpt_every=600",
                               "vq.levels=3"])
    clips = toy_clips(5, 8.0, seed=10, audio=False)
    run_dir = tmp_path_factory.mktemp("rvq") / "speaker_body"
    return run(cfg, clips, "speaker_body", run_dir, LoopSettings.of(cfg, progress=False)), run_dir


def test_each_residual_level_reconstructs_held_out_motion_better(trained_residual):
    result, run_dir = trained_residual
    val = result.val
    # decoded from its first 1, 2 and all 3 levels: each level takes error away
    assert val["val_ratio"] < val["val_ratio_l2"] < val["val_ratio_l1"], val
    assert val["val_ratio"] < 0.97 * val["val_ratio_l1"], val
    rows = read_curve(run_dir / "train.csv")
    assert {"perplexity_l1", "perplexity_l2"} <= set(rows[-1])
    assert all(r["perplexity_l2"] > 1 for r in rows[-3:])  # the last level's codes are in use


def test_residual_tokenizer_round_trips_through_all_levels(trained_residual):
    _, run_dir = trained_residual
    vq, _ = load_vqvae(run_dir)
    x = torch.randn(2, 32, vq.dim) * vq.std + vq.mean
    codes = vq.encode_levels(x)
    assert codes.shape == (2, 8, 3) and int(codes.max()) < vq.cfg.codebook_size
    assert torch.equal(codes[..., 0], vq.encode(x))
    with torch.no_grad():
        assert torch.allclose(vq.decode(codes), vq(x).recon, atol=1e-5)  # decode = the forward pass
    with pytest.raises(ValueError, match="4 code levels given; this tokenizer has 3"):
        vq.decode(torch.zeros(1, 2, 4, dtype=torch.long))


def test_transformer_training_and_export_refuse_a_residual_tokenizer(trained_residual, tmp_path):
    """The chain reads one code a step: a residual tokenizer is refused in one line, never
    silently cut to its first level."""
    from dyadbot.errors import InputError
    from dyadbot.modelformat.parts import TOKEN_ORDER
    from dyadbot.training import checkpoint as ck
    from dyadbot.training.export import export_vqvae
    from dyadbot.training.train_transformer import load_vqs

    _, run_dir = trained_residual
    with pytest.raises(InputError, match=r"residual tokenizer \(vq.levels = 3\); the chain transformer"):
        load_vqs(dict.fromkeys(TOKEN_ORDER, run_dir))
    with pytest.raises(InputError, match="the exported model reads one code a step"):
        export_vqvae(ck.load(run_dir), tmp_path)
    assert not any(tmp_path.iterdir())


def test_fsq_rounds_each_dimension_to_its_levels_with_a_straight_through_gradient():
    from dyadbot.training.quantizer import FSQuantizer

    q = FSQuantizer(4, 5)
    z = torch.tensor([[[-9.0, -0.6, 0.0, 0.3, 9.0]] * 4], requires_grad=True)  # (1, 4, 5)
    out = q(z)
    assert out.indices.shape == (1, 5, 4)
    assert out.indices[0, :, 0].tolist() == [0, 1, 2, 3, 4]  # tanh·2 rounded, shifted to 0..4
    assert torch.allclose(out.quantized, q.lookup(out.indices))  # the values the codes name
    assert set(out.quantized.detach().unique().tolist()) <= {-1.0, -0.5, 0.0, 0.5, 1.0}
    out.quantized.sum().backward()
    assert (z.grad[0, 0, 1:4] > 0).all()  # straight through the rounding (tanh's slope)
    assert torch.equal(q.nearest(z.detach()[0].T), out.indices[0])
    with pytest.raises(ValueError, match="odd and >= 3"):
        FSQuantizer(4, 4)


@pytest.fixture(scope="module")
def trained_fsq(tmp_path_factory):
    cfg = load_config("tiny", ["vq.optim.steps=300", "val_every=300", "ckpt_every=300",
                               "vq.quantizer=fsq", "vq.fsq_levels=5"])
    clips = toy_clips(5, 8.0, seed=10, audio=False)
    run_dir = tmp_path_factory.mktemp("fsq") / "speaker_body"
    return run(cfg, clips, "speaker_body", run_dir, LoopSettings.of(cfg, progress=False)), run_dir


def test_fsq_tokenizer_trains_round_trips_and_exports_its_level_indices(trained_fsq, tmp_path):
    """A scalar-quantised tokenizer learns (beats the mean pose on held-out motion), its codes
    are code_dim level indices a step that decode to the forward pass, and its exported
    graphs give onnxruntime the same indices and motion (decision 26)."""
    from dyadbot.training import checkpoint as ck
    from dyadbot.training.export import export_vqvae, run_ort
    from dyadbot.training.train_vqvae import chain_tokenizer

    result, run_dir = trained_fsq
    assert result.val["val_rec_l1"] < 0.85 * result.val["val_mean_pose_l1"], result.val
    assert 1 < result.val["val_perplexity"] <= 5
    vq, _ = load_vqvae(run_dir)
    x = torch.randn(2, 32, vq.dim) * vq.std + vq.mean
    codes = vq.encode(x)
    assert codes.shape == (2, 8, vq.cfg.code_dim) and int(codes.min()) >= 0 and int(codes.max()) < 5
    with torch.no_grad():
        assert torch.allclose(vq.decode(codes), vq(x).recon, atol=1e-5)
    assert chain_tokenizer(vq, run_dir, "the chain transformer") is vq  # not refused
    part = export_vqvae(ck.load(run_dir), tmp_path)
    entry = part.section["streams"]["speaker_body"]
    assert (entry["code_dims"], entry["codebook_size"]) == (vq.cfg.code_dim, 5)
    got = run_ort(tmp_path / "vq_speaker_body_encoder.onnx", {"motion": x.numpy()})[0]
    assert np.array_equal(got, codes.numpy())
    motion = run_ort(tmp_path / "vq_speaker_body_decoder.onnx", {"indices": got})[0]
    with torch.no_grad():
        assert np.allclose(motion, vq.decode(codes).numpy(), atol=1e-4)


def test_fsq_with_residual_levels_is_a_config_error():
    from dyadbot.errors import InputError

    with pytest.raises(InputError, match="vq.levels > 1 .* needs vq.quantizer = 'ema'"):
        load_config("tiny", ["vq.quantizer=fsq", "vq.levels=2"])


def test_window_tokenizer_steps_overlap_only_their_neighbours():
    """`vq.arch = "window"`: a step's code reaches its own frames and half a window into each
    neighbour's, so steps blend at their boundaries."""
    from dyadbot.training.vqvae import MotionVQVAE

    cfg = load_config("tiny", ["vq.arch=window", "vq.quantizer=fsq", "vq.fsq_levels=5"]).vq
    vq = MotionVQVAE(12, cfg).eval()
    w = cfg.window
    x = torch.randn(2, 8 * w, 12)
    codes = vq.encode(x)
    assert codes.shape == (2, 8, cfg.code_dim)
    changed = codes.clone()
    changed[:, 3] = (changed[:, 3] + 1) % 5
    with torch.no_grad():
        diff = (vq.decode(changed) - vq.decode(codes)).abs().amax(dim=(0, 2))
    touched = torch.nonzero(diff > 1e-6).flatten().tolist()
    assert touched == list(range(3 * w - w // 2, 4 * w + w // 2))
