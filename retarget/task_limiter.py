"""The causal limiter of a kinematics stage's task-space targets, one control sample at a time.

What the offline pipeline does to targets with look-ahead (`retarget.task_space`), done
causally for a stream: a velocity and acceleration cap per target that brakes in time
(`retarget.streaming.CausalCaps`), then the robot's `Workspace` (the targets' limits, the
stage's reach, the motors' ranges), which also solves the servo angles. The workspace comes
last, so what leaves the limiter is always reachable; the servo angles still go through the
joints' own caps (and on hardware through the bus's limiter).
"""

from __future__ import annotations

import numpy as np

from dyadbot.kinematics.stage import KinematicsSpec
from retarget.limits import soft_clamp


class TaskLimiter:
    """Task-space targets (n, K) → allowed targets and servo angles, state kept across calls."""

    def __init__(self, kin: KinematicsSpec, rate: float):
        from retarget.streaming import CausalCaps  # one module defines the causal caps

        self.kin = kin
        self.lower, self.upper = kin.array("lower"), kin.array("upper")
        self.margin = kin.array("soft_margin")
        self.caps = CausalCaps(kin.array("max_velocity"), kin.array("max_acceleration"), rate)
        self.limited = 0  # samples the workspace pulled back so far

    def reset(self, x: np.ndarray) -> None:
        """Start from targets `x` (K,), standing still (e.g. where a robot was read to be)."""
        x = np.asarray(x, dtype=float).copy()
        self.caps.q, self.caps.prev, self.caps.v = x, x.copy(), np.zeros_like(x)

    @property
    def position(self) -> np.ndarray | None:
        """The targets the caps last gave (before the workspace), None before the first sample."""
        return None if self.caps.q is None else self.caps.q.copy()

    @property
    def at_rest(self) -> bool:
        return bool(np.all(np.abs(self.caps.v) < 1e-9))

    def stopping_point(self) -> np.ndarray:
        """Where each target comes to a standstill braking at its acceleration cap from now,
        within its limits (aim at it with `hold` to brake)."""
        v, a = self.caps.v, self.caps.amax
        d = v * np.abs(v) / (2 * a) + v * self.caps.dt / 2
        return np.clip(self.caps.q + d, self.lower, self.upper)

    def hold(self, x: np.ndarray) -> None:
        """Aim next at `x` as a target that stands still (no feed-forward velocity from the
        jump to it): the caps then brake toward it."""
        self.caps.prev = np.asarray(x, dtype=float).copy()

    def run(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(targets, servo angles in the stage's joint order) for the samples `x`."""
        x = soft_clamp(np.atleast_2d(np.asarray(x, dtype=float)), self.lower, self.upper, self.margin)
        projection = self.kin.workspace.project(self.caps.run(x))
        self.limited += int(projection.limited.sum())
        return projection.targets, projection.joints
