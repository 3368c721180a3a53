"""Shared test fixtures. Only the servo hardware is ever replaced (by the byte-level emulator)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "osmesa")

REPO = Path(__file__).resolve().parents[1]
BEAT2_DIR = Path(os.environ.get("DYADBOT_BEAT2_DIR", REPO.parent / "shared" / "data" / "beat2_scott"))
BEAT2_NPZ = BEAT2_DIR / "2_scott_0_1_1.npz"
BEAT2_WAV = BEAT2_DIR / "2_scott_0_1_1.wav"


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
