"""MJCF files that ship inside an installed Python package, named in robot.toml.

A robot whose maker publishes its MJCF and meshes in a Python package (Pollen Robotics'
`reachy_mini`) is described without copying them: robot.toml says

    mjcf = "package:reachy_mini/descriptions/reachy_mini/mjcf/reachy_mini.xml"
    extra = "reachy"          # the dyadbot extra that installs the package

and the loader finds the package's folder with `importlib.util.find_spec`, which locates it
without importing it (importing `reachy_mini` costs a second and needs GStreamer). The path
after the package name is relative to the package's folder and must stay inside it; every
file the MJCF references must be inside that folder too (`dyadbot.robot_mjcf`). When the
package is not installed, the error is one line naming the robot and the install command.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

from dyadbot.errors import RobotDescriptionError, RobotExtraMissing

PREFIX = "package:"
PACKAGE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
EXTRA_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*")


@dataclass(frozen=True)
class PackagePath:
    """`package:<package>/<path>` split into its parts."""

    package: str
    path: str


def is_package_path(value: str) -> bool:
    return value.startswith(PREFIX)


def parse_package_path(value: str) -> PackagePath:
    """Split `package:<package>/<path>`, or raise one line saying what the form is."""
    rest = value[len(PREFIX):]
    package, _, path = rest.partition("/")
    if not PACKAGE_NAME.fullmatch(package) or not path:
        raise RobotDescriptionError(
            f"'mjcf' = {value!r}: the package form is 'package:<python package>/<path inside it>', "
            "e.g. 'package:reachy_mini/descriptions/reachy_mini/mjcf/reachy_mini.xml'")
    return PackagePath(package, path)


def check_extra(value: object) -> str:
    """robot.toml's `extra`: the name of a dyadbot extra (letters, digits, '-' and '_')."""
    if not isinstance(value, str) or not EXTRA_NAME.fullmatch(value):
        raise RobotDescriptionError(f"'extra' must name a dyadbot extra such as \"reachy\", got {value!r}")
    return value


def install_hint(robot: str, extra: str | None, package: str) -> str:
    """The one line a user sees when the package a robot needs is missing."""
    if extra:
        return f"{robot} needs `pip install 'dyadbot[{extra}]'` (the Python package {package!r} is not installed)"
    return f"{robot} needs the Python package {package!r}; install it with pip"


def package_folder(package: str, robot: str, extra: str | None) -> Path:
    """The folder of an installed package, found without importing it."""
    try:
        spec = find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.origin or spec.origin in ("built-in", "frozen"):
        raise RobotExtraMissing(install_hint(robot, extra, package))
    return Path(spec.origin).resolve().parent


def resolve_package_file(value: str, robot: str, extra: str | None) -> tuple[Path, Path]:
    """(the file, the package folder it must stay in) for `package:<package>/<path>`."""
    pp = parse_package_path(value)
    root = package_folder(pp.package, robot, extra)
    rel = Path(pp.path)
    if rel.is_absolute() or ".." in rel.parts:
        raise RobotDescriptionError(f"'mjcf' = {value!r}: the path after the package name must "
                                    "stay inside the package (no '..', not absolute)")
    full = (root / rel).resolve()
    if not full.is_relative_to(root):
        raise RobotDescriptionError(f"'mjcf' = {value!r} leads out of the package folder {root}")
    if full.suffix.lower() != ".xml":
        raise RobotDescriptionError(f"'mjcf' = {value!r}: an MJCF file name ends in .xml")
    if not full.is_file():
        raise RobotDescriptionError(
            f"MJCF file {full} not found in the installed package {pp.package!r}; the package's "
            "version may not be the one this robot.toml was written for")
    return full, root
