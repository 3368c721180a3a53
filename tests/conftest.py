"""Shared test fixtures. Only the servo hardware is ever replaced (by the byte-level emulator)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "osmesa")

from beat2_data import BEAT2_NPZ  # noqa: E402


@pytest.fixture
def beat2_npz() -> Path:
    """The real BEAT2 clip kept outside the project (../shared/data); skips when absent."""
    if not BEAT2_NPZ.is_file():
        pytest.skip(f"real BEAT2 clip not found at {BEAT2_NPZ}")
    return BEAT2_NPZ


@pytest.fixture(autouse=True)
def _isolated_config(tmp_path_factory, monkeypatch):
    """Never read or write the developer's own ~/.config/dyadbot during tests."""
    monkeypatch.setenv("DYADBOT_CONFIG", str(tmp_path_factory.mktemp("config")))


@pytest.fixture(scope="session")
def view_run_folder(tmp_path_factory) -> Path:
    """A `dyadbot run` output folder (view_fixtures.make_run_folder), made once for the
    viewer's tests (test_view, test_view_page), which only read it."""
    from view_fixtures import make_run_folder

    return make_run_folder(tmp_path_factory.mktemp("view") / "run")


def build_tiny_model(root: Path, overrides: tuple[str, ...] = ()) -> Path:
    """VQ-VAEs, face regressor and transformer (tiny preset, a few steps, plus `overrides`)
    trained on toy clips into `root`, exported to root/model; returns `root`."""
    import torch

    from dyadbot.modelformat.parts import TOKEN_ORDER
    from dyadbot.training.config import load_config
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_face import face_task
    from dyadbot.training.train_transformer import run
    from dyadbot.training.train_vqvae import vqvae_task

    torch.set_num_threads(1)
    clips = toy_clips(3, 6.0, seed=5, audio=True)
    cfg = load_config("tiny", ["vq.optim.steps=30", "face.optim.steps=20",
                               "transformer.optim.steps=20", "transformer.block_size=40",
                               "log_every=10", "val_every=30", "ckpt_every=30", *overrides])
    settings = LoopSettings.of(cfg, progress=False)
    runs = {s: train(vqvae_task(cfg, clips, s), root / s, settings).run_dir for s in TOKEN_ORDER}
    face = train(face_task(cfg, clips), root / "face", settings).run_dir
    run(cfg, clips, root / "transformer", settings, vq_paths=runs)
    export_model_dir([*runs.values(), face, root / "transformer"], root / "model")
    return root


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """VQ-VAEs, face regressor and transformer (tiny preset, a few steps) → exported folder."""
    pytest.importorskip("torch")
    return build_tiny_model(tmp_path_factory.mktemp("tiny_model"))
