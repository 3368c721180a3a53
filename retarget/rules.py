"""Evaluate robot.toml retarget rules on SMPL-X poses, vectorised over frames."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.robot_rules import (
    BendRule,
    DirectionRule,
    EulerRule,
    KinematicsRule,
    LinearRule,
    RestRule,
    RetargetRule,
)

JAW_OPEN_COLUMN = 3 * L.JAW[0]  # x component of the jaw's axis-angle: + opens the mouth


class PoseRotations:
    """Lazily built per-joint rotations of a (T, 165) pose array, shared across rules."""

    def __init__(self, poses: np.ndarray):
        self.poses = poses
        self._joint: dict[int, Rotation] = {}
        self._chain: dict[tuple[int, ...], Rotation] = {}

    def joint(self, j: int) -> Rotation:
        if j not in self._joint:
            self._joint[j] = Rotation.from_rotvec(self.poses[:, 3 * j : 3 * j + 3].copy())
        return self._joint[j]

    def chain(self, chain: tuple[int, ...]) -> Rotation:
        """Composed local rotation of a root-first chain: R_c0 · R_c1 · … ."""
        if chain not in self._chain:
            r = self.joint(chain[0])
            for j in chain[1:]:
                r = r * self.joint(j)
            self._chain[chain] = r
        return self._chain[chain]


def evaluate_rule(rule: RetargetRule, rot: PoseRotations, expressions: np.ndarray,
                  rest: float, speaking: np.ndarray | None = None) -> np.ndarray:
    """The joint angle (T,) in radians (a target's value, in its unit) that `rule` asks for.

    `speaking` (T,) is the person's speaking flag; where it is not known (None) a rule's
    speaking term counts the person as not speaking."""
    T = rot.poses.shape[0]
    if isinstance(rule, RestRule):
        return np.full(T, rest)
    if isinstance(rule, KinematicsRule):
        raise TypeError(f"a servo driven by the kinematics stage {rule.stage!r} has no rule; "
                        "retarget its stage's targets instead")
    if isinstance(rule, EulerRule):
        angle = rot.chain(rule.chain).as_euler(rule.order.upper())[:, rule.component]
    elif isinstance(rule, DirectionRule):
        d = rot.chain(rule.chain).apply(np.asarray(rule.bone))
        if rule.mode == "atan2":
            angle = np.arctan2(d @ np.asarray(rule.y), d @ np.asarray(rule.x))
        elif rule.mode == "asin":
            angle = np.arcsin(np.clip(d @ np.asarray(rule.axis), -1.0, 1.0))
        else:  # "angle"
            angle = np.arccos(np.clip(d @ np.asarray(rule.axis), -1.0, 1.0))
    elif isinstance(rule, BendRule):
        bone = np.asarray(rule.bone)
        angle = np.arccos(np.clip(rot.joint(rule.joint).apply(bone) @ bone, -1.0, 1.0))
    elif isinstance(rule, LinearRule):
        angle = rule.jaw * rot.poses[:, JAW_OPEN_COLUMN]
        E = expressions.shape[1]
        for k, w in rule.expression:
            if k < E:  # coefficients a file does not have count as zero
                angle = angle + w * expressions[:, k]
        if rule.speaking and speaking is not None:
            angle = angle + rule.speaking * np.asarray(speaking, dtype=float)
    else:  # pragma: no cover - parse_rule only builds the types above
        raise TypeError(f"unknown rule {rule!r}")
    return rule.scale * angle + rule.offset
