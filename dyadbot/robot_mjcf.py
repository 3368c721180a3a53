"""A robot's MJCF: confined to the robot's folder, and checked once, when the robot loads.

`resolve_mjcf` refuses an `mjcf` path that leaves the folder of robot.toml (absolute, `..`,
or a symlink pointing out). `check_mjcf` then reads the file once: a plain XML pass refuses
files it references outside the folder (`<include>`, meshes, textures, `meshdir`, ...), and
MuJoCo parses and compiles it; every MJCF joint must be a robot.toml servo (a hinge) or be
listed as unused or passive (`dyadbot.robot_joints`), the MJCF must still compile with the
unused joints removed, and it must declare no actuators — unless robot.toml says
`remove_mjcf_actuators = true` (a vendor's MJCF used unedited), in which case the simulator
deletes them and builds its own from robot.toml. Every problem is one line. The parsed model
is cached, and `mjcf_spec` hands the simulator a fresh copy, so the file is not parsed again.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from dyadbot.errors import RobotDescriptionError
from dyadbot.mujoco_env import import_mujoco
from dyadbot.robot_joints import KINDS, JointRoles, MjcfJoint, assign_roles

MAX_MJCF_BYTES = 16 * 2**20  # one MJCF (or included) file
MAX_INCLUDE_DEPTH = 8
FILE_ATTRIBUTES = ("file", "meshdir", "texturedir", "assetdir")

_specs: dict[tuple, object] = {}  # (path, mtime_ns, size) → pristine MjSpec
_checked: dict[tuple, JointRoles] = {}  # (path, mtime_ns, size, root, joints, ...) → roles


def resolve_mjcf(folder: Path, value: str) -> Path:
    """The MJCF file named by robot.toml's `mjcf`, which must lie inside `folder`."""
    root = folder.resolve()
    p = Path(value)
    if p.is_absolute() or value.startswith("~"):
        raise RobotDescriptionError(f"'mjcf' = {value!r} is absolute; give a path relative to "
                                    "robot.toml, inside the robot's folder")
    full = (root / p).resolve()
    if not full.is_relative_to(root):
        raise RobotDescriptionError(f"'mjcf' = {value!r} leads out of the robot's folder {root}; "
                                    "keep the MJCF inside the folder of robot.toml")
    if full.suffix.lower() != ".xml":
        raise RobotDescriptionError(f"'mjcf' = {value!r}: an MJCF file name ends in .xml")
    if not full.is_file():
        raise RobotDescriptionError(f"MJCF file {full} not found; 'mjcf' is relative to robot.toml")
    return full


def check_mjcf(mjcf: Path, root: Path, joint_names: tuple[str, ...], unused: tuple[str, ...] = (),
               passive: tuple[str, ...] = (), remove_actuators: bool = False) -> JointRoles:
    """The checks listed in the module docstring; each failure is one RobotDescriptionError.

    `joint_names` are robot.toml's servos; `unused` and `passive` the patterns of
    `unused_joints` and `passive_joints`; `root` the folder every file the MJCF uses must be
    in. `remove_actuators` accepts an MJCF with actuators (the simulator deletes them).
    Returns every joint's role."""
    st = mjcf.stat()
    key = (str(mjcf), st.st_mtime_ns, st.st_size, str(root), tuple(joint_names), tuple(unused),
           tuple(passive), remove_actuators)
    if key in _checked:
        return _checked[key]
    _scan_xml(mjcf, root.resolve(), 0)
    spec = _parsed(mjcf)
    try:
        roles = assign_roles([j for j, _ in mjcf_joints(spec)], joint_names, unused, passive)
    except RobotDescriptionError as e:
        raise RobotDescriptionError(f"{mjcf}: {e}") from None
    if spec.actuators and not remove_actuators:
        raise RobotDescriptionError(
            f"{mjcf}: the MJCF declares actuators; remove them (they are built from robot.toml), "
            "or set remove_mjcf_actuators = true in robot.toml to have dyadbot ignore them")
    if roles.unused:
        trial = mjcf_spec(mjcf, remove_actuators)
        remove_joints(trial, roles.unused)
        try:
            trial.compile()
        except Exception as e:  # noqa: BLE001 - MuJoCo raises ValueError with the parser's text
            raise RobotDescriptionError(
                f"{mjcf}: with unused_joints removed MuJoCo cannot compile it ({condense(e)}); an "
                "unused joint must not be used elsewhere in the MJCF (equality, tendon, sensor)") from None
    _checked[key] = roles
    return roles


