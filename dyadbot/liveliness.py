"""Per-part liveliness of SMPL-X motion: does it move like real people, part by part?

Parts (`PARTS`): neck+head, collars+shoulders, elbows, wrists, jaw, hands (all 30 finger
joints). For one person's poses (T, 165) axis-angle at `fps`, and optionally a boolean frame
mask (T,) such as the speaking frames, each part gets (`PartStats`):

- `std`: standard deviation over the masked frames of each axis-angle component, averaged
  over the part's joints and their 3 components (radians; population std, ddof = 0);
- `speed`: mean angular speed, rad/s: the mean over frame pairs and joints of
  ||rotvec[t+1] - rotvec[t]|| * fps, using only pairs whose two frames are both in the mask,
  so that the gap between two masked segments never counts as a jump;
- `speed_over_std` = speed / std, the "jitter" figure (1/s): real people measure about 4-6
  on BEAT2; jittery motion is much higher, slow drifting motion lower.

Whole-person figures (`Liveliness`), computed within each run of consecutive masked frames
and pooled over the runs:

- `stroke_rate`: gesture strokes per second, the peaks of the summed angular speed of both
  elbows and both wrists (rad/s) with height >= `STROKE_HEIGHT` and prominence >=
  `STROKE_PROMINENCE` (both 2 rad/s) at least `STROKE_SPACING` (0.3 s) apart. On the BEAT2
  clip the count barely changes for thresholds between 1.5 and 3 rad/s (1.5-1.3 strokes/s);
  below 1 rad/s tremor of still arms would start to count.
- `head_peak_rate`: nods per second, the local maxima of head pitch (head orientation
  relative to the pelvis, down positive, as `dyadbot.corpus.calibration.head_angles`) with a
  prominence above 3 degrees; on the whole BEAT2 clip this gives the corpus calibration's
  `head_pitch_peaks_per_s` (0.68).
- `head_bands`: the share of head pitch + yaw power in the bands `HEAD_BANDS` (0-0.5, 0.5-2,
  2-4, >4 Hz): Welch spectra (scipy.signal.welch, Hann windows of up to 8 s, mean removed per
  window) of each run at least 2 s long, integrated per band and weighted by the run's
  duration, then divided by the total. Shares sum to 1; they are NaN when no run is 2 s long
  or the head never moves.

Pooling (`LivelinessPool`, `pooled_liveliness`) keeps sufficient statistics, not per-clip
results: std is taken over the pooled masked frames of all clips (Chan's parallel variance),
speed over all valid frame pairs, rates over the pooled seconds. Pooling two clips therefore
equals computing on their concatenation with one unmasked frame between them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy.signal import find_peaks, welch

from dyadbot import smplx_layout as L
from dyadbot.corpus.calibration import head_angles
from dyadbot.errors import InputError


def _joints(*names: str) -> tuple[int, ...]:
    return tuple(L.joint_index(n) for n in names)


PARTS: Mapping[str, tuple[int, ...]] = MappingProxyType({
    "neck+head": _joints("neck", "head"),
    "collars+shoulders": _joints("left_collar", "right_collar", "left_shoulder", "right_shoulder"),
    "elbows": _joints("left_elbow", "right_elbow"),
    "wrists": _joints("left_wrist", "right_wrist"),
    "jaw": L.JAW,
    "hands": L.HANDS,
})
STROKE_JOINTS = PARTS["elbows"] + PARTS["wrists"]
STROKE_HEIGHT = 2.0  # rad/s, summed over the four joints
STROKE_PROMINENCE = 2.0  # rad/s
STROKE_SPACING = 0.3  # seconds between strokes, at least
NOD_PROMINENCE = math.radians(3.0)
HEAD_BANDS: tuple[tuple[str, float, float], ...] = (
    ("0-0.5 Hz", 0.0, 0.5), ("0.5-2 Hz", 0.5, 2.0), ("2-4 Hz", 2.0, 4.0), (">4 Hz", 4.0, math.inf),
)
SPECTRUM_MIN_SECONDS = 2.0
SPECTRUM_WINDOW_SECONDS = 8.0


# --- results ----------------------------------------------------------------------------------

def _number(x: float) -> float | None:
    """A float for JSON: NaN and infinities become null."""
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class PartStats:
    """Liveliness of one body part: pose std (rad) and mean angular speed (rad/s)."""

    std: float
    speed: float

    @property
    def speed_over_std(self) -> float:
        """The jitter figure (1/s); NaN for a part that never moves."""
        return self.speed / self.std if self.std > 0 else math.nan

    def to_json(self) -> dict:
        return {"std": _number(self.std), "speed": _number(self.speed),
                "speed_over_std": _number(self.speed_over_std)}


@dataclass(frozen=True)
class Liveliness:
    """Per-part statistics and whole-person figures of some (pooled, masked) motion."""

    parts: Mapping[str, PartStats]
    stroke_rate: float  # strokes per second
    head_peak_rate: float  # nods per second
    head_bands: Mapping[str, float]  # band label -> share of head pitch + yaw power
    frames: int  # masked frames used
    seconds: float  # their duration

    def to_json(self) -> dict:
        return {"parts": {k: v.to_json() for k, v in self.parts.items()},
                "stroke_rate": _number(self.stroke_rate), "head_peak_rate": _number(self.head_peak_rate),
                "head_bands": {k: _number(v) for k, v in self.head_bands.items()},
                "frames": self.frames, "seconds": self.seconds}


@dataclass(frozen=True)
class PartRatio:
    """One part of `a` against a reference `b`: std a/b and jitter (speed/std) a/b."""

    std_ratio: float
    jitter_ratio: float

    def to_json(self) -> dict:
        return {"std_ratio": _number(self.std_ratio), "jitter_ratio": _number(self.jitter_ratio)}


def _divide(a: float, b: float) -> float:
    return a / b if b > 0 and math.isfinite(a) and math.isfinite(b) else math.nan


def ratio(a: Liveliness, b: Liveliness) -> Mapping[str, PartRatio]:
    """Per-part std ratio a/b and jitter ratio (a.speed_over_std / b.speed_over_std)."""
    return MappingProxyType({
        name: PartRatio(_divide(pa.std, b.parts[name].std),
                        _divide(pa.speed_over_std, b.parts[name].speed_over_std))
        for name, pa in a.parts.items()
    })


# --- input checks -----------------------------------------------------------------------------

def _checked(poses, fps, mask, where: str) -> tuple[np.ndarray, float, np.ndarray]:
    """(T, 165) float poses, fps and a (T,) bool mask, or an InputError saying what is wrong."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != L.POSE_DIM:
        raise InputError(f"{where}: poses have shape {p.shape}; expected (T, {L.POSE_DIM}) axis-angles of one person")
    if not np.isfinite(p).all():
        first = tuple(int(i) for i in np.argwhere(~np.isfinite(p))[0])
        raise InputError(f"{where}: poses hold NaN or infinite values (first at frame {first[0]}, column {first[1]})")
    try:
        rate = float(fps)
    except (TypeError, ValueError):
        raise InputError(f"{where}: fps must be a number, got {fps!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"{where}: fps is {fps!r}; it must be a positive number")
    m = np.ones(p.shape[0], bool) if mask is None else np.asarray(mask)
    if m.shape != (p.shape[0],):
        raise InputError(f"{where}: mask has shape {m.shape}; expected ({p.shape[0]},), one flag per frame")
    if m.dtype != bool and not np.isin(m, (0, 1)).all():
        raise InputError(f"{where}: mask must hold booleans (or 0/1), one per frame")
    return p, rate, m.astype(bool)


# --- per-clip pieces --------------------------------------------------------------------------

def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D bool array."""
    edges = np.diff(np.concatenate(([0], flags.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def _band_energy(signals: np.ndarray, fps: float) -> np.ndarray:
    """Power of (2, n) signals in each of `HEAD_BANDS`, times the run's duration (rad² s)."""
    n = signals.shape[1]
    nperseg = min(n, round(SPECTRUM_WINDOW_SECONDS * fps))
    freqs, psd = welch(signals, fs=fps, nperseg=nperseg, detrend="constant")
    total = psd.sum(axis=0) * (freqs[1] - freqs[0])
    return np.array([total[(freqs >= lo) & (freqs < hi)].sum() for _, lo, hi in HEAD_BANDS]) * (n / fps)


@dataclass
class _Moments:
    """Count, mean and sum of squared deviations per column, combinable (Chan et al.)."""

    n: int
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray) -> _Moments:
        mean = x.mean(axis=0) if len(x) else np.zeros(x.shape[1])
        return cls(len(x), mean, ((x - mean) ** 2).sum(axis=0))

    def combine(self, other: _Moments) -> _Moments:
        n = self.n + other.n
        if other.n == 0 or self.n == 0:
            return other if self.n == 0 else self
        delta = other.mean - self.mean
        return _Moments(n, self.mean + delta * (other.n / n),
                        self.m2 + other.m2 + delta**2 * (self.n * other.n / n))


