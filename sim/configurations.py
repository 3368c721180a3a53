"""Servo configurations that span what a robot can do, for measuring its room (`sim.reach`).

The rest pose first, then each joint alone at each of its limits, then seeded uniform
samples inside the limits. The servos a kinematics stage drives are not free to take any
combination (six Stewart motors are one head pose), so for them the same is done in the
stage's task space — each target alone at each limit, uniform samples of the targets —
and every target vector goes through the stage's workspace (`project`) to its servo
angles. Robots with closed chains get fewer samples: each one has to be assembled.
"""

from __future__ import annotations

import numpy as np

from dyadbot.robot import RobotDescription

SAMPLES = 1024  # random configurations (seeded): the reach of the shipped robots settles by ~1000
CLOSED_SAMPLES = 64  # for robots with closed chains (each sample is assembled, ~2-5 ms)
SEED = 0


def robot_configurations(robot: RobotDescription, closed: bool = False) -> np.ndarray:
    """(S, J) servo angles in robot.toml joint order, the rest pose first (module docstring)."""
    n_samples = CLOSED_SAMPLES if closed else SAMPLES
    lower = np.array([j.lower for j in robot.joints])
    upper = np.array([j.upper for j in robot.joints])
    rest = np.array([j.rest for j in robot.joints])
    if robot.kinematics is None:
        return _spread(lower, upper, rest, n_samples)
    kin = robot.kinematics
    driven = [robot.joint_names.index(n) for n in kin.joint_names]
    free = [k for k in range(len(rest)) if k not in driven]
    targets = _spread(kin.array("lower"), kin.array("upper"), kin.array("rest"), n_samples)
    joints = np.repeat(rest[None], len(targets), axis=0)
    joints[:, driven] = kin.workspace.project(targets).joints
    free_part = _spread(lower[free], upper[free], rest[free], n_samples)
    rows = min(len(joints), len(free_part))
    joints[:rows, free] = free_part[:rows]
    return joints


def _spread(lower: np.ndarray, upper: np.ndarray, rest: np.ndarray, n_samples: int) -> np.ndarray:
    """The rest pose, then each column alone at each limit, then seeded uniform samples."""
    n = len(rest)
    alone = np.repeat(rest[None], 2 * n, axis=0)
    alone[np.arange(n), np.arange(n)] = lower
    alone[n + np.arange(n), np.arange(n)] = upper
    sampled = np.random.default_rng(SEED).uniform(lower, upper, size=(n_samples, n))
    return np.vstack([rest[None], alone, sampled])
