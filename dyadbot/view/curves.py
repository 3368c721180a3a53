"""Joint curves of the selected robot against its limits, as uPlot charts in the panel.

One small chart per joint (robot.toml order): the commanded position over the whole
timeline (blue), live also the present (measured) position (orange; NaN, drawn as a gap,
where nothing was measured), the joint's lower and upper limits (dashed red, as in
`sim.plot`'s PNG) and a dot at the current time. Curves are thinned to at most `MAX_POINTS`
samples (every k-th sample, plus the samples where each stretch's extremes fall, so a brief
touch of a limit still shows); the dot's series is rewritten at most `MARKER_HZ` times a
second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_POINTS = 600
MARKER_HZ = 4.0
POSITION_COLOUR, LIMIT_COLOUR, NOW_COLOUR = "#1f77b4", "#d62728", "#111111"
PRESENT_COLOUR = "#ff7f0e"


@dataclass(frozen=True, eq=False)
class JointCurve:
    """One joint's commanded positions (rad) over time (s), its limits, and where they were
    measured, its present positions at the same times (NaN where none was measured)."""

    robot: str
    joint: str
    t: np.ndarray
    q: np.ndarray
    lower: float
    upper: float
    present: np.ndarray | None = None  # None: not measured at all (a file, not live robots)

    @property
    def outside(self) -> bool:
        """Whether the command ever goes beyond a limit (1e-3 rad, as the check counts)."""
        return bool(np.any(self.q < self.lower - 1e-3) or np.any(self.q > self.upper + 1e-3))


class CurveShapeError(ValueError):
    """Present positions that do not pair up with the commanded ones (a caller's bug)."""

    def __init__(self, robot: str, commanded: tuple, present: tuple):
        super().__init__(f"{robot}: present positions of shape {present} do not match the commanded "
                         f"positions' {commanded}; give one present row (NaN where none was measured) "
                         "per commanded row, in robot.toml's joint order")


def thin(n: int, q: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most about `max_points` samples of n that keep each stretch's minimum
    and maximum of every column of q (N, J), sorted, first and last included."""
    if n <= max_points:
        return np.arange(n)
    stretches = max(1, max_points // 3)
    edges = np.linspace(0, n, stretches + 1).astype(int)
    keep = {0, n - 1}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= a:
            continue
        keep.add(a)
        block = q[a:b]
        keep.update((a + np.argmin(block, axis=0)).tolist())
        keep.update((a + np.argmax(block, axis=0)).tolist())
    return np.array(sorted(keep))


def joint_curves(times: np.ndarray, positions: np.ndarray, robot,
                 present: np.ndarray | None = None) -> list[JointCurve]:
    """The curves of one robot: commanded `positions` (N, J) in robot.toml order at `times`
    (s), and, where given, the `present` positions (N, J; NaN where none was measured)
    measured at the same times. Thinning keeps the extremes of both."""
    if present is not None and present.shape != positions.shape:
        raise CurveShapeError(robot.name, positions.shape, present.shape)
    both = positions if present is None else np.hstack([positions, np.where(np.isnan(present), positions, present)])
    idx = thin(len(times), both)
    return [JointCurve(robot.name, j.name, times[idx], positions[idx, k], j.lower, j.upper,
                       None if present is None else present[idx, k])
            for k, j in enumerate(robot.joints)]



def marker(curve: JointCurve, t: float) -> np.ndarray:
    """The dot's series: NaN but at the sample nearest t (uPlot draws no line through NaN)."""
    y = np.full(len(curve.t), np.nan)
    k = int(np.clip(np.searchsorted(curve.t, t), 0, len(curve.t) - 1))
    if k > 0 and abs(curve.t[k - 1] - t) < abs(curve.t[k] - t):
        k -= 1
    y[k] = curve.q[k]
    return y


def series_data(curve: JointCurve, t: float) -> tuple[np.ndarray, ...]:
    """One chart's data: time, commanded, present (when measured), lower, upper, the dot."""
    ones = np.ones(len(curve.t))
    present = () if curve.present is None else (curve.present,)
    return (curve.t, curve.q, *present, curve.lower * ones, curve.upper * ones, marker(curve, t))


def series_styles(curve: JointCurve) -> tuple[dict, ...]:
    """uPlot's series options, in `series_data`'s order."""
    present = () if curve.present is None else (
        {"label": "present", "stroke": PRESENT_COLOUR, "width": 1.5},)
    return ({"label": "t (s)"},
            {"label": "commanded", "stroke": POSITION_COLOUR, "width": 1.5},
            *present,
            {"label": "lower", "stroke": LIMIT_COLOUR, "width": 1, "dash": (4, 4)},
            {"label": "upper", "stroke": LIMIT_COLOUR, "width": 1, "dash": (4, 4)},
            {"label": "now", "stroke": NOW_COLOUR, "width": 0,
             "points": {"show": True, "size": 7, "fill": NOW_COLOUR}})


class CurvePanel:
    """The charts of one robot in a GUI container; `show_time(t)` moves the dots."""

    def __init__(self, gui, curves: list[JointCurve], t: float = 0.0):
        self.gui = gui
        self.curves = curves
        self.handles = []
        for c in curves:
            pad = 0.08 * (c.upper - c.lower)
            values = c.q if c.present is None else np.concatenate([c.q, c.present[~np.isnan(c.present)]])
            lo = min(c.lower, float(values.min())) - pad
            hi = max(c.upper, float(values.max())) + pad
            title = f"{c.joint} (rad){'  — beyond a limit!' if c.outside else ''}"
            self.handles.append(gui.add_uplot(
                data=series_data(c, t), series=series_styles(c),
                title=title, scales={"x": {"time": False}, "y": {"range": (lo, hi)}},
                legend={"show": False}, aspect=2.6))
        self._shown_t = t

    def show_time(self, t: float) -> None:
        for c, h in zip(self.curves, self.handles, strict=True):
            h.data = series_data(c, t)
        self._shown_t = t

    def remove(self) -> None:
        for h in self.handles:
            h.remove()
        self.handles = []