@dataclass(frozen=True)
class _Features:
    """What one person's clip contributes, computed once for any number of masks."""

    poses: np.ndarray  # (T, 165)
    fps: float
    speed: np.ndarray  # (T-1, 55) angular speed of each joint between frames t and t+1, rad/s
    arms: np.ndarray  # (T-1,) summed elbow + wrist speed
    head: np.ndarray  # (2, T) head pitch and yaw

    @classmethod
    def of(cls, poses: np.ndarray, fps: float) -> _Features:
        rv = L.as_joint_rotvecs(poses)
        d = np.diff(rv, axis=0)
        speed = np.sqrt(np.einsum("tjk,tjk->tj", d, d)) * fps
        return cls(poses, fps, speed, speed[:, STROKE_JOINTS].sum(axis=1),
                   head_angles(poses)[:, :2].T)


# --- pooling ----------------------------------------------------------------------------------

class LivelinessPool:
    """Accumulates clips (poses, fps, mask) into pooled liveliness; `result()` gives it.

    Only sufficient statistics are kept, so memory does not grow with the amount of motion."""

    def __init__(self) -> None:
        self._moments = _Moments(0, np.zeros(L.POSE_DIM), np.zeros(L.POSE_DIM))
        self._speed_sum = np.zeros(L.N_JOINTS)  # summed over valid pairs, rad/s
        self._pairs = 0
        self._strokes = 0
        self._nods = 0
        self._seconds = 0.0
        self._bands = np.zeros(len(HEAD_BANDS))

    @property
    def frames(self) -> int:
        """Masked frames added so far."""
        return self._moments.n

    @property
    def usable(self) -> bool:
        """Whether `result()` will succeed: 2+ masked frames and at least one valid pair."""
        return self.frames >= 2 and self._pairs >= 1

    def add(self, poses, fps: float, mask=None, where: str = "motion") -> None:
        """Add one person's clip; `mask` (T,) selects frames (default: all)."""
        p, rate, m = _checked(poses, fps, mask, where)
        self._accumulate(_Features.of(p, rate), m)

    def add_split(self, rest: LivelinessPool, poses, fps: float, mask, where: str = "motion") -> None:
        """Add the frames where `mask` is True to this pool and the others to `rest` (e.g.
        speaking and listening), computing the clip's angles and speeds once."""
        p, rate, m = _checked(poses, fps, mask, where)
        features = _Features.of(p, rate)
        self._accumulate(features, m)
        rest._accumulate(features, ~m)

    def _accumulate(self, f: _Features, m: np.ndarray) -> None:
        self._moments = self._moments.combine(_Moments.of(f.poses[m]))
        self._seconds += int(m.sum()) / f.fps
        pair_ok = m[:-1] & m[1:]
        self._speed_sum += f.speed[pair_ok].sum(axis=0)
        self._pairs += int(pair_ok.sum())
        spacing = max(1, round(STROKE_SPACING * f.fps))
        for a, b in _runs(pair_ok):
            peaks, _ = find_peaks(f.arms[a:b], height=STROKE_HEIGHT, prominence=STROKE_PROMINENCE, distance=spacing)
            self._strokes += peaks.size
        for a, b in _runs(m):
            self._nods += find_peaks(f.head[0, a:b], prominence=NOD_PROMINENCE)[0].size
            if b - a >= SPECTRUM_MIN_SECONDS * f.fps:
                self._bands += _band_energy(f.head[:, a:b], f.fps)

    def result(self, where: str = "motion") -> Liveliness:
        """The pooled figures; an InputError when fewer than 2 frames (or no pair) were masked."""
        if self.frames < 2:
            raise InputError(f"{where}: {self.frames} frame(s) selected; liveliness needs at least 2")
        if self._pairs < 1:
            raise InputError(f"{where}: no two consecutive frames selected; the speed needs at least one pair")
        col_std = np.sqrt(self._moments.m2 / self.frames)
        parts = {}
        for name, joints in PARTS.items():
            std = float(col_std[L.pose_columns(joints)].mean())
            speed = float(self._speed_sum[list(joints)].sum() / (self._pairs * len(joints)))
            parts[name] = PartStats(std, speed)
        total = self._bands.sum()
        shares = self._bands / total if total > 0 else np.full(len(HEAD_BANDS), math.nan)
        return Liveliness(MappingProxyType(parts), self._strokes / self._seconds, self._nods / self._seconds,
                          MappingProxyType({label: float(s) for (label, _, _), s in zip(HEAD_BANDS, shares, strict=True)}),
                          self.frames, self._seconds)


def liveliness(poses, fps: float, mask=None) -> Liveliness:
    """Liveliness of one person's poses (T, 165) at `fps`, over the frames where `mask` is True."""
    pool = LivelinessPool()
    pool.add(poses, fps, mask)
    return pool.result()


def pooled_liveliness(items: Iterable[tuple[np.ndarray, float, np.ndarray | None]]) -> Liveliness:
    """Liveliness of several clips (poses, fps, mask) pooled as one (see the module docstring)."""
    pool = LivelinessPool()
    for i, (poses, fps, mask) in enumerate(items):
        pool.add(poses, fps, mask, where=f"clip {i + 1}")
    return pool.result("pooled clips")
