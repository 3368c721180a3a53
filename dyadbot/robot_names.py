"""Robot names, and telling a name from a path.

A robot is known by a short name (`desk-dxl`): letters, digits, `-` and `_`, no dots or
slashes. Data files (trajectories) carry only such names; a path to a robot.toml is accepted
only from the user (the command line, or code), never from a file (docs/robot-description.md,
"Which robot.toml decides").
"""

from __future__ import annotations

import os
import re

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")


def is_robot_name(value: object) -> bool:
    return isinstance(value, str) and NAME_PATTERN.fullmatch(value) is not None


def looks_like_path(value: str | os.PathLike) -> bool:
    """Whether the user meant a file or folder: a PathLike, a separator, `~`, or `.toml`."""
    if isinstance(value, os.PathLike):
        return True
    text = str(value)
    return ("/" in text or os.sep in text or text.startswith(("~", "."))
            or text.lower().endswith(".toml"))


def name_problem(value: object) -> str | None:
    """Why `value` cannot be a robot name, or None when it can."""
    if is_robot_name(value):
        return None
    if isinstance(value, str) and looks_like_path(value):
        return (f"{value!r} is a path, not a robot name; a data file names its robots and never "
                "points at a robot.toml (name the robot on the command line: --robots NAME_OR_PATH)")
    return (f"{value!r} is not a robot name (letters, digits, '-' and '_', at most 64, "
            "starting with a letter or digit)")
