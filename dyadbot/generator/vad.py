"""Per-channel voice activity from frame energy and voicing: hysteresis, minimum durations.

Causal with a fixed decision delay, so the same object gives the same answer offline (all
frames at once) and streaming (chunk by chunk). Per frame and channel:

- a noise floor follows the energy down at once and up by `floor_rise` per frame;
- speech switches on when the energy is `on_margin` above the floor, a voiced frame was seen
  in the last `voiced_hold` frames, and the channel is not more than `bleed_margin` below the
  other channel (cross-talk from the other person's microphone); it stays on while the energy
  is `off_margin` above the floor;
- pauses shorter than `min_off` frames are filled, then speech shorter than `min_on`
  frames is dropped. Decisions come out at most `delay` = min_on + min_off frames late.
Energy is `AudioFeatures.energy` (ln of the mel power norm; digital silence ≈ −9.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class VadSettings:
    floor_init: float = -6.0
    floor_rise: float = 0.005
    on_margin: float = 3.0
    off_margin: float = 1.5
    bleed_margin: float = 2.3  # ≈ 10 dB
    voiced_hold: int = 3
    min_on: int = 6  # 0.2 s at 30 fps
    min_off: int = 9  # 0.3 s

    @property
    def delay(self) -> int:
        """Most frames a decision comes late."""
        return self.min_on + self.min_off


class _Smoother:
    """Minimum-duration filter over a 0/1 stream, with a bounded decision delay."""

    def __init__(self, min_on: int, min_off: int):
        self.min_on, self.min_off = min_on, min_off
        self.cur = False
        self.pending: list[bool] = []

    def push(self, raw: np.ndarray, final: bool = False) -> list[bool]:
        self.pending.extend(bool(x) for x in raw)
        out: list[bool] = []
        p = self.pending
        i = 0
        while i < len(p):
            if p[i] == self.cur:
                out.append(self.cur)
                i += 1
            elif self.cur:  # a pause: long enough to end the speech?
                run = 0
                while i + run < len(p) and not p[i + run] and run < self.min_off:
                    run += 1
                if run >= self.min_off or (final and i + run == len(p)):
                    self.cur = False
                elif i + run < len(p):
                    out.extend([True] * run)  # a short pause inside speech
                    i += run
                else:
                    break
            else:  # speech starts: does it last min_on frames (pauses < min_off inside)?
                j, last, decided = i, i, None
                while j < len(p):
                    if p[j]:
                        last = j
                        if last - i + 1 >= self.min_on:
                            decided = True
                            break
                    elif j - last >= self.min_off:
                        decided = False
                        break
                    j += 1
                if decided is None and not final:
                    break
                if decided:
                    self.cur = True
                else:
                    out.extend([False] * (last - i + 1))
                    i = last + 1
        self.pending = p[i:]
        return out


class VoiceActivity:
    """Speaking flags of several channels from their energy and voicing, frame by frame."""

    def __init__(self, n_channels: int, settings: VadSettings | None = None):
        self.s = settings or VadSettings()
        self.n = n_channels
        self.floor = np.full(n_channels, self.s.floor_init)
        self.on = np.zeros(n_channels, bool)
        self.since_voiced = np.full(n_channels, 10**9)
        self.smooth = [_Smoother(self.s.min_on, self.s.min_off) for _ in range(n_channels)]
        self.ready: list[list[bool]] = [[] for _ in range(n_channels)]

    def push(self, energy: np.ndarray, voiced: np.ndarray, final: bool = False) -> np.ndarray:
        """(C, n) energy and voicing → (C, m) decided flags (m ≤ frames pushed so far)."""
        energy = np.asarray(energy, np.float64).reshape(self.n, -1)
        voiced = np.asarray(voiced).reshape(self.n, -1) > 0.5
        s = self.s
        raw = np.zeros(energy.shape, bool)
        for f in range(energy.shape[1]):
            e = energy[:, f]
            self.floor = np.minimum(e, self.floor + s.floor_rise)
            self.since_voiced = np.where(voiced[:, f], 0, self.since_voiced + 1)
            loudest = e.max()
            start = ((e > self.floor + s.on_margin) & (self.since_voiced < s.voiced_hold)
                     & (e >= loudest - s.bleed_margin))
            keep = e > self.floor + s.off_margin
            self.on = np.where(self.on, keep, start)
            raw[:, f] = self.on
        for c, sm in enumerate(self.smooth):
            self.ready[c].extend(sm.push(raw[c], final))
        m = min(len(r) for r in self.ready)
        out = np.array([r[:m] for r in self.ready], bool).reshape(self.n, m)
        self.ready = [r[m:] for r in self.ready]
        return out
