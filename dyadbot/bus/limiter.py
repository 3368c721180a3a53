"""The limiter every target passes through, once per control tick.

Per joint and in this order: clamp the target to the joint limits; aim at the target's own
velocity (feed-forward, when the plan knows it) plus a correction that closes the remaining
error but can still brake to a stop at the acceleration cap; never approach a joint limit
faster than braking allows; cap the velocity (and the step per tick); change the previous
velocity by at most acceleration · dt; clamp the position to the limits. With nominal dt the
result never exceeds a cap even when a tick runs late (the servo then only moves slower).
"""

from __future__ import annotations

import math

import numpy as np


def _v_stop(distance: float, adt: float, dt: float) -> float:
    """Fastest speed from which braking in steps of a·dt stops within `distance`.

    The a·dt²/8 margin covers the discrete sum; one last step of at most a·dt is allowed
    so that tiny errors still close."""
    d = max(0.0, distance - adt * dt / 8.0)
    v = adt * (math.sqrt(0.25 + 2.0 * d / (adt * dt)) - 0.5)
    return max(v, min(max(distance, 0.0) / dt, adt))


class Limiter:
    def __init__(self, lower, upper, vmax, amax, dt: float, max_step=None):
        n = len(lower)
        self.lower = [float(v) for v in lower]
        self.upper = [float(v) for v in upper]
        self.amax = [float(v) for v in amax]
        self.dt = float(dt)
        steps = [v * self.dt for v in vmax] if max_step is None else \
            [float(s) for s in np.broadcast_to(np.asarray(max_step, dtype=float), (n,))]
        self.vmax = [min(float(v), s / self.dt) for v, s in zip(vmax, steps, strict=True)]
        self.q = [0.0] * n
        self.v = [0.0] * n

    def reset(self, q, v=None) -> None:
        """Start from position `q` (clamped into the limits) with velocity `v` (default rest)."""
        self.q = [min(max(float(x), lo), hi) for x, lo, hi in zip(q, self.lower, self.upper, strict=True)]
        self.v = [0.0] * len(self.q) if v is None else [float(x) for x in v]

    def stopping_point(self) -> list[float]:
        """Where each joint comes to rest braking at its acceleration cap from now."""
        out = []
        for q, v, a, lo, hi in zip(self.q, self.v, self.amax, self.lower, self.upper, strict=True):
            d = v * abs(v) / (2 * a) + v * self.dt / 2
            out.append(min(max(q + d, lo), hi))
        return out

    @property
    def at_rest(self) -> bool:
        return all(abs(v) < 1e-9 for v in self.v)

    def step(self, target, velocity=None) -> list[float]:
        """Next commanded positions toward `target` (rad), given its velocity (rad/s) if known."""
        dt = self.dt
        vt_all = velocity if velocity is not None else (0.0,) * len(self.q)
        q_out, v_out = [], []
        for x, vt, q, v, lo, hi, vm, am in zip(target, vt_all, self.q, self.v, self.lower,
                                               self.upper, self.vmax, self.amax, strict=True):
            x = min(max(float(x), lo), hi)
            adt = am * dt
            vt = min(max(float(vt), -vm), vm)
            e = x - vt * dt - q  # error against where the target was one tick ago
            v_des = vt + math.copysign(min(abs(e) / dt, _v_stop(abs(e), adt, dt)), e)
            v_des = min(max(v_des, -vm), vm)
            v_des = min(v_des, _v_stop(hi - q, adt, dt))
            v_des = max(v_des, -_v_stop(q - lo, adt, dt))
            v_new = min(max(v_des, v - adt), v + adt)
            q_new = min(max(q + v_new * dt, lo), hi)
            q_out.append(q_new)
            v_out.append((q_new - q) / dt)
        self.q, self.v = q_out, v_out
        return q_out
