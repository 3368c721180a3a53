"""The task-space stage of the offline pipeline, for robots with a kinematics stage.

A stage's targets (robot.toml `[[kinematics.targets]]`: head pitch/roll/yaw, head x/y/z,
body yaw, ...) go through what a joint goes through — rules, smoothing, resampling, soft
clamp, velocity and acceleration caps, all in the targets' own units — and then through the
robot's `Workspace`, which pulls any target the stage cannot reach inside the motors'
ranges back toward rest and solves the servo angles. Caps and workspace run twice, so that
a pull-back is smoothed and what is smoothed is still reachable. The servo angles then join
the robot's other joints for the joint caps (`retarget.pipeline`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.kinematics.stage import KinematicsSpec
from retarget.limits import cap_acceleration, cap_velocity, soft_clamp
from retarget.resample import resample, smooth
from retarget.rules import PoseRotations, evaluate_rule


@dataclass(frozen=True)
class TaskSpaceResult:
    """Targets at the control rate: as asked, as allowed, and the servo angles they give."""

    demand: np.ndarray  # (N, K) what the rules asked for, smoothed and resampled
    targets: np.ndarray  # (N, K) within limits, caps and the stage's reach
    joints: np.ndarray  # (N, M) servo angles, the stage's joint order
    velocity_capped: np.ndarray  # (N, K) bool
    widths: np.ndarray  # (K,) acceleration-cap window
    reach_limited: np.ndarray  # (N,) bool: the workspace pulled the row back


def retarget_targets(kin: KinematicsSpec, rot: PoseRotations, expressions: np.ndarray,
                     speaking: np.ndarray | None, fps: float, rate: float,
                     smooth_hz: float) -> TaskSpaceResult:
    """The stage's targets and servo angles for one person (module docstring)."""
    demand = np.column_stack([evaluate_rule(t.rule, rot, expressions, t.rest, speaking)
                              for t in kin.targets])
    demand = resample(smooth(demand, fps, smooth_hz), fps, rate)
    lower, upper = kin.array("lower"), kin.array("upper")
    vmax, amax = kin.array("max_velocity"), kin.array("max_acceleration")
    x = soft_clamp(demand, lower, upper, kin.array("soft_margin"))
    limited = np.zeros(len(x), dtype=bool)
    v_changed, widths = np.zeros(x.shape, dtype=bool), np.ones(x.shape[1], dtype=int)
    for _ in range(2):
        x, changed = cap_velocity(x, vmax, rate)
        x, w = cap_acceleration(x, amax, rate)
        v_changed |= changed
        widths = np.maximum(widths, w)
        projection = kin.workspace.project(x)
        x, limited = projection.targets, limited | projection.limited
    return TaskSpaceResult(demand, x, projection.joints, v_changed, widths, limited)
