"""Robot descriptions: one `robot.toml` (plus an MJCF) describes a robot to every part.

Retargeting reads the joints' limits, caps and rules; the simulator reads the MJCF and the
servo figures (actuators are built from them, so the TOML is the one source of truth for
limits and servo strength); the bus drivers read ids, the protocol and the tick conversion.
The format, its validation and which robot.toml may decide limits are documented in
docs/robot-description.md.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from dyadbot.errors import RobotDescriptionError, RobotExtraMissing
from dyadbot.kinematics.stage import KinematicsSpec
from dyadbot.robot_joints import parse_joint_list
from dyadbot.robot_kinematics import build_kinematics, parse_kinematics
from dyadbot.robot_mjcf import check_mjcf, resolve_mjcf
from dyadbot.robot_names import is_robot_name, looks_like_path, name_problem
from dyadbot.robot_package import check_extra, is_package_path, resolve_package_file
from dyadbot.robot_rules import KinematicsRule, RetargetRule, parse_rule
from dyadbot.robot_servo import bus_protocols, check_servo
from dyadbot.robot_table import Table as _Table

SHIPPED_DIR = Path(__file__).parent / "robots"
MAX_TOML_BYTES = 2**20


def user_config_dir() -> Path:
    """`$DYADBOT_CONFIG`, else `$XDG_CONFIG_HOME/dyadbot`, else ~/.config/dyadbot."""
    if os.environ.get("DYADBOT_CONFIG"):
        return Path(os.environ["DYADBOT_CONFIG"])
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base) / "dyadbot"


@dataclass(frozen=True)
class ServoSpec:
    """Data-sheet figures of the servo model used on the bus (SI units)."""

    model: str
    model_number: int
    stall_torque: float  # N·m
    no_load_speed: float  # rad/s
    position_gain: float  # N·m/rad, stiffness of the position loop
    armature: float  # kg·m², reflected rotor inertia
    ticks_per_rev: int
    frictionloss: float | None = None  # N·m, dry friction of the gearbox (None: the MJCF's)


@dataclass(frozen=True)
class PassiveDynamics:
    """robot.toml's optional `[passive]`: values that replace the MJCF's for every passive
    joint (None keeps the MJCF's), for a vendor MJCF whose passive joints carry a motor's
    friction (SI units, per degree of freedom)."""

    damping: float | None = None  # N·m·s/rad
    frictionloss: float | None = None  # N·m
    armature: float | None = None  # kg·m²


@dataclass(frozen=True)
class BusSpec:
    """Serial bus settings. The optional fields tune the bus drivers (docs/hardware.md)."""

    protocol: str
    baudrate: int
    timeout_ms: float = 4.0  # reply wait beyond the wire time of the expected reply
    retries: int = 1  # extra attempts of a failed read within one control tick
    return_delay_us: int = 0  # servo Return Delay Time to set on connect (2 µs steps, 0..508)


@dataclass(frozen=True)
class JointSpec:
    name: str
    id: int
    lower: float
    upper: float
    max_velocity: float  # rad/s
    max_acceleration: float  # rad/s²
    zero_ticks: int
    direction: int  # +1 or -1
    rest: float
    rule: RetargetRule

    def to_ticks(self, radians: float, ticks_per_rev: int, zero_ticks: int | None = None) -> int:
        zero = self.zero_ticks if zero_ticks is None else zero_ticks
        return int(round(zero + self.direction * radians * ticks_per_rev / (2 * math.pi)))

    def to_radians(self, ticks: int, ticks_per_rev: int, zero_ticks: int | None = None) -> float:
        zero = self.zero_ticks if zero_ticks is None else zero_ticks
        return self.direction * (ticks - zero) * 2 * math.pi / ticks_per_rev


@dataclass(frozen=True)
class RetargetSettings:
    soft_margin: float = 0.05  # rad kept free inside each limit
    smooth_hz: float = 6.0  # zero-phase low-pass cutoff applied before resampling


@dataclass(frozen=True)
class RobotDescription:
    name: str
    description: str
    mjcf: Path
    bus: BusSpec
    servo: ServoSpec
    joints: tuple[JointSpec, ...]
    retarget: RetargetSettings = field(default_factory=RetargetSettings)
    path: Path | None = None
    unused_joints: tuple[str, ...] = ()  # MJCF joints held still (removed in the simulator)
    passive_joints: tuple[str, ...] = ()  # MJCF joints that move freely, without an actuator
    mjcf_root: Path | None = None  # every file the MJCF uses is inside it (default: robot.toml's folder)
    remove_mjcf_actuators: bool = False  # the MJCF's own actuators are deleted in the simulator
    extra: str | None = None  # the dyadbot extra that installs what the robot needs
    kinematics: KinematicsSpec | None = None  # a stage driving some servos from task-space targets
    passive: PassiveDynamics = field(default_factory=PassiveDynamics)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def mjcf_folder(self) -> Path:
        """The folder every file of the MJCF must stay in."""
        if self.mjcf_root is not None:
            return self.mjcf_root
        return self.path.parent if self.path else self.mjcf.parent

    @property
    def driven_joints(self) -> tuple[str, ...]:
        """The servos the kinematics stage drives (none without one)."""
        return self.kinematics.joint_names if self.kinematics else ()

    def joint(self, name: str) -> JointSpec:
        for j in self.joints:
            if j.name == name:
                return j
        raise RobotDescriptionError(
            f"robot {self.name!r} has no joint {name!r}; it has {', '.join(self.joint_names)}"
        )


# --- loading ------------------------------------------------------------------------------

def available_robots() -> dict[str, Path]:
    """Robot name → robot.toml, shipped robots first, then the user's config folder."""
    found: dict[str, Path] = {}
    for root in (SHIPPED_DIR, user_config_dir() / "robots"):
        if root.is_dir():
            for toml in sorted(root.glob("*/robot.toml")):
                found.setdefault(toml.parent.name, toml)
    return found


def load_robot(name_or_path: str | os.PathLike) -> RobotDescription:
    """A robot the user names: an installed name (`desk-dxl`) or a path to its robot.toml or
    folder (anything with a path separator, starting with `.` or `~`, or ending in .toml).

    Robot names that come from data files (a trajectory's tracks) must go through
    `installed_robot`, which never follows a path."""
    if not looks_like_path(name_or_path):
        return installed_robot(str(name_or_path))
    p = Path(name_or_path).expanduser()
    toml = p / "robot.toml" if p.is_dir() else p
    if not toml.is_file():
        raise RobotDescriptionError(f"{toml}: robot description not found; check the path")
    return parse_robot_file(toml)


def installed_robot(name: str) -> RobotDescription:
    """A shipped or user-installed robot by name only; its folder must be named like it."""
    problem = name_problem(name)
    if problem:
        raise RobotDescriptionError(problem)
    robots = available_robots()
    if name not in robots:
        hint = f"; to use the folder {name}/ here, give it as a path: ./{name}" if Path(name).is_dir() else ""
        raise RobotDescriptionError(
            f"unknown robot {name!r}; known robots: {', '.join(robots) or 'none'} "
            f"(add your own under {user_config_dir() / 'robots'}/<name>/robot.toml){hint}"
        )
    robot = parse_robot_file(robots[name])
    if robot.name != name:
        raise RobotDescriptionError(
            f"{robots[name]}: name = {robot.name!r}, but its folder is {name!r}; name the folder like "
            "the robot (the folder is how the robot is found)")
    return robot


def parse_robot_file(path: Path) -> RobotDescription:
    """Read and check one robot.toml (and its MJCF); every error is one line naming the file."""
    if path.stat().st_size > MAX_TOML_BYTES:
        raise RobotDescriptionError(f"{path}: larger than {MAX_TOML_BYTES // 1024} KiB; not a robot description")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise RobotDescriptionError(f"{path}: cannot read ({e})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RobotDescriptionError(f"{path}: invalid TOML ({e})") from None
    try:
        return _parse(data, path)
    except RobotExtraMissing:
        raise  # one line naming the robot and the install command
    except RobotDescriptionError as e:
        raise type(e)(f"{path}: {e}") from None  # the same kind (KinematicsError, ...), with the file


def _parse(data: dict, path: Path) -> RobotDescription:
    top = _Table(data, "robot")
    name = top.get("name", str)
    if not is_robot_name(name):
        raise RobotDescriptionError(f"'name' = {name!r} is not a robot name: use letters, digits, "
                                    "'-' and '_' only (at most 64, no dots or slashes)")
    description = top.get("description", str, "")
    extra = check_extra(top.get("extra", str)) if "extra" in data else None
    mjcf_value = top.get("mjcf", str)
    if is_package_path(mjcf_value):
        mjcf, mjcf_root = resolve_package_file(mjcf_value, name, extra)
    else:
        mjcf, mjcf_root = resolve_mjcf(path.parent, mjcf_value), path.parent
    remove_actuators = top.get("remove_mjcf_actuators", bool, False)
    unused = parse_joint_list(top.get("unused_joints", list, []), "unused_joints")
    passive = parse_joint_list(top.get("passive_joints", list, []), "passive_joints")

    b = _Table(top.get("bus", dict), "[bus]")
    protocol = b.get("protocol", str)
    known = bus_protocols()
    if protocol not in known:
        raise RobotDescriptionError(f"[bus]: protocol {protocol!r} unknown; use one of {', '.join(known)}")
    bus = BusSpec(protocol, b.positive("baudrate", int), timeout_ms=b.positive("timeout_ms", float, 4.0),
                  retries=b.get("retries", int, 1), return_delay_us=b.get("return_delay_us", int, 0))
    b.done()
    if not 0 <= bus.retries <= 10:
        raise RobotDescriptionError(f"[bus]: retries must be 0..10, got {bus.retries}")
    if not 0 <= bus.return_delay_us <= 508:
        raise RobotDescriptionError(f"[bus]: return_delay_us must be 0..508 (2 µs steps), got {bus.return_delay_us}")

    s = _Table(top.get("servo", dict), "[servo]")
    servo = ServoSpec(
        model=s.get("model", str), model_number=s.get("model_number", int),
        stall_torque=s.positive("stall_torque"), no_load_speed=s.positive("no_load_speed"),
        position_gain=s.positive("position_gain"), armature=s.get("armature", float, 0.0),
        ticks_per_rev=s.positive("ticks_per_rev", int, 4096),
        frictionloss=_non_negative(s, "frictionloss"),
    )
    s.done()

    pt = _Table(top.get("passive", dict, {}), "[passive]")
    passive_dynamics = PassiveDynamics(damping=_non_negative(pt, "damping"),
                                       frictionloss=_non_negative(pt, "frictionloss"),
                                       armature=_non_negative(pt, "armature"))
    pt.done()

    r = _Table(top.get("retarget", dict, {}), "[retarget]")
    settings = RetargetSettings(soft_margin=r.get("soft_margin", float, 0.05),
                                smooth_hz=r.positive("smooth_hz", float, 6.0))
    r.done()
    if settings.soft_margin < 0:
        raise RobotDescriptionError(f"[retarget]: soft_margin must be >= 0 rad, got {settings.soft_margin}")

    kin_table = (parse_kinematics(top.get("kinematics", dict), settings.soft_margin)
                 if "kinematics" in data else None)
    driven = set(kin_table.driven) if kin_table else set()
    raw_joints = top.get("joints", list)
    top.done()
    if not raw_joints:
        raise RobotDescriptionError("no [[joints]] defined")
    joints, ids = [], set()
    for k, raw in enumerate(raw_joints):
        j = _Table(raw, f"[[joints]] #{k + 1}")
        jname = j.get("name", str)
        j.where = f"joint {jname!r}"
        if jname in driven:
            for key in ("retarget", "rest"):
                if key in raw:
                    raise RobotDescriptionError(
                        f"joint {jname!r} is driven by the kinematics stage {kin_table.stage_name!r}: "
                        f"remove its '{key}' (the stage's [[kinematics.targets]] give rules and rest)")
            rule: RetargetRule = KinematicsRule(kin_table.stage_name)
        else:
            rule = parse_rule(j.get("retarget", dict), f"joint {jname!r} retarget")
        spec = JointSpec(
            name=jname, id=j.get("id", int), lower=j.get("lower", float), upper=j.get("upper", float),
            max_velocity=j.positive("max_velocity"), max_acceleration=j.positive("max_acceleration"),
            zero_ticks=j.get("zero_ticks", int, servo.ticks_per_rev // 2),
            direction=j.get("direction", int, 1), rest=j.get("rest", float, 0.0), rule=rule,
        )
        j.done()
        if spec.lower >= spec.upper:
            raise RobotDescriptionError(f"joint {jname!r}: lower {spec.lower} must be below upper {spec.upper}")
        if jname not in driven and not spec.lower <= spec.rest <= spec.upper:
            raise RobotDescriptionError(f"joint {jname!r}: rest {spec.rest} is outside [{spec.lower}, {spec.upper}]")
        if spec.direction not in (1, -1):
            raise RobotDescriptionError(f"joint {jname!r}: direction must be 1 or -1")
        if not 0 <= spec.id <= 252:
            raise RobotDescriptionError(f"joint {jname!r}: servo id {spec.id} outside 0..252")
        if spec.id in ids:
            raise RobotDescriptionError(f"joint {jname!r}: servo id {spec.id} is used twice")
        if 2 * settings.soft_margin >= spec.upper - spec.lower:
            raise RobotDescriptionError(f"joint {jname!r}: soft_margin leaves no range")
        ids.add(spec.id)
        joints.append(spec)
    if len({j.name for j in joints}) != len(joints):
        raise RobotDescriptionError("joint names repeat")
    robot = RobotDescription(name, description, mjcf, bus, servo, tuple(joints), settings, path,
                             mjcf_root=mjcf_root, remove_mjcf_actuators=remove_actuators, extra=extra,
                             passive=passive_dynamics)
    check_servo(robot)
    roles = check_mjcf(mjcf, mjcf_root, robot.joint_names, unused, passive, remove_actuators)
    robot = replace(robot, unused_joints=roles.unused, passive_joints=roles.passive)
    if kin_table:  # last: creating the stage may import a vendor's package
        kinematics, rests = build_kinematics(kin_table, robot.joints, settings.soft_margin, name, extra)
        robot = replace(robot, kinematics=kinematics, joints=tuple(
            replace(j, rest=rests[j.name]) if j.name in rests else j for j in robot.joints))
    return robot


def _non_negative(table: _Table, key: str) -> float | None:
    """An optional number >= 0 (None when absent)."""
    value = table.get(key, float, None)
    if value is not None and value < 0:
        raise RobotDescriptionError(f"{table.where}: '{key}' must be >= 0, got {value}")
    return value
