"""Mixed precision (`--precision`): fp32 is the old path; bf16/fp16 autocast really runs, keeps
float32 weights and codebooks, and an fp16 run's loss scale survives a resume."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dyadbot.cli.train_commands import PRECISION_CHOICES  # noqa: E402
from dyadbot.training import checkpoint as ck  # noqa: E402
from dyadbot.training import precision  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.loop import LoopSettings, train  # noqa: E402
from dyadbot.training.toy import toy_clips  # noqa: E402
from dyadbot.training.train_face import face_task  # noqa: E402
from dyadbot.training.train_vqvae import vqvae_task  # noqa: E402

torch.set_num_threads(1)
CPU = torch.device("cpu")


@pytest.fixture(scope="module")
def clips():
    return toy_clips(3, 6.0, seed=21, audio=True)


def _cfg(steps: int = 8, ckpt_every: int = 1000):
    return load_config("tiny", [f"vq.optim.steps={steps}", f"face.optim.steps={steps}",
                                f"transformer.optim.steps={steps}", "log_every=4",
                                "val_every=1000", f"ckpt_every={ckpt_every}"])


def _token_task(cfg):
    from dyadbot.training.train_transformer import TokenClip, chain_config, token_task

    mcfg = chain_config(cfg, feature_dim=6, n_identities=2, codebook_size=8, n_mels=5)
    rng = np.random.default_rng(1)
    data = [TokenClip(rng.integers(0, 8, (12, 5)), rng.normal(size=(48, 6)).astype(np.float32),
                      rng.normal(size=(48, 5)).astype(np.float32), 1, 2) for _ in range(3)]
    return token_task(mcfg, cfg.transformer.optim, data)


def _task(kind, cfg, clips):
    if kind == "transformer":
        return _token_task(cfg)
    return vqvae_task(cfg, clips, "listener_body") if kind == "vqvae" else face_task(cfg, clips)


def test_auto_is_fp32_on_cpu_and_names_are_checked():
    assert precision.resolve("auto", CPU) == "fp32"
    assert precision.resolve("bf16", CPU) == "bf16"  # allowed on CPU: slow, but it runs
    with pytest.raises(precision.PrecisionError, match="fp32, bf16, fp16"):
        precision.resolve("fp8", CPU)
    assert PRECISION_CHOICES == precision.CHOICES  # the torch-free CLI list is the same
    amp = precision.Precision.of("fp32", CPU)
    assert not amp.mixed and amp.scaler is None and amp.state_dict() is None


@pytest.mark.parametrize("kind", ["vqvae", "face", "transformer"])
def test_bf16_autocast_trains_with_float32_weights(kind, clips, tmp_path):
    """bf16 changes the arithmetic (the weights differ from fp32's after a few steps), keeps
    every parameter and buffer (the EMA codebook too) float32, and the losses finite."""
    cfg = _cfg()
    runs = {}
    for name in ("fp32", "bf16"):
        settings = LoopSettings.of(cfg, progress=False, precision=name)
        runs[name] = train(_task(kind, cfg, clips), tmp_path / name, settings)
    a, b = runs["fp32"].model.state_dict(), runs["bf16"].model.state_dict()
    assert all(v.dtype != torch.bfloat16 for v in b.values())
    assert b.keys() == a.keys()
    floats = [k for k, v in a.items() if v.is_floating_point()]
    assert any(not torch.equal(a[k], b[k]) for k in floats)
    assert np.isfinite(runs["bf16"].metrics["loss"])
    assert abs(runs["bf16"].metrics["loss"] - runs["fp32"].metrics["loss"]) < 0.2 * runs["fp32"].metrics["loss"]
    if kind == "vqvae":
        assert b["quantizer.codebook"].dtype == torch.float32
        assert int(b["quantizer.initialised"])
    meta = (tmp_path / "bf16" / "meta.json").read_text()
    assert '"precision": "bf16"' in meta and '"precision"' not in (tmp_path / "fp32" / "meta.json").read_text()
    assert "scaler" not in torch.load(ck.latest(tmp_path / "bf16"), weights_only=True)


def test_fp32_checkpoints_have_no_scaler_and_fp16_resumes_exactly(clips, tmp_path):
    """fp16 checkpoints carry the GradScaler state; 6 steps + resume + 6 = 12 straight."""
    cfg = _cfg(steps=12, ckpt_every=6)
    settings = LoopSettings.of(cfg, progress=False, precision="fp16")
    straight = train(vqvae_task(cfg, clips, "speaker_hands"), tmp_path / "a", settings)
    saved = torch.load(tmp_path / "a" / "checkpoints" / "step_0000006.pt", weights_only=True)
    assert saved["scaler"]["scale"] > 0  # the loss scale, as GradScaler keeps it
    (tmp_path / "b" / "checkpoints").mkdir(parents=True)
    shutil.copy(tmp_path / "a" / "checkpoints" / "step_0000006.pt", tmp_path / "b" / "checkpoints")
    resumed = train(vqvae_task(cfg, clips, "speaker_hands"), tmp_path / "b", settings, resume=True)
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert ck.load(tmp_path / "b").scaler == ck.load(tmp_path / "a").scaler
    fp32 = train(vqvae_task(cfg, clips, "speaker_hands"), tmp_path / "c",
                 LoopSettings.of(cfg, progress=False, precision="fp32"))
    assert ck.load(fp32.checkpoint).scaler is None
    assert "scaler" not in torch.load(fp32.checkpoint, weights_only=True)
