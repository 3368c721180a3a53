"""The limiter every target passes through, once per control tick.

Per joint and in this order: clamp the target to the joint limits; aim at the target's own
velocity (feed-forward, when the plan knows it) plus a correction that closes the remaining
error but can still brake to a stop at the acceleration cap; never approach a joint limit
faster than braking allows; cap the velocity (and the step per tick); change the previous
velocity by at most acceleration · dt; clamp the position to the limits. With nominal dt the
result never exceeds a cap even when a tick runs late (the servo then only moves slower).
"""

from __future__ import annotations

import numpy as np


def v_stop(distance: np.ndarray, adt: np.ndarray, dt: float) -> np.ndarray:
    """Fastest speed from which braking in steps of a·dt stops within `distance`.

    The a·dt²/8 margin covers the discrete sum; one last step of at most a·dt is allowed
    so that tiny errors still close."""
    distance = np.maximum(distance, 0.0)
    d = np.maximum(0.0, distance - adt * dt / 8.0)
    v = adt * (np.sqrt(0.25 + 2.0 * d / (adt * dt)) - 0.5)
    return np.maximum(v, np.minimum(distance / dt, adt))


class Limiter:
    def __init__(self, lower, upper, vmax, amax, dt: float, max_step=None):
        self.lower = np.array(lower, dtype=float)
        self.upper = np.array(upper, dtype=float)
        self.amax = np.array(amax, dtype=float)
        self.dt = float(dt)
        vmax = np.array(vmax, dtype=float)
        if max_step is not None:
            vmax = np.minimum(vmax, np.broadcast_to(np.asarray(max_step, dtype=float), vmax.shape) / self.dt)
        self.vmax = vmax
        self.adt = self.amax * self.dt
        self.q = np.zeros_like(self.lower)
        self.v = np.zeros_like(self.lower)

    def reset(self, q, v=None) -> None:
        """Start from position `q` (clamped into the limits) with velocity `v` (default rest)."""
        self.q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        self.v = np.zeros_like(self.q) if v is None else np.asarray(v, dtype=float).copy()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q.copy(), self.v.copy()

    def restore(self, state: tuple[np.ndarray, np.ndarray]) -> None:
        self.q, self.v = state[0].copy(), state[1].copy()

    def stopping_point(self) -> np.ndarray:
        """Where each joint comes to rest braking at its acceleration cap from now."""
        d = self.v * np.abs(self.v) / (2 * self.amax) + self.v * self.dt / 2
        return np.clip(self.q + d, self.lower, self.upper)

    @property
    def at_rest(self) -> bool:
        return bool(np.all(np.abs(self.v) < 1e-9))

    def step(self, target, velocity=None) -> np.ndarray:
        """Next commanded positions toward `target` (rad), given its velocity (rad/s) if known."""
        dt, q, v, lo, hi, vm, adt = self.dt, self.q, self.v, self.lower, self.upper, self.vmax, self.adt
        x = np.clip(np.asarray(target, dtype=float), lo, hi)
        vt = np.zeros_like(q) if velocity is None else np.clip(np.asarray(velocity, dtype=float), -vm, vm)
        e = x - vt * dt - q  # error against where the target was one tick ago
        ae = np.abs(e)
        v_des = vt + np.sign(e) * np.minimum(ae / dt, v_stop(ae, adt, dt))
        v_des = np.clip(v_des, -vm, vm)
        v_des = np.minimum(v_des, v_stop(hi - q, adt, dt))
        v_des = np.maximum(v_des, -v_stop(q - lo, adt, dt))
        v_new = np.clip(v_des, v - adt, v + adt)
        q_new = np.clip(q + v_new * dt, lo, hi)
        self.v = (q_new - q) / dt
        self.q = q_new
        return q_new
