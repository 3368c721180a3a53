"""ONNX export of the chain generator: onnxruntime matches torch within 1e-4 for the style
and audio encoders and the transformer step, and KV-cache stepping in onnxruntime matches a
full torch forward pass; int8 dynamic quantisation runs."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from dyadbot.training.encoders import ConditionConfig  # noqa: E402
from dyadbot.training.export_transformer import (  # noqa: E402
    export_generator,
    manifest_entry,
    quantize_int8,
)
from dyadbot.training.transformer import N_STREAMS, VARIANTS, ChainConfig, ChainGenerator  # noqa: E402

torch.set_num_threads(1)
TOL = 1e-4
COND = ConditionConfig(feature_dim=10, n_mels=6, lookahead_frames=2, audio_width=16,
                       audio_dilations=(1, 2), style_width=8, style_dim=8, style_window_steps=3,
                       n_identities=3, identity_dim=4)


def model_of(variant: str) -> ChainGenerator:
    cfg = ChainConfig(n_layers=2, n_heads=2, d_model=32, block_steps=8,
                      codebook_sizes=(9, 8, 7, 8, 9), dropout=0.0, variant=variant,
                      condition=COND)
    torch.manual_seed(3)
    model = ChainGenerator(cfg).eval()
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.2)
    return model


@pytest.fixture(scope="module", params=list(VARIANTS))
def exported(request, tmp_path_factory):
    model = model_of(request.param)
    files = export_generator(model, tmp_path_factory.mktemp(request.param))
    sessions = {"style": ort.InferenceSession(str(files.style)),
                "audio": ort.InferenceSession(str(files.audio)),
                "steps": [ort.InferenceSession(str(p)) for p in files.steps]}
    return model, files, sessions


def data(steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    feats = rng.normal(size=(2, 4 * steps, COND.feature_dim)).astype(np.float32)
    return feats, np.array([1, 3], np.int64), np.array([2, 0], np.int64)


def test_style_and_audio_encoders_match_torch(exported):
    model, _, s = exported
    feats, spk, lis = data(steps=7)
    mel = feats[..., :COND.n_mels]
    with torch.no_grad():
        style_t = model.style_encoder(torch.from_numpy(mel))
        style_o = s["style"].run(None, {"mel": mel})[0]
        assert np.abs(style_o - style_t.numpy()).max() < TOL
        for style in (style_t, style_t.mean(dim=1, keepdim=True)):  # per-step and clip-level
            ref = model.conditioner(torch.from_numpy(feats), style, torch.from_numpy(spk),
                                    torch.from_numpy(lis)).numpy()
            got = s["audio"].run(None, {"features": feats, "style": style.numpy(),
                                        "speaker_id": spk, "listener_id": lis})[0]
            assert got.shape == (2, 7, 32)
            assert np.abs(got - ref).max() < TOL


def test_step_graph_matches_torch_with_a_past(exported):
    model, _, s = exported
    net, sess = model.stages[-1], s["steps"][-1]
    c = net.cfg
    rng = np.random.default_rng(1)
    past = rng.normal(size=(2, c.n_layers, 2, c.n_heads, 6, c.head_dim)).astype(np.float32)
    tokens = rng.integers(0, c.vocab_size + 1, size=(2, 3)).astype(np.int64)
    cond = rng.normal(size=(2, 3, c.d_model)).astype(np.float32)
    feed = {"tokens": tokens, "position": np.array(6, np.int64), "cond": cond,
            "past_keys": past[0], "past_values": past[1]}
    got = sess.run(None, feed)
    with torch.no_grad():
        ref = net.step(*(torch.from_numpy(feed[k]) for k in
                         ("tokens", "position", "cond", "past_keys", "past_values")))
    for g, r in zip(got, ref, strict=True):
        assert g.shape == tuple(r.shape)
        assert np.abs(g - r.numpy()).max() < TOL
    assert got[1].shape[3] == 9


def ort_schedule(model: ChainGenerator, sessions, codes: np.ndarray, cond: np.ndarray):
    """The runtime's teacher-forced loop in numpy: per step, stage and slot, one token."""
    cfg = model.cfg
    b, steps, _ = codes.shape
    out: dict[int, list[np.ndarray]] = {}
    for net, sess in zip(model.stages, sessions, strict=True):
        shape = (cfg.n_layers, b, cfg.n_heads, 0, cfg.head_dim)
        pk, pv = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
        for t in range(steps):
            for k, slot in enumerate(net.layout.slots):
                if t - slot.lag < 0:
                    tok = np.full((b, 1), cfg.bos_id, np.int64)
                else:
                    tok = codes[:, t - slot.lag, slot.content:slot.content + 1] \
                        + cfg.offsets[slot.content]
                pos = np.array(t * net.layout.n_slots + k, np.int64)
                logits, pk, pv = sess.run(None, {"tokens": tok, "position": pos,
                                                 "cond": cond[:, t:t + 1], "past_keys": pk,
                                                 "past_values": pv})
                for s in slot.targets:
                    off, size = cfg.offsets[s], cfg.codebook_sizes[s]
                    out.setdefault(s, []).append(logits[:, 0, off:off + size])
    return {s: np.stack(v, axis=1) for s, v in out.items()}


