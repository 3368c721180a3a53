"""Typed results of an evaluation: per role, the dyad, the corpus rules, per row."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

NAN = float("nan")


def _mean(values: list[float]) -> float:
    ok = [v for v in values if v is not None and math.isfinite(v)]
    return sum(ok) / len(ok) if ok else NAN


class _Averaged:
    @classmethod
    def average(cls, items: list):
        """Field-wise mean over seeds (NaNs ignored)."""
        return cls(**{f.name: _mean([getattr(i, f.name) for i in items]) for f in fields(cls)})


@dataclass
class RoleMetrics(_Averaged):
    """Metrics of one role (speaker or listener); NaN = not applicable."""

    fgd: float = NAN  # Fréchet distance of the FGD extractor's latent codes
    fd_pose: float = NAN  # Fréchet distance of upper-body + hand axis-angles (rad²)
    fd_vel: float = NAN  # ... of their frame-to-frame velocities ((rad/s)²)
    bc: float = NAN  # Beat Consistency (speaker)
    var_time: float = NAN  # rad
    var_seeds: float = NAN  # rad
    face_l2: float = NAN
    face_lvd: float = NAN
    ccc_body: float = NAN  # against the ground truth of the same role
    ccc_face: float = NAN


@dataclass
class DyadMetrics(_Averaged):
    tlcc_peak: float = NAN  # largest speaker→listener energy correlation over lags ±2 s
    tlcc_lag_s: float = NAN  # its lag (s; > 0: the listener follows)
    tlcc_zero: float = NAN  # the correlation at lag 0


@dataclass
class RuleMetrics(_Averaged):
    nod_hit: float = NAN  # share of phrase ends followed by a listener nod within 0.8 s
    nod_chance: float = NAN  # the same share for any listening frame
    nod_delay_s: float = NAN  # median phrase end → nod
    stroke_lift: float = NAN  # arm speed at the ground truth's stroke times / in-turn mean
    stroke_control: float = NAN  # the same 1 s after the strokes
    edit_effect_deg: float = NAN  # arm elevation: happy − sad (style or turns), degrees
    edit_high_deg: float = NAN
    edit_low_deg: float = NAN


@dataclass
class RowResult:
    label: str
    kind: str  # "reference", "baseline" or "model"
    description: str
    seeds: list[int]
    speaker: RoleMetrics
    listener: RoleMetrics
    dyad: DyadMetrics
    rules: RuleMetrics
    seconds: float = NAN  # mean generation time per clip and seed (models; NaN: all cached)
    per_seed: list[dict] = field(default_factory=list)  # each seed's own figures (JSON)

    def to_json(self) -> dict:
        return _clean(asdict(self))


@dataclass
class EvaluationResult:
    rows: list[RowResult]
    data: str
    clips: int
    seconds: float
    extractor: str
    settings: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def row(self, label: str) -> RowResult | None:
        return next((r for r in self.rows if r.label == label), None)

    def to_json(self) -> dict:
        return _clean({"data": self.data, "clips": self.clips, "seconds": self.seconds,
                       "extractor": self.extractor, "settings": self.settings,
                       "notes": self.notes, "rows": [r.to_json() for r in self.rows]})


def _clean(x):
    """NaN → None, so the JSON is standard."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x
