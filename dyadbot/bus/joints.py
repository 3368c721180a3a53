"""`JointMap`: a robot's joints as arrays, with calibrated radian ↔ tick conversion.

The conversion is robot.toml's (`JointSpec.to_ticks`): ticks = zero + direction · q ·
ticks_per_rev / 2π, with zero ticks and directions taken from the calibration file where
there is one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from dyadbot.robot import RobotDescription


@dataclass(frozen=True, eq=False)
class JointMap:
    robot: RobotDescription
    ids: tuple[int, ...]
    zero: np.ndarray  # ticks at 0 rad, per joint
    direction: np.ndarray  # +1 / -1
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    amax: np.ndarray
    rest: np.ndarray
    ticks_per_rev: int

    @classmethod
    def build(cls, robot: RobotDescription, zero: Mapping[str, int] | None = None,
              direction: Mapping[str, int] | None = None) -> JointMap:
        zero, direction = zero or {}, direction or {}
        js = robot.joints

        def arr(values) -> np.ndarray:
            return np.array(values, dtype=np.float64)

        return cls(robot, tuple(j.id for j in js), arr([zero.get(j.name, j.zero_ticks) for j in js]),
                   arr([direction.get(j.name, j.direction) for j in js]), arr([j.lower for j in js]),
                   arr([j.upper for j in js]), arr([j.max_velocity for j in js]),
                   arr([j.max_acceleration for j in js]), arr([j.rest for j in js]),
                   robot.servo.ticks_per_rev)

    @property
    def names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    @property
    def scale(self) -> float:
        return self.ticks_per_rev / (2 * math.pi)

    def to_ticks(self, q: Sequence[float] | np.ndarray) -> dict[int, int]:
        """Radians (joint order) → id → goal ticks."""
        ticks = np.rint(self.zero + self.direction * np.asarray(q, dtype=np.float64) * self.scale)
        return dict(zip(self.ids, (int(t) for t in ticks), strict=True))

    def to_radians(self, ticks: Mapping[int, int]) -> np.ndarray:
        """id → ticks → radians in joint order."""
        t = np.array([ticks[i] for i in self.ids], dtype=np.float64)
        return self.direction * (t - self.zero) / self.scale

    def joint_label(self, servo_id: int) -> str:
        return f"servo {servo_id} ({self.names[self.ids.index(servo_id)]})"

    def labels(self, ids) -> str:
        return ", ".join(self.joint_label(i) for i in sorted(ids))
