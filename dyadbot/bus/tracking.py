"""Tracking watchdog: a joint that stays far from its commanded position stops the robots.

Every good position read compares each joint's present position with the command of the
tick before (what the servo has been driven toward since). A servo that works keeps that
error small; how small follows from its dynamics (robot.toml's [servo] figures):

- holding against a load, at most stall torque / position gain — beyond it the position
  loop already gives all the torque it has (XL430 1.4/12 = 0.12 rad, STS3215 1.91/15 = 0.13);
- moving, it lags a moving goal by at most the joint's velocity cap × (SERVO_LAG_S, the
  servo's own response, + two control ticks: one until the goal is written, one until the
  reply is read) — 0.10 s at 100 Hz, e.g. 0.40 rad at 4 rad/s;
- plus MARGIN_RAD for encoder steps and gear backlash.

An error above that limit on every read for `persist_s` (0.2 s: one glitch or a stale reply
is not enough) means the joint is not following: its torque is off (another program, a power
dip), it is held or blocked, or something else drives it. Normal motion at the caps cannot
trip it: the limiter never commands more than the caps, and the servo-side caps are 1.25 ×.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SERVO_LAG_S = 0.08  # s: a servo's response to a moving goal (position loop and profile)
MARGIN_RAD = 0.05
PERSIST_S = 0.2


def tracking_limits(robot, vmax, dt: float) -> np.ndarray:
    """Per joint: the largest error a working servo of `robot` shows (rad), see above."""
    hold = robot.servo.stall_torque / robot.servo.position_gain
    return hold + MARGIN_RAD + np.asarray(vmax, dtype=float) * (SERVO_LAG_S + 2.0 * dt)


class TrackingWatchdog:
    def __init__(self, limits, persist_s: float = PERSIST_S):
        self.limits = [float(x) for x in limits]
        self.persist_s = float(persist_s)
        self._since: list[float | None] = [None] * len(self.limits)

    def check(self, errors: Sequence[float], now: float) -> int | None:
        """Feed one read's |present − commanded| per joint; returns a joint that has been
        over its limit on every read for `persist_s`, else None."""
        found = None
        since = self._since
        for j, (e, lim) in enumerate(zip(errors, self.limits, strict=True)):
            if e <= lim:
                since[j] = None
            elif since[j] is None:
                since[j] = now
            elif now - since[j] >= self.persist_s and found is None:
                found = j
        return found

    def reset(self) -> None:
        self._since = [None] * len(self.limits)
