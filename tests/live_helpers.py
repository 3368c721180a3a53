"""Helpers for the live tests: synthetic voices, the shipped model, fast bus options."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyadbot.bus.play import PlayOptions
from dyadbot.bus.streamer import StreamSettings
from dyadbot.live.loop import LiveOptions

SR = 16000
MODEL = Path(__file__).resolve().parents[1] / "dyadbot" / "models" / "default"


def voice(seconds: float, f0: float = 140.0, amp: float = 0.3, seed: int = 0) -> np.ndarray:
    """A voiced, speech-like sound: harmonics of f0 with a 4 Hz syllable envelope."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SR)) / SR
    f = f0 * (1 + 0.05 * np.sin(2 * np.pi * 0.7 * t))
    phase = 2 * np.pi * np.cumsum(f) / SR
    x = sum(np.sin(k * phase) / k for k in range(1, 11))
    env = 0.55 + 0.45 * np.sin(2 * np.pi * 4 * t + rng.uniform(0, 6))
    ramp = np.minimum(1, np.minimum(t, t[-1] - t) / 0.02)
    return (amp * env * ramp * x / 2).astype(np.float32)


def conversation(seconds: float, parts: list[tuple[int, float, float]], seed: int = 0) -> np.ndarray:
    """(2, n) audio: person p's voice over [start, end) for each part, quiet noise elsewhere."""
    rng = np.random.default_rng(seed)
    out = rng.normal(0, 1e-3, (2, int(seconds * SR))).astype(np.float32)
    for k, (p, a, b) in enumerate(parts):
        v = voice(b - a, f0=120 + 60 * p, seed=seed + k)
        i = int(a * SR)
        out[p, i:i + v.size] += v[: out.shape[1] - i]
    return out


def fast_live(**kw) -> LiveOptions:
    # fault_after_s: the emulators are threads of the test process; a busy CI machine can
    # starve them for longer than the 0.15 s default that real buses get (0.6 s was once
    # not enough on a fresh CI machine, in the starved-generator test). No live test waits
    # for a read timeout to fault: the bus-fault test's servo reports an overload.
    play = PlayOptions(settings=StreamSettings(min_move_s=0.3, settle_s=0.2, fault_after_s=2.0),
                       status=False,
                       handle_signals=False, timeout_ms=3.0)
    kw.setdefault("note", lambda message: None)
    kw.setdefault("status", False)
    return LiveOptions(play=play, **kw)
