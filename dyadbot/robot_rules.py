"""Retarget rules: how one robot joint is computed from SMPL-X motion (declared in robot.toml).

Each rule yields an angle per frame; `value = scale * angle + offset`. Rotations are composed
along a chain of SMPL-X joints (root-first), i.e. the chain's rotation relative to the
parent of its first joint, expressed in the SMPL-X body frame (y up, z forward, x left).

    euler      a component of the chain's Euler angles:
               {rule="euler", chain=["neck","head"], order="YXZ", component=1}
    direction  the direction of a bone after the chain's rotation, as an angle:
               {rule="direction", chain=["left_collar","left_shoulder"], bone=[1,0,0],
                mode="atan2", y=[0,0,1], x=[0,-1,0]}   → atan2(d·y, d·x)
               {..., mode="asin", axis=[1,0,0]}          → asin(d·axis)
               {..., mode="angle", axis=[0,-1,0]}        → acos(d·axis)
    bend       the angle between a bone and itself after one joint's rotation:
               {rule="bend", joint="left_elbow", bone=[1,0,0]}   (0 = straight, ≥ 0)
    linear     a linear map of the jaw opening, expression coefficients and speaking:
               {rule="linear", jaw=1.0, expression={"0"=0.2}, cue={smile=0.5}, speaking=0.3}
    rest       holds the joint at its rest pose: {rule="rest"}

A servo driven by a kinematics stage (robot.toml's `[kinematics]`) has no rule of its own;
it carries `KinematicsRule`, and the stage's targets carry the rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import InputError, RobotDescriptionError


@dataclass(frozen=True)
class EulerRule:
    chain: tuple[int, ...]
    order: str
    component: int
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class DirectionRule:
    chain: tuple[int, ...]
    bone: tuple[float, float, float]
    mode: str  # "atan2" | "asin" | "angle"
    y: tuple[float, float, float] = (0.0, 0.0, 0.0)
    x: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class BendRule:
    joint: int
    bone: tuple[float, float, float]
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class LinearRule:
    jaw: float = 0.0
    expression: tuple[tuple[int, float], ...] = ()
    scale: float = 1.0
    offset: float = 0.0
    speaking: float = 0.0  # weight of the person's speaking flag (1 while they speak, else 0)


@dataclass(frozen=True)
class RestRule:
    pass


@dataclass(frozen=True)
class KinematicsRule:
    """The servo is driven by the kinematics stage `stage`, not by a rule of its own."""

    stage: str


RetargetRule = EulerRule | DirectionRule | BendRule | LinearRule | RestRule | KinematicsRule

_RULE_KEYS = {
    "euler": {"chain", "order", "component", "scale", "offset"},
    "direction": {"chain", "bone", "mode", "y", "x", "axis", "scale", "offset"},
    "bend": {"joint", "bone", "scale", "offset"},
    "linear": {"jaw", "expression", "cue", "speaking", "scale", "offset"},
    "rest": set(),
}


def _num(d: dict, key: str, where: str, default: float) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise RobotDescriptionError(f"{where}: '{key}' must be a number, got {v!r}")
    return float(v)


def _vec(d: dict, key: str, where: str, unit: bool = True) -> tuple[float, float, float]:
    v = d.get(key)
    if not isinstance(v, list) or len(v) != 3 or not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) for c in v
    ):
        raise RobotDescriptionError(f"{where}: '{key}' must be a list of 3 numbers, got {v!r}")
    a = np.asarray(v, dtype=float)
    n = np.linalg.norm(a)
    if unit and n < 1e-9:
        raise RobotDescriptionError(f"{where}: '{key}' must not be the zero vector")
    if unit:
        a = a / n
    return (float(a[0]), float(a[1]), float(a[2]))


def _chain(d: dict, where: str) -> tuple[int, ...]:
    names = d.get("chain")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise RobotDescriptionError(f"{where}: 'chain' must be a non-empty list of SMPL-X joint names")
    try:
        idx = tuple(L.joint_index(n) for n in names)
    except InputError as e:
        raise RobotDescriptionError(f"{where}: {e}") from None
    for parent, child in zip(idx, idx[1:], strict=False):
        if L.PARENTS[child] != parent:
            raise RobotDescriptionError(
                f"{where}: chain {names} is not a parent→child path ({L.JOINT_NAMES[child]!r} "
                f"is not a child of {L.JOINT_NAMES[parent]!r})"
            )
    return idx


def parse_rule(d: dict, where: str) -> RetargetRule:
    kind = d.get("rule")
    if kind not in _RULE_KEYS:
        raise RobotDescriptionError(f"{where}: 'rule' must be one of {', '.join(_RULE_KEYS)}, got {kind!r}")
    extra = set(d) - _RULE_KEYS[kind] - {"rule"}
    if extra:
        raise RobotDescriptionError(f"{where}: unknown key(s) {', '.join(sorted(extra))} for rule {kind!r}")
    scale, offset = _num(d, "scale", where, 1.0), _num(d, "offset", where, 0.0)
    if kind == "euler":
        order = d.get("order", "YXZ")
        if not isinstance(order, str) or len(order) != 3 or set(order.upper()) != set("XYZ"):
            raise RobotDescriptionError(f"{where}: 'order' must be a permutation of XYZ, got {order!r}")
        comp = d.get("component")
        if comp not in (0, 1, 2):
            raise RobotDescriptionError(f"{where}: 'component' must be 0, 1 or 2, got {comp!r}")
        return EulerRule(_chain(d, where), order, comp, scale, offset)
    if kind == "direction":
        mode = d.get("mode")
        bone = _vec(d, "bone", where)
        if mode == "atan2":
            return DirectionRule(_chain(d, where), bone, mode, y=_vec(d, "y", where),
                                 x=_vec(d, "x", where), scale=scale, offset=offset)
        if mode in ("asin", "angle"):
            return DirectionRule(_chain(d, where), bone, mode, axis=_vec(d, "axis", where),
                                 scale=scale, offset=offset)
        raise RobotDescriptionError(f"{where}: 'mode' must be 'atan2', 'asin' or 'angle', got {mode!r}")
    if kind == "bend":
        name = d.get("joint")
        try:
            joint = L.joint_index(name) if isinstance(name, str) else -1
        except InputError as e:
            raise RobotDescriptionError(f"{where}: {e}") from None
        if joint < 0:
            raise RobotDescriptionError(f"{where}: 'joint' must be an SMPL-X joint name")
        return BendRule(joint, _vec(d, "bone", where), scale, offset)
    if kind == "linear":
        weights: dict[int, float] = {}
        expr = d.get("expression", {})
        if not isinstance(expr, dict):
            raise RobotDescriptionError(f"{where}: 'expression' must be a table of index = weight")
        for k in expr:
            if not str(k).isdigit() or int(k) >= max(L.EXPRESSION_SIZES):
                raise RobotDescriptionError(f"{where}: expression index {k!r} must be 0..99")
            weights[int(k)] = weights.get(int(k), 0.0) + _num(expr, k, where, 0.0)
        cues = d.get("cue", {})
        if not isinstance(cues, dict):
            raise RobotDescriptionError(f"{where}: 'cue' must be a table of cue = weight")
        for cue in cues:
            if cue not in L.EXPRESSION_CUES:
                raise RobotDescriptionError(
                    f"{where}: unknown expression cue {cue!r}; known: {', '.join(L.EXPRESSION_CUES)}"
                )
            for k, cw in L.EXPRESSION_CUES[cue].items():
                weights[k] = weights.get(k, 0.0) + _num(cues, cue, where, 0.0) * cw
        return LinearRule(_num(d, "jaw", where, 0.0), tuple(sorted(weights.items())), scale, offset,
                          speaking=_num(d, "speaking", where, 0.0))
    return RestRule()
