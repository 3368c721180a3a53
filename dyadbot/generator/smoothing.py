"""Zero-phase smoothing of generated body and hand motion, window by window.

The chain samples one code per stream every window step, and successive sampled codes are
less coherent than a real person's: the decoded motion carries more fast motion than real
talkers' (speed/std 1.4-1.7x real for the head and elbows, docs/evaluation.md). A Gaussian
of `sigma` frames over the 6D body and hand columns takes that out and keeps the gestures:
on the real BEAT2 talker, the engine's sigma 2.5 brought the head's jitter ratio from 1.54
to 1.20 and cost 0.03 of its std ratio. The jaw and expressions are left alone (lip sync).

A listener gets a wider Gaussian (`listener_sigma`, the exact mode's 4 frames): the generated
listener's head wobbles at about twice a real listener's speed/std, and its wobbles were most
of its detected nods; at 4 frames its phrase-end nods stay and the wobble goes (nod lift
1.15 → 1.46, docs/evaluation.md "A calmer listener"). Which Gaussian a frame gets follows
that person's speaking flags, blended over the listener Gaussian's reach so that a turn
change is not a step.

The filter is centred, so a frame leaves `hold` = ceil(2·sigma) frames after it arrived
(the wider of the two Gaussians);
frames before the first and after the last repeat the edge frame. Every output frame is
the same weighted sum of the same input frames however the input is split into windows,
so streaming gives the offline bytes.
"""

from __future__ import annotations

import math

import numpy as np

from dyadbot.generator.buffers import FrameBuffer


def gaussian_weights(sigma: float) -> np.ndarray:
    """(2h+1,) weights of a Gaussian of `sigma` frames cut at ±ceil(2·sigma), summing to 1."""
    if sigma <= 0:
        return np.ones(1, np.float32)
    h = int(math.ceil(2.0 * sigma))
    k = np.arange(-h, h + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    return (w / w.sum()).astype(np.float32)


def _centred(w: np.ndarray, n: int) -> np.ndarray:
    """`w` padded with zeros on both sides to n (odd) weights."""
    pad = (n - len(w)) // 2
    return np.pad(w, (pad, pad))


class WindowSmoother:
    """Smooths columns [a, b) of (2, n, width) window features; the rest passes through.
    A person's listening frames get `listener_sigma` (None: the same `sigma`)."""

    def __init__(self, sigma: float, columns: tuple[int, int], width: int,
                 listener_sigma: float | None = None):
        listener_sigma = sigma if listener_sigma is None else listener_sigma
        for x in (sigma, listener_sigma):
            if not math.isfinite(x) or x < 0:
                raise ValueError(f"smoothing sigma must be >= 0 frames, got {x}")
        w, wl = gaussian_weights(sigma), gaussian_weights(listener_sigma)
        n = max(len(w), len(wl))
        self.w, self.wl = _centred(w, n), _centred(wl, n)
        self.two = listener_sigma != sigma
        self.hold = n // 2
        self.a, self.b = columns
        self.feats = FrameBuffer((2, width))
        self.speaking = FrameBuffer((2,), bool)
        self.speaker = FrameBuffer((), np.int64)
        self.emitted = 0

    def push(self, features: np.ndarray, speaking: np.ndarray, speaker: np.ndarray) -> None:
        """Frames in order: (2, n, width) features, (2, n) flags, (n,) speaker."""
        self.feats.append(np.swapaxes(features, 0, 1))
        self.speaking.append(np.asarray(speaking).T)
        self.speaker.append(speaker)

    def take(self, final: bool) -> tuple[int, np.ndarray, np.ndarray, np.ndarray] | None:
        """(start, features, speaking, speaker) of the frames that can leave now (all of
        them when `final`), or None."""
        end = self.feats.end if final else self.feats.end - self.hold
        a = self.emitted
        if end <= a:
            return None
        h, last = self.hold, self.feats.end - 1
        x = self.feats.get(a, end).copy()
        if h:
            lo, hi = max(a - h, self.feats.start), min(end + h, self.feats.end)
            src = self.feats.get(lo, hi)[:, :, self.a:self.b]
            rows = np.arange(a, end)
            acc = np.zeros((end - a, *src.shape[1:]), np.float32)
            if self.two:  # the listener's Gaussian, and how much each frame is listening
                acc_l = np.zeros_like(acc)
                listening = ~self.speaking.get(lo, hi)  # (frames, 2)
                share = np.zeros((end - a, 2, 1), np.float32)
            for j, (wj, wl) in enumerate(zip(self.w, self.wl, strict=True)):
                idx = np.clip(rows + j - h, 0, last) - lo
                acc += wj * src[idx]
                if self.two:
                    acc_l += wl * src[idx]
                    share[:, :, 0] += wl * listening[idx]
            x[:, :, self.a:self.b] = acc + share * (acc_l - acc) if self.two else acc
        out = (a, np.swapaxes(x, 0, 1).copy(), self.speaking.get(a, end).T.copy(),
               self.speaker.get(a, end).copy())
        self.emitted = end
        keep = end - 2 * h - 1
        for buf in (self.feats, self.speaking, self.speaker):
            buf.drop_before(keep)
        return out
