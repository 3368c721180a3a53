"""Where a kinematics stage may take its robot: the one set of limits every part uses.

A target vector is allowed when every target lies within its robot.toml limits and the
stage solves it to servo angles that are finite and at least `margin` inside every motor's
range. The stage's reach (what a Stewart platform can do with its rods and motors) lies
between the two and has no closed form, so `project` finds it: a target the stage cannot
reach is pulled straight back toward the rest pose, to the farthest point of that segment
that it can reach (bisection; the rest pose must be allowed). The retarget pipeline, the
streaming limiter and the MuJoCo check all ask the same `Workspace`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.kinematics.stage import KinematicsStage

BISECTIONS = 16  # steps of the bisection toward rest: 1/65536 of the distance


@dataclass(frozen=True)
class Projection:
    """Allowed targets, their servo angles and which rows had to be pulled back."""

    targets: np.ndarray  # (N, K)
    joints: np.ndarray  # (N, M)
    limited: np.ndarray  # (N,) bool: the stage could not reach the row as asked


@dataclass(frozen=True, eq=False)
class Workspace:
    """A stage with its targets' limits (K) and its motors' ranges (M), margins applied."""

    stage: KinematicsStage
    lower: np.ndarray  # (K,) target limits
    upper: np.ndarray
    rest: np.ndarray  # (K,) allowed rest targets
    joint_lower: np.ndarray  # (M,) motor ranges, the margin already taken off
    joint_upper: np.ndarray

    def allowed_joints(self, q: np.ndarray) -> np.ndarray:
        """(N,) whether each row of servo angles is finite and inside the motors' ranges."""
        q = np.atleast_2d(q)
        with np.errstate(invalid="ignore"):
            inside = (q >= self.joint_lower) & (q <= self.joint_upper)
        return np.isfinite(q).all(axis=1) & inside.all(axis=1)

    def project(self, x: np.ndarray) -> Projection:
        """The allowed targets nearest `x` along the way back to rest (module docstring)."""
        x = np.clip(np.atleast_2d(np.asarray(x, dtype=float)), self.lower, self.upper)
        q = self.stage.solve(x)
        bad = np.flatnonzero(~self.allowed_joints(q))
        for i in bad:
            x[i], q[i] = self._pull_back(x[i])
        limited = np.zeros(len(x), dtype=bool)
        limited[bad] = True
        return Projection(x, q, limited)

    def _pull_back(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = 0.0, 1.0  # fractions of the way from rest to x: lo is allowed, hi is not
        best = self.stage.solve(self.rest[None])[0]
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            q = self.stage.solve((self.rest + mid * (x - self.rest))[None])
            if self.allowed_joints(q)[0]:
                lo, best = mid, q[0]
            else:
                hi = mid
        return self.rest + lo * (x - self.rest), best
