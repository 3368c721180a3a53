"""Joint curves of the selected robot against its limits, as uPlot charts in the panel.

One small chart per joint (robot.toml order): the commanded position over the whole
timeline (blue), the joint's lower and upper limits (dashed red, as in `sim.plot`'s PNG)
and a dot at the current time. Curves are thinned to at most `MAX_POINTS` samples (every
k-th sample, plus the samples where each stretch's extremes fall, so a brief touch of a
limit still shows); the dot's series is rewritten at most `MARKER_HZ` times a second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_POINTS = 600
MARKER_HZ = 4.0
POSITION_COLOUR, LIMIT_COLOUR, NOW_COLOUR = "#1f77b4", "#d62728", "#111111"


@dataclass(frozen=True, eq=False)
class JointCurve:
    """One joint's commanded positions (rad) over time (s) and its limits."""

    robot: str
    joint: str
    t: np.ndarray
    q: np.ndarray
    lower: float
    upper: float

    @property
    def outside(self) -> bool:
        """Whether the command ever goes beyond a limit (1e-3 rad, as the check counts)."""
        return bool(np.any(self.q < self.lower - 1e-3) or np.any(self.q > self.upper + 1e-3))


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


def joint_curves(times: np.ndarray, positions: np.ndarray, robot) -> list[JointCurve]:
    """The curves of one robot: `positions` (N, J) in robot.toml order at `times` (s)."""
    idx = thin(len(times), positions)
    return [JointCurve(robot.name, j.name, times[idx], positions[idx, k], j.lower, j.upper)
            for k, j in enumerate(robot.joints)]


def marker(curve: JointCurve, t: float) -> np.ndarray:
    """The dot's series: NaN but at the sample nearest t (uPlot draws no line through NaN)."""
    y = np.full(len(curve.t), np.nan)
    k = int(np.clip(np.searchsorted(curve.t, t), 0, len(curve.t) - 1))
    if k > 0 and abs(curve.t[k - 1] - t) < abs(curve.t[k] - t):
        k -= 1
    y[k] = curve.q[k]
    return y


class CurvePanel:
    """The charts of one robot in a GUI container; `show_time(t)` moves the dots."""

    def __init__(self, gui, curves: list[JointCurve], t: float = 0.0):
        self.gui = gui
        self.curves = curves
        self.handles = []
        for c in curves:
            pad = 0.08 * (c.upper - c.lower)
            lo = min(c.lower, float(c.q.min())) - pad
            hi = max(c.upper, float(c.q.max())) + pad
            ones = np.ones(len(c.t))
            title = f"{c.joint} (rad){'  — beyond a limit!' if c.outside else ''}"
            self.handles.append(gui.add_uplot(
                data=(c.t, c.q, c.lower * ones, c.upper * ones, marker(c, t)),
                series=({"label": "t (s)"},
                        {"label": "position", "stroke": POSITION_COLOUR, "width": 1.5},
                        {"label": "lower", "stroke": LIMIT_COLOUR, "width": 1, "dash": (4, 4)},
                        {"label": "upper", "stroke": LIMIT_COLOUR, "width": 1, "dash": (4, 4)},
                        {"label": "now", "stroke": NOW_COLOUR, "width": 0,
                         "points": {"show": True, "size": 7, "fill": NOW_COLOUR}}),
                title=title, scales={"x": {"time": False}, "y": {"range": (lo, hi)}},
                legend={"show": False}, aspect=2.6))
        self._shown_t = t

    def show_time(self, t: float) -> None:
        for c, h in zip(self.curves, self.handles, strict=True):
            ones = np.ones(len(c.t))
            h.data = (c.t, c.q, c.lower * ones, c.upper * ones, marker(c, t))
        self._shown_t = t

    def remove(self) -> None:
        for h in self.handles:
            h.remove()
        self.handles = []
