"""A calm idle motion: slow, small sways around the rest pose, for when there is no motion.

Shown while the robots wait for the first generated motion and whenever compute falls
behind: each joint drifts around its rest position by at most `amplitude` rad (less on
joints with a small range), with its own slow period, faded in over the first seconds so
that it starts exactly at rest. Far inside every limit and cap.
"""

from __future__ import annotations

import numpy as np

from dyadbot.robot import RobotDescription


class IdleMotion:
    def __init__(self, robot: RobotDescription, amplitude: float = 0.04, seed: int = 0,
                 fade_in_s: float = 2.0):
        rng = np.random.default_rng(seed)
        j = robot.joints
        self.rest = np.array([x.rest for x in j])
        lo = np.array([x.lower for x in j]) + robot.retarget.soft_margin
        hi = np.array([x.upper for x in j]) - robot.retarget.soft_margin
        room = np.maximum(0.0, np.minimum(self.rest - lo, hi - self.rest))
        self.amp = np.minimum(amplitude, 0.5 * room)
        self.period = rng.uniform(4.0, 8.0, len(j))
        self.phase = rng.uniform(0, 2 * np.pi, len(j))
        self.fade_in_s = fade_in_s

    def __call__(self, t: float) -> np.ndarray:
        a = min(1.0, max(0.0, t / self.fade_in_s)) if self.fade_in_s > 0 else 1.0
        a = a * a * (3 - 2 * a)
        return self.rest + a * self.amp * (np.sin(2 * np.pi * t / self.period + self.phase)
                                           - np.sin(self.phase))
