"""Export: ONNX graphs match torch within 1e-4, manifest.json, int8, the export command."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from dyadbot.audio import FeatureStats  # noqa: E402
from dyadbot.cli.main import main  # noqa: E402
from dyadbot.errors import InputError  # noqa: E402
from dyadbot.modelformat.manifest import Manifest  # noqa: E402
from dyadbot.modelformat.parts import TOKEN_ORDER, VQ_STREAMS  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.export import export_model_dir  # noqa: E402
from dyadbot.training.loop import LoopSettings, train  # noqa: E402
from dyadbot.training.toy import toy_clips  # noqa: E402
from dyadbot.training.train_face import face_task, load_face  # noqa: E402
from dyadbot.training.train_vqvae import load_vqvae, vqvae_task  # noqa: E402

torch.set_num_threads(1)
TOL = 1e-4


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    clips = toy_clips(3, 6.0, seed=50, audio=True)
    cfg = load_config("tiny", ["vq.optim.steps=15", "face.optim.steps=15", "ckpt_every=15"])
    settings = LoopSettings.of(cfg, progress=False)
    for s in VQ_STREAMS:
        train(vqvae_task(cfg, clips, s), root / s, settings)
    train(face_task(cfg, clips), root / "face", settings)
    return root


@pytest.fixture(scope="module")
def model_dir(runs):
    out = runs.parent / "model"
    export_model_dir([runs / s for s in VQ_STREAMS] + [runs / "face"], out)
    return out


def _session(path):
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


@pytest.mark.parametrize("stream", VQ_STREAMS)
def test_vq_encoder_and_decoder_match_torch(stream, runs, model_dir):
    vq, _ = load_vqvae(runs / stream)
    rng = np.random.default_rng(5)
    for batch, frames in ((1, 4), (3, 40)):  # other shapes than at export time
        x = (vq.mean.numpy() + vq.std.numpy() * rng.normal(size=(batch, frames, vq.dim))).astype(np.float32)
        (idx,) = _session(model_dir / f"vq_{stream}_encoder.onnx").run(None, {"motion": x})
        np.testing.assert_array_equal(idx, vq.encode(torch.from_numpy(x)).numpy())
        (y,) = _session(model_dir / f"vq_{stream}_decoder.onnx").run(None, {"indices": idx})
        with torch.no_grad():
            want = vq.decode(torch.from_numpy(idx)).numpy()
        assert y.shape == (batch, frames, vq.dim)
        assert np.max(np.abs(y - want)) <= TOL


def test_face_regressor_matches_torch(runs, model_dir):
    model, ckpt = load_face(runs / "face")
    rng = np.random.default_rng(6)
    feats = rng.normal(size=(3, 70, model.in_dim)).astype(np.float32)
    ident = np.array([0, 1, len(ckpt.meta["identities"])], dtype=np.int64)
    (y,) = _session(model_dir / "face_regressor.onnx").run(None, {"features": feats, "identity": ident})
    with torch.no_grad():
        want = model(torch.from_numpy(feats), torch.from_numpy(ident)).numpy()
    assert np.max(np.abs(y - want)) <= TOL


def test_manifest_describes_the_model(model_dir):
    m = Manifest.load(model_dir)
    assert m.fps == 30.0 and m.window == 4 and m.n_expr == 10
    assert m.token_layout["order"] == list(TOKEN_ORDER) and m.token_layout["tokens_per_step"] == 5
    assert set(m.codebook_sizes) == set(VQ_STREAMS) and set(m.codebook_sizes.values()) == {32}
    assert len(m.graphs) == 11 and all(g["parity_max_abs"] <= TOL for g in m.graphs.values())
    stats = FeatureStats.from_dict(m.feature_normalisation)
    assert "mfcc" in stats.names and m.face["features"] == ["mfcc", "mel"]
    assert m.streams["listener_face"]["layout"][-1][0] == "expression"
    assert m.training["checkpoints"]["vqvae:speaker_body"]["step"] == 15
    assert "val_rec_l1" in m.training["metrics"]["vqvae:speaker_body"]
    raw = json.loads((model_dir / "manifest.json").read_text())
    assert raw["format"] == "dyadbot.model/1" and raw["format_version"] == 1


def test_int8_export_runs_close_to_float(runs, tmp_path, capsys):
    out = tmp_path / "model8"
    rc = main(["export", str(runs / "speaker_hands"), str(runs / "face"), "-o", str(out), "--int8"])
    assert rc == 0, capsys.readouterr().err
    m = Manifest.load(out)
    assert {g["quantization"] for g in m.graphs.values()} == {"int8-dynamic"}
    assert m.graphs["vq_speaker_hands_decoder"]["int8_max_abs"] < 1.0
    x = np.zeros((1, 8, m.streams["speaker_hands"]["dim"]), np.float32)
    (idx,) = _session(out / "vq_speaker_hands_encoder.onnx").run(None, {"motion": x})
    assert idx.shape == (1, 2)


def test_bad_exports_leave_nothing_behind(runs, tmp_path):
    with pytest.raises(InputError, match="give one per stream"):
        export_model_dir([runs / "face", runs / "face"], tmp_path / "m")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a readable dyadbot checkpoint"):
        export_model_dir([tmp_path / "junk.pt"], tmp_path / "m")
    assert not (tmp_path / "m").exists() and not list(tmp_path.glob(".m.*"))
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not a model folder"):
        export_model_dir([runs / "face"], tmp_path / "taken")


def test_code_parity_allows_near_ties_only(tmp_path):
    """Codes whose distances tie to float rounding may go either way; a real miss may not."""
    from dyadbot.training.export import VQEncoderGraph, code_mismatches, export_onnx
    from dyadbot.training.vqvae import MotionVQVAE

    cfg = load_config("tiny")
    vq = MotionVQVAE(12, cfg.vq).eval()
    rng = np.random.default_rng(0)
    with torch.no_grad():  # every code the same up to 1e-9: every latent is a near-tie
        vq.quantizer.codebook.copy_(torch.ones(cfg.vq.codebook_size, cfg.vq.code_dim)
                                    + 1e-9 * torch.randn(cfg.vq.codebook_size, cfg.vq.code_dim))
    motion = rng.normal(size=(2, 32, 12)).astype(np.float32)
    path = export_onnx(VQEncoderGraph(vq), (torch.from_numpy(motion),), tmp_path / "e.onnx",
                       ["motion"], ["indices"], {"motion": {0: "b", 1: "t"}})
    assert code_mismatches(path, vq, motion) == 0
    with torch.no_grad():  # now the codes are far apart, and a changed codebook is caught
        vq.quantizer.codebook.copy_(torch.randn(cfg.vq.codebook_size, cfg.vq.code_dim) * 3)
    assert code_mismatches(path, vq, motion) > 0
