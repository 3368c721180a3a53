"""Voice normalisation: move a talker's long-term spectral envelope onto the training voices'.

A model trained on one set of voices (the synthetic corpus speaks with espeak-ng) hears a new
talker's timbre and microphone as a constant tilt of every log-mel frame it never saw in
training, and answers with stiller motion (docs/decisions.md, decision 22). The remedy is
the speech recogniser's cepstral mean normalisation, restricted to the envelope's *shape*:

- the reference is the mean log-mel of the training set's voiced frames (`FeatureStats`
  field `voiced_mel`, fitted with the other statistics);
- a talker's envelope is the mean log-mel of their voiced frames heard so far;
- each frame's mel gets (reference − talker) with the mean over bands taken out (loudness
  is left alone: the level is already varied in training and carries emphasis), times
  n / (n + `PRIOR_FRAMES`) for n voiced frames heard, so the first words are barely moved;
- the energy column is recomputed from the moved mel and the MFCCs move by the same offset
  in their DCT basis, so the row stays one consistent spectrum.

Frame f's offset uses frames up to f only: the result does not depend on how the input is
chunked, and live generation gets exactly what offline generation gets.
"""

from __future__ import annotations

import numpy as np
from scipy.fft import dct

from dyadbot.audio.stats import FeatureStats

PRIOR_FRAMES = 90.0  # voiced frames (3 s at 30 fps) after which half the offset applies
DB_PER_NEPER = 10.0 / np.log(10.0)  # MFCCs are taken of the dB mel; the mel column is ln


class VoiceNormaliser:
    """Offsets, in normalised units, that move one person's frames onto the reference voice."""

    def __init__(self, stats: FeatureStats, prior_frames: float = PRIOR_FRAMES):
        if stats.voiced_mel is None:
            raise ValueError("these feature statistics have no voiced_mel reference "
                             "(fitted before voice normalisation existed)")
        spans = {n: (a, b) for n, a, b in stats.layout}
        for need in ("mel", "voiced"):
            if need not in spans:
                raise ValueError(f"voice normalisation needs the {need!r} feature column(s)")
        self.stats, self.prior = stats, float(prior_frames)
        self.mel, self.voiced = spans["mel"], spans["voiced"][0]
        self.energy = spans.get("energy")
        self.mfcc = spans.get("mfcc")
        ref = np.asarray(stats.voiced_mel, np.float64)
        self.reference = ref - ref.mean()
        self.count = 0.0
        self.total = np.zeros(ref.size)

    def push(self, x: np.ndarray) -> np.ndarray:
        """(n, D) normalised rows in order → (n, D) float32 offsets to add to them."""
        x = np.asarray(x, np.float64)
        out = np.zeros(x.shape, np.float32)
        if not len(x):
            return out
        (a, b), s = self.mel, self.stats
        mel = x[:, a:b] * s.std[a:b] + s.mean[a:b]
        voiced = (x[:, self.voiced] > 0.5).astype(np.float64)
        count = self.count + np.cumsum(voiced)
        total = self.total + np.cumsum(mel * voiced[:, None], axis=0)
        self.count, self.total = float(count[-1]), total[-1].copy()
        heard = count > 0
        if not heard.any():
            return out
        shape = total[heard] / count[heard, None]
        shape -= shape.mean(axis=1, keepdims=True)
        weight = count[heard] / (count[heard] + self.prior)
        d = (self.reference - shape) * weight[:, None]  # (k, n_mels) in log-mel nepers
        out[heard, a:b] = d / s.std[a:b]
        if self.energy is not None:
            e = self.energy[0]
            moved = _log_norm(mel[heard] + d) - _log_norm(mel[heard])
            out[heard, e] = moved / s.std[e]
        if self.mfcc is not None:
            m0, m1 = self.mfcc
            shift = dct(DB_PER_NEPER * d, type=2, norm="ortho", axis=1)[:, :m1 - m0]
            out[heard, m0:m1] = shift / s.std[m0:m1]
        return out


def _log_norm(log_mel: np.ndarray) -> np.ndarray:
    """The energy feature: ln of the L2 norm of the linear mel spectrum, per row."""
    return 0.5 * np.logaddexp.reduce(2.0 * log_mel, axis=1)
