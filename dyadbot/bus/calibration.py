"""Per-robot calibration files: the tick reading of each joint at its zero pose.

Stored as JSON in `<user config>/calibration/<robot>.json` (see `dyadbot.robot.
user_config_dir`), written by `dyadbot calibrate`. Without a file, robot.toml's
`zero_ticks` and `direction` are used as they are.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from dyadbot.atomic import atomic_output
from dyadbot.bus.errors import CalibrationError
from dyadbot.bus.joints import JointMap
from dyadbot.robot import RobotDescription, user_config_dir

FORMAT = 1


@dataclass(frozen=True)
class Calibration:
    robot: str
    zero_ticks: dict[str, int]
    direction: dict[str, int] = field(default_factory=dict)
    created: str = ""
    path: Path | None = None

    def to_json(self) -> dict:
        return {"format": FORMAT, "robot": self.robot, "created": self.created,
                "joints": {name: {"zero_ticks": z, **({"direction": self.direction[name]}
                                                        if name in self.direction else {})}
                           for name, z in self.zero_ticks.items()}}


def calibration_path(robot_name: str) -> Path:
    return user_config_dir() / "calibration" / f"{robot_name}.json"


def load_calibration(robot: RobotDescription, path: str | Path | None = None) -> Calibration | None:
    """The robot's calibration, or None when it has none. A bad file is a CalibrationError."""
    p = Path(path) if path is not None else calibration_path(robot.name)
    if not p.exists():
        if path is not None:
            raise CalibrationError(f"calibration file {p} not found")
        return None
    fix = (f"run `dyadbot calibrate --robot {robot.name} --port PORT` again, or delete {p} "
           "to use robot.toml's zero_ticks")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"not a format-{FORMAT} dyadbot calibration")
        if data.get("robot") != robot.name:
            raise ValueError(f"it is for robot {data.get('robot')!r}, not {robot.name!r}")
        joints = data["joints"]
        zero, direction = {}, {}
        for name, entry in joints.items():
            if name not in robot.joint_names:
                raise ValueError(f"unknown joint {name!r}")
            z = entry["zero_ticks"]
            if not isinstance(z, int) or isinstance(z, bool):
                raise ValueError(f"joint {name!r}: zero_ticks must be an integer")
            zero[name] = z
            if "direction" in entry:
                if entry["direction"] not in (1, -1):
                    raise ValueError(f"joint {name!r}: direction must be 1 or -1")
                direction[name] = entry["direction"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, AttributeError,
            ValueError) as e:
        raise CalibrationError(f"calibration file {p} is corrupt ({e}); {fix}") from None
    cal = Calibration(robot.name, zero, direction, str(data.get("created", "")), p)
    check_fits(robot, cal, where=str(p))
    return cal


def check_fits(robot: RobotDescription, cal: Calibration, where: str = "calibration") -> None:
    """Every joint's limits must map inside the encoder range with this calibration."""
    jm = joint_map(robot, cal, check=False)
    lo, hi = 0, robot.servo.ticks_per_rev - 1
    for k, j in enumerate(robot.joints):
        ends = [int(round(jm.zero[k] + jm.direction[k] * q * jm.scale)) for q in (j.lower, j.upper)]
        if min(ends) < lo or max(ends) > hi:
            raise CalibrationError(
                f"{where}: with zero at {int(jm.zero[k])} ticks, joint {j.name!r}'s limits map to ticks "
                f"{min(ends)}..{max(ends)}, outside the encoder range {lo}..{hi}; re-seat the servo horn "
                f"nearer the middle of its range and run `dyadbot calibrate --robot {robot.name}` again"
            )


def joint_map(robot: RobotDescription, cal: Calibration | None, check: bool = True) -> JointMap:
    if cal is None:
        return JointMap.build(robot)
    if check:
        check_fits(robot, cal)
    return JointMap.build(robot, cal.zero_ticks, cal.direction)


def save_calibration(cal: Calibration, path: str | Path | None = None) -> Path:
    p = Path(path) if path is not None else calibration_path(cal.robot)
    p.parent.mkdir(parents=True, exist_ok=True)
    created = cal.created or datetime.now(timezone.utc).isoformat(timespec="seconds")
    data = Calibration(cal.robot, cal.zero_ticks, cal.direction, created).to_json()
    with atomic_output(p) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return p