def test_kv_cache_stepping_in_onnxruntime_matches_full_torch_pass(exported):
    model, _, s = exported
    steps = model.cfg.block_steps
    feats, spk, lis = data(steps, seed=2)
    rng = np.random.default_rng(2)
    codes = np.stack([rng.integers(0, k, size=(2, steps)) for k in model.cfg.codebook_sizes],
                     axis=-1).astype(np.int64)
    style = s["style"].run(None, {"mel": feats[..., :COND.n_mels]})[0]
    cond = s["audio"].run(None, {"features": feats, "style": style, "speaker_id": spk,
                                 "listener_id": lis})[0]
    got = ort_schedule(model, s["steps"], codes, cond)
    with torch.no_grad():
        ref = model(torch.from_numpy(codes), torch.from_numpy(feats), torch.from_numpy(spk),
                    torch.from_numpy(lis))
    assert sorted(got) == list(range(N_STREAMS))
    for k in range(N_STREAMS):
        assert np.abs(got[k] - ref[k].numpy()).max() < TOL, k


def test_manifest_entry_describes_the_graphs(exported):
    model, files, _ = exported
    entry = manifest_entry(model)
    assert [st["graph"] for st in entry["stages"]] == [p.name for p in files.steps]
    assert entry["bos_id"] == entry["vocab_size"] == sum(model.cfg.codebook_sizes)
    import json

    json.dumps(entry)  # JSON-ready


def test_int8_dynamic_quantisation_runs(exported, tmp_path):
    model, files, s = exported
    q = ort.InferenceSession(str(quantize_int8(files.steps[0], tmp_path / "q.onnx")))
    c = model.cfg
    shape = (c.n_layers, 1, c.n_heads, 0, c.head_dim)
    rng = np.random.default_rng(3)
    feed = {"tokens": rng.integers(0, c.vocab_size, size=(1, 5)).astype(np.int64),
            "position": np.array(0, np.int64),
            "cond": rng.normal(size=(1, 5, c.d_model)).astype(np.float32),
            "past_keys": np.zeros(shape, np.float32), "past_values": np.zeros(shape, np.float32)}
    ref, got = s["steps"][0].run(None, feed)[0], q.run(None, feed)[0]
    assert got.shape == ref.shape and np.all(np.isfinite(got))
    err = np.abs(got - ref).max() / np.abs(ref).max()
    assert err < 0.2, err


def test_clips_to_tokens_to_training_to_model_dir(tmp_path):
    """Toy dyadic clips → five (briefly trained) VQ-VAEs → tokens → transformer → export."""
    from dyadbot.modelformat.parts import TOKEN_ORDER
    from dyadbot.training.config import load_config
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_transformer import load_transformer, run
    from dyadbot.training.train_vqvae import vqvae_task

    clips = toy_clips(3, 6.0, seed=5, audio=True)
    cfg = load_config("tiny", ["vq.optim.steps=3", "transformer.optim.steps=6", "log_every=3",
                               "val_every=6", "ckpt_every=6"])
    settings = LoopSettings.of(cfg, progress=False)
    runs = {s: train(vqvae_task(cfg, clips, s), tmp_path / s, settings).run_dir
            for s in TOKEN_ORDER}
    result = run(cfg, clips, tmp_path / "transformer", settings, vq_paths=runs)
    assert result.step == 6 and "val_loss" in result.val
    model, c = load_transformer(tmp_path / "transformer")
    assert model.cfg.block_steps == cfg.transformer.block_size // 5
    assert c.meta["data"]["train_pairings"] >= 1
    manifest = export_model_dir([*runs.values(), tmp_path / "transformer"], tmp_path / "model")
    t = manifest.transformer
    assert t["stages"][0]["graph"] == "transformer_step"
    for name in ("style_encoder", "audio_encoder", "transformer_step"):
        assert manifest.graphs[name]["parity_max_abs"] <= TOL
        assert (tmp_path / "model" / manifest.graphs[name]["file"]).is_file()
