"""Variance restoration: give generated body and hand motion the spread of real motion.

The VQ decoders are trained with an L1 loss and the chain picks likely codes, so decoded
motion sits closer to the average pose than the people it learned from: on clips the model
never saw, the speaker's head, shoulders and elbows move about half as far as the people
did and the wrists a quarter (docs/evaluation.md, "Variance restoration"). This is the
over-smoothing that statistical speech synthesis answers with global-variance
compensation; here it is the same idea in its simplest form. `dyadbot variance` generates
from clips with known motion and measures, per role and per 6D feature column of the body
and hands, the ratio of the real motion's std to the generated one's; the engine then
scales every emitted frame's deviation from the generated mean by that gain:

    out = centre + gain * (features - centre)

It is a per-frame linear map (after decoding, before smoothing), so offline and streaming
still give the same bytes, it adds no latency, and speed/std (jitter) is unchanged. Gains
are clipped to [1, cap]: restoration never damps a column, and a column the model barely
moves is not blown up past `cap`. The engine's role-swap re-encoding sees the model's own
motion, not the scaled one. The gains live in the model's manifest (`variance`); a model
without them generates as before, and `GenerationSettings(variance=False)` turns them off.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from dyadbot.errors import InputError

ROLES = ("speaker", "listener")
PARTS = ("body", "hands")
DEFAULT_CAP = 4.0
MIN_FRAMES = 300  # frames per role a calibration needs (10 s at 30 fps)


@dataclass(frozen=True)
class VarianceGain:
    """Per role: centre and gain of each engine feature column (1 and 0 where untouched)."""

    centre: dict[str, np.ndarray]  # role → (width,) float32
    gain: dict[str, np.ndarray]  # role → (width,) float32

    def apply(self, features: np.ndarray, speaker: np.ndarray) -> np.ndarray:
        """(2, n, width) features of both people, (n,) who holds the speaker role → scaled."""
        out = np.array(features, np.float32, copy=True)
        for p in range(out.shape[0]):
            is_speaker = np.asarray(speaker) == p
            for role, rows in (("speaker", is_speaker), ("listener", ~is_speaker)):
                if rows.any():
                    c, g = self.centre[role], self.gain[role]
                    out[p, rows] = c + g * (out[p, rows] - c)
        return out


def stream_of(role: str, part: str) -> str:
    return f"{role}_{part}"


def from_manifest(section: dict | None, spans: dict[str, tuple[int, int]], width: int,
                  where: str = "manifest.json") -> VarianceGain | None:
    """The manifest's `variance` section laid out on the engine's columns (None: no section)."""
    if not section:
        return None
    centre = {r: np.zeros(width, np.float32) for r in ROLES}
    gain = {r: np.ones(width, np.float32) for r in ROLES}
    try:
        streams = section["streams"]
        for role in ROLES:
            for part in PARTS:
                entry = streams.get(stream_of(role, part))
                if entry is None:
                    continue
                a, b = spans[part]
                c = np.asarray(entry["centre"], np.float32)
                g = np.asarray(entry["gain"], np.float32)
                if c.shape != (b - a,) or g.shape != (b - a,):
                    raise ValueError(f"{stream_of(role, part)} has {c.size}/{g.size} values, "
                                     f"the stream {b - a} columns")
                if not (np.isfinite(c).all() and np.isfinite(g).all()) or (g <= 0).any():
                    raise ValueError(f"{stream_of(role, part)} has non-finite or non-positive gains")
                centre[role][a:b], gain[role][a:b] = c, g
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise InputError(f"{where}: unusable 'variance' section ({e}); run `dyadbot variance` "
                         "again on the model") from None
    return VarianceGain(centre, gain)


class VarianceMeter:
    """Generated and real features per role, pooled over clips; `section()` makes the gains."""

    def __init__(self, spans: dict[str, tuple[int, int]]):
        self.spans = spans
        self.gen: dict[str, list[np.ndarray]] = {r: [] for r in ROLES}
        self.real: dict[str, list[np.ndarray]] = {r: [] for r in ROLES}

    def add(self, generated: np.ndarray, real: np.ndarray, speaker: np.ndarray) -> None:
        """(2, n, width) generated and real features of the same frames; (n,) speaker."""
        n = min(generated.shape[1], real.shape[1], len(speaker))
        for p in range(2):
            is_speaker = np.asarray(speaker[:n]) == p
            for role, rows in (("speaker", is_speaker), ("listener", ~is_speaker)):
                self.gen[role].append(np.asarray(generated[p, :n][rows], np.float64))
                self.real[role].append(np.asarray(real[p, :n][rows], np.float64))

    def frames(self, role: str) -> int:
        return int(sum(len(x) for x in self.gen[role]))

    def section(self, cap: float, source: str, clips: int) -> dict:
        """The manifest's `variance` section: gains clip(std real / std generated, 1, cap)."""
        if not cap >= 1.0:
            raise InputError(f"--cap must be >= 1, got {cap:g}")
        streams, report = {}, {}
        for role in ROLES:
            if self.frames(role) < MIN_FRAMES:
                raise InputError(f"calibration has {self.frames(role)} {role} frames; it needs at "
                                 f"least {MIN_FRAMES} (give more or longer clips with both people)")
            gen, real = np.concatenate(self.gen[role]), np.concatenate(self.real[role])
            for part in PARTS:
                a, b = self.spans[part]
                g_std, r_std = gen[:, a:b].std(axis=0), real[:, a:b].std(axis=0)
                # a column neither moves (a fixed 6D entry) keeps gain 1
                ratio = np.where(g_std > 1e-6, r_std / np.maximum(g_std, 1e-6), 1.0)
                gain = np.clip(ratio, 1.0, cap)
                streams[stream_of(role, part)] = {
                    "centre": [round(float(v), 6) for v in gen[:, a:b].mean(axis=0)],
                    "gain": [round(float(v), 4) for v in gain]}
                report[stream_of(role, part)] = {
                    "median_ratio": round(float(np.median(ratio)), 3),
                    "median_gain": round(float(np.median(gain)), 3),
                    "capped_columns": int((ratio > cap).sum())}
        return {"source": source, "clips": clips, "cap": cap,
                "frames": {r: self.frames(r) for r in ROLES}, "report": report, "streams": streams}


def describe(section: dict) -> Iterable[str]:
    """One line per stream of a `variance` section, for the command's output."""
    for name, r in section.get("report", {}).items():
        yield (f"{name:16s} real/generated std median {r['median_ratio']:.2f}, gain median "
               f"{r['median_gain']:.2f}, {r['capped_columns']} column(s) at the cap")
