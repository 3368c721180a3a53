"""Streaming retargeting: SMPL-X frames arriving a window at a time → robot joint goals.

The offline pipeline (`retarget.pipeline`) sees a whole clip: zero-phase smoothing, a
spline, and velocity/acceleration caps that look both ways. A live stream cannot look
ahead, so `StreamRetargeter` keeps state across windows and does each stage causally:

1. **Rules**: the same `evaluate_rule` over `PoseRotations` as offline (robot.toml rules).
2. **Resample** to the control rate by linear interpolation between consecutive frames
   (the previous window's last frame is kept, so a window boundary is like any other
   frame). Output sample i is at time i / rate; a window yields the samples up to its last
   frame's time.
3. **Smooth**: 2nd-order Butterworth low-pass at `smooth_hz`, one causal pass with its
   state carried over (offline runs it forward and backward: zero phase). At low
   frequencies it delays the motion by √2 / (2π·smooth_hz), 38 ms at 6 Hz.
4. **Soft clamp**: the same tanh knee inside the limits as offline.
5. **Caps**: a causal tracker that never exceeds a joint's velocity or acceleration cap and
   brakes in time to stop on a target; its position and velocity carry over windows.
6. A final clip to the hard limits.

Continuity, velocity and acceleration limits hold across window boundaries because every
stage's state is carried over; the goals are still passed through the bus's own limiter.

A robot with a kinematics stage takes its stage's targets through stages 1-4 and then the
`TaskLimiter` (caps in task space and the stage's workspace, which solves the servo angles);
those angles join the other joints at stage 5. A rule's speaking term uses the flags given
to `push` (none given: the person counts as not speaking).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfilt, sosfilt_zi

from dyadbot.errors import InputError
from dyadbot.robot import RobotDescription
from retarget.limits import soft_clamp
from retarget.rules import PoseRotations, evaluate_rule
from retarget.task_limiter import TaskLimiter


@dataclass(frozen=True)
class GoalChunk:
    """Goals for control samples [first, first + n) at `rate` Hz (sample i at i / rate)."""

    first: int
    positions: np.ndarray  # (n, J) radians, robot.toml joint order

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])


class CausalCaps:
    """Tracks a target sample by sample within velocity and acceleration caps (per joint)."""

    def __init__(self, vmax: np.ndarray, amax: np.ndarray, rate: float):
        self.vmax, self.amax = np.asarray(vmax, float), np.asarray(amax, float)
        self.dt = 1.0 / rate
        self.adt = self.amax * self.dt
        self.q: np.ndarray | None = None
        self.v = np.zeros_like(self.vmax)
        self.prev: np.ndarray | None = None

    def run(self, targets: np.ndarray) -> np.ndarray:
        out = np.empty_like(targets)
        dt, adt, vm = self.dt, self.adt, self.vmax
        for i, x in enumerate(targets):
            if self.q is None:
                self.q, self.prev = x.copy(), x.copy()
            vt = np.clip((x - self.prev) / dt, -vm, vm)  # the target's own velocity
            self.prev = x
            # the error against where the target was one sample ago (as the bus limiter measures
            # it): a target already within the caps is then followed exactly, not a sample ahead
            e = x - vt * dt - self.q
            ae = np.abs(e)
            # the speed from which braking at the cap still stops within the error
            brake = adt * (np.sqrt(0.25 + 2.0 * np.maximum(ae - adt * dt / 8, 0) / (adt * dt)) - 0.5)
            v_des = np.clip(vt + np.sign(e) * np.minimum(ae / dt, np.maximum(brake, 0.0)), -vm, vm)
            self.v = np.clip(v_des, self.v - adt, self.v + adt)
            self.q = self.q + self.v * dt
            out[i] = self.q
        return out


class StreamRetargeter:
    """One person → one robot, a window of frames at a time (see the module docstring)."""

    def __init__(self, robot: RobotDescription, fps: float, rate: float = 100.0,
                 smooth_hz: float | None = None):
        if not rate > 0 or not fps > 0:
            raise InputError(f"rates must be positive, got fps={fps}, rate={rate}")
        self.robot, self.fps, self.rate = robot, float(fps), float(rate)
        j = robot.joints
        self.lower = np.array([x.lower for x in j])
        self.upper = np.array([x.upper for x in j])
        self.margin = robot.retarget.soft_margin
        kin = robot.kinematics
        self.task = TaskLimiter(kin, self.rate) if kin is not None else None
        self.driven = [robot.joint_names.index(n) for n in robot.driven_joints]
        self.free = [k for k in range(len(j)) if k not in self.driven]
        cutoff = robot.retarget.smooth_hz if smooth_hz is None else smooth_hz
        self.sos = (butter(2, cutoff, btype="low", fs=self.rate, output="sos")
                    if 0 < cutoff < 0.45 * self.rate else None)
        self.zi: np.ndarray | None = None
        self.caps = CausalCaps(np.array([x.max_velocity for x in j]),
                               np.array([x.max_acceleration for x in j]), self.rate)
        self.last: tuple[int, np.ndarray] | None = None  # (frame, demand) of the last frame
        self.next_sample = 0

    def demand(self, poses: np.ndarray, expressions: np.ndarray,
               speaking: np.ndarray | None = None) -> np.ndarray:
        """(n, C) what the robot.toml rules ask for, per frame (no caps): the joints with a
        rule of their own, then a kinematics stage's targets."""
        rot = PoseRotations(np.asarray(poses, float))
        rules = [self.robot.joints[k].rule for k in self.free]
        rests = [self.robot.joints[k].rest for k in self.free]
        if self.task is not None:
            rules += [t.rule for t in self.task.kin.targets]
            rests += [t.rest for t in self.task.kin.targets]
        return np.column_stack([evaluate_rule(r, rot, expressions, rest, speaking)
                                for r, rest in zip(rules, rests, strict=True)])

    def push(self, poses: np.ndarray, expressions: np.ndarray, start: int,
             speaking: np.ndarray | None = None) -> GoalChunk:
        """Frames [start, start + n) of one person ((n, 165) poses, (n, E) expressions,
        optionally (n,) speaking flags)."""
        d = self.demand(poses, expressions, speaking)
        frames = np.arange(start, start + len(d))
        if self.last is not None:
            if start != self.last[0] + 1:
                raise ValueError(f"frames must follow each other: got {start} after {self.last[0]}")
            frames = np.concatenate([[self.last[0]], frames])
            d = np.vstack([self.last[1][None], d])
        self.last = (int(frames[-1]), d[-1].copy())
        t_end = frames[-1] / self.fps
        n_end = int(np.floor(t_end * self.rate + 1e-9)) + 1  # samples with time <= t_end
        idx = np.arange(self.next_sample, n_end)
        first = self.next_sample
        self.next_sample = max(n_end, self.next_sample)
        if not len(idx):
            return GoalChunk(first, np.zeros((0, len(self.lower))))
        t = idx / self.rate
        x = np.column_stack([np.interp(t, frames / self.fps, d[:, k]) for k in range(d.shape[1])])
        if self.sos is not None:
            if self.zi is None:
                self.zi = sosfilt_zi(self.sos)[:, :, None] * x[0][None, None, :]
            x, self.zi = sosfilt(self.sos, x, axis=0, zi=self.zi)
        q = np.empty((len(x), len(self.lower)))
        nf = len(self.free)
        q[:, self.free] = soft_clamp(x[:, :nf], self.lower[self.free], self.upper[self.free], self.margin)
        if self.task is not None:
            q[:, self.driven] = self.task.run(x[:, nf:])[1]
        q = np.clip(self.caps.run(q), self.lower, self.upper)
        return GoalChunk(first, q)
