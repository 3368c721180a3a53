"""Check a robot.toml against what its servo family can do.

The figures come from the servo vendors' registry (`dyadbot.servos.registry`, below core;
the bus reads the same one): which protocols exist and, per protocol, the control table's
encoder range, resolution, baud rates, velocity and acceleration register units and ranges,
and the data-sheet no-load speed per model number. A robot.toml that asks for more than the
servo can do is refused when the robot loads, naming the field (rules:
docs/robot-description.md).
"""

from __future__ import annotations

from dyadbot.errors import RobotDescriptionError
from dyadbot.servos.registry import protocols, vendor_for

NO_LOAD_TOLERANCE = 1.02  # data sheets round their speeds; allow 2 % above the table's figure


def bus_protocols() -> tuple[str, ...]:
    """The `[bus] protocol` names the shipped servo vendors speak."""
    return protocols()


def servo_table(protocol: str):
    """The `ControlTable` of a bus protocol (an unknown one: UnknownProtocolError)."""
    return vendor_for(protocol).table


def check_servo(robot) -> None:
    """Raise RobotDescriptionError (one line, naming the field) where robot.toml overreaches."""
    t = servo_table(robot.bus.protocol)
    s = robot.servo
    if s.ticks_per_rev != t.ticks_per_rev:
        raise RobotDescriptionError(f"[servo]: ticks_per_rev {s.ticks_per_rev} but {t.family} servos "
                                    f"have {t.ticks_per_rev} ticks per turn")
    bauds = sorted(t.baud_codes.values())
    if robot.bus.baudrate not in bauds:
        raise RobotDescriptionError(f"[bus]: baudrate {robot.bus.baudrate} is not one {t.family} servos "
                                    f"support; use one of {', '.join(map(str, bauds))}")
    rated = dict(t.extra.get("no_load_speed", {})).get(s.model_number)
    if rated is not None and s.no_load_speed > rated * NO_LOAD_TOLERANCE:
        raise RobotDescriptionError(
            f"[servo]: no_load_speed {s.no_load_speed:g} rad/s is above the {t.model_name(s.model_number)} "
            f"data sheet's {rated:.2f} rad/s; use the data sheet's figure")
    v_top = t.velocity_unit * t.velocity_cap_max
    if s.no_load_speed > v_top:
        raise RobotDescriptionError(f"[servo]: no_load_speed {s.no_load_speed:g} rad/s is beyond the "
                                    f"velocity register's range ({v_top:.1f} rad/s)")
    a_step = t.acceleration_unit
    a_top = s.stall_torque / s.armature if s.armature > 0 else t.acceleration_unit * t.acceleration_cap_max
    lo, hi = t.position_range
    for j in robot.joints:
        where = f"joint {j.name!r}"
        if not lo <= j.zero_ticks <= hi:
            raise RobotDescriptionError(f"{where}: zero_ticks {j.zero_ticks} is outside the encoder range {lo}..{hi}")
        ends = sorted(j.to_ticks(q, s.ticks_per_rev) for q in (j.lower, j.upper))
        if ends[0] < lo or ends[1] > hi:
            reach = sorted(j.to_radians(x, s.ticks_per_rev) for x in (lo, hi))
            raise RobotDescriptionError(
                f"{where}: limits {j.lower:g}..{j.upper:g} rad map to ticks {ends[0]}..{ends[1]}, outside "
                f"the encoder range {lo}..{hi} (with zero_ticks {j.zero_ticks}: {reach[0]:.2f}..{reach[1]:.2f} rad)")
        if not j.max_velocity < s.no_load_speed:
            raise RobotDescriptionError(
                f"{where}: max_velocity {j.max_velocity:g} rad/s must be below the servo's no-load speed "
                f"{s.no_load_speed:g} rad/s ([servo] no_load_speed)")
        if j.max_acceleration < a_step:
            raise RobotDescriptionError(
                f"{where}: max_acceleration {j.max_acceleration:g} rad/s² is below one step of the "
                f"{t.family} acceleration register ({a_step:.3g} rad/s²)")
        if j.max_acceleration > a_top:
            raise RobotDescriptionError(
                f"{where}: max_acceleration {j.max_acceleration:g} rad/s² is more than the servo can give "
                f"({a_top:.0f} rad/s²: stall_torque / armature, or the register's top)")