def mjcf_joints(spec) -> list[tuple[MjcfJoint, object]]:
    """Each joint of an `MjSpec` as robot.toml refers to it, with the spec's joint object."""
    out = []
    for joint in spec.joints:
        if joint.name:
            label = joint.name
        else:
            body = joint.parent
            k = [j for j in body.joints].index(joint)
            label = f"{body.name}:joint{k}"
        out.append((MjcfJoint(label, KINDS[int(joint.type)], bool(joint.name)), joint))
    return out


def remove_joints(spec, labels: tuple[str, ...]) -> None:
    """Delete the joints `labels` from `spec`: each body keeps the pose the MJCF gives it (a
    hinge or slide at its `ref`, a free joint's body welded where it is)."""
    wanted = set(labels)
    for label, joint in [(j.label, obj) for j, obj in mjcf_joints(spec)]:
        if label in wanted:
            spec.delete(joint)


def mjcf_spec(mjcf: Path, remove_actuators: bool = False):
    """A fresh `mujoco.MjSpec` of an MJCF that `check_mjcf` accepted (parsed once, copied),
    without the MJCF's own actuators when `remove_actuators`."""
    spec = _parsed(mjcf).copy()
    if remove_actuators:
        for actuator in list(spec.actuators):
            spec.delete(actuator)
    return spec


def _parsed(mjcf: Path):
    st = mjcf.stat()
    key = (str(mjcf), st.st_mtime_ns, st.st_size)
    if key not in _specs:
        mujoco = import_mujoco()
        try:
            spec = mujoco.MjSpec.from_file(str(mjcf))
            spec.copy().compile()
        except Exception as e:  # noqa: BLE001 - MuJoCo raises ValueError with the parser's text
            raise RobotDescriptionError(f"{mjcf}: invalid MJCF ({condense(e)}); fix the file") from None
        _specs[key] = spec
    return _specs[key]


def _scan_xml(path: Path, root: Path, depth: int) -> None:
    """XML well-formed, and every file it references inside `root`; follows <include>."""
    if path.stat().st_size > MAX_MJCF_BYTES:
        raise RobotDescriptionError(f"{path}: MJCF file is larger than {MAX_MJCF_BYTES // 2**20} MiB")
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise RobotDescriptionError(f"{path}: not valid XML ({e}); fix the MJCF") from None
    for element in tree.iter():
        for attr in FILE_ATTRIBUTES:
            value = element.get(attr)
            if value is None:
                continue
            if _escapes(value):
                raise RobotDescriptionError(
                    f"{path}: <{element.tag} {attr}={value!r}> points outside the robot's folder "
                    f"{root}; keep every file the MJCF uses inside that folder")
            if element.tag == "include" and attr == "file":
                if depth >= MAX_INCLUDE_DEPTH:
                    raise RobotDescriptionError(f"{path}: <include> nests deeper than {MAX_INCLUDE_DEPTH}")
                target = (path.parent / value).resolve()
                if not target.is_relative_to(root):
                    raise RobotDescriptionError(f"{path}: <include file={value!r}> leads out of {root}")
                if target.is_file():
                    _scan_xml(target, root, depth + 1)
            elif attr == "file":
                target = (path.parent / value).resolve()
                if target.exists() and not target.is_relative_to(root):
                    raise RobotDescriptionError(f"{path}: <{element.tag} file={value!r}> leads out of {root}")


def _escapes(value: str) -> bool:
    p = Path(value)
    return p.is_absolute() or value.startswith("~") or ".." in Path(os.path.normpath(value)).parts \
        or ".." in p.parts


def condense(e: BaseException, limit: int = 240) -> str:
    """MuJoCo's multi-line message as one line."""
    lines = [" ".join(line.split()) for line in str(e).splitlines()]
    return "; ".join(x for x in lines if x)[:limit] or type(e).__name__
