"""The kinematics stages robot.toml can name.

Built in: `reachy-mini-head` (Pollen Robotics' Reachy Mini, through the vendor's own
kinematics; needs `pip install 'dyadbot[reachy]'`). A Python package adds its own stage by
declaring an entry point in the group `dyadbot.kinematics`
(`my-arm = "my_package.kinematics:MyArmStage"`, a `KinematicsStage` subclass); code, such
as a test, can also `register` one. Looking a stage up loads its class only; creating it
(which may import a vendor's package) happens when the robot loads.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from dyadbot.errors import KinematicsError
from dyadbot.kinematics.stage import KinematicsStage

ENTRY_POINT_GROUP = "dyadbot.kinematics"
BUILT_IN = {"reachy-mini-head": "dyadbot.kinematics.reachy_mini:ReachyMiniHead"}

_registered: dict[str, type[KinematicsStage]] = {}


def register(name: str, stage: type[KinematicsStage]) -> None:
    """Make `stage` available under `name` in this process."""
    _registered[name] = stage


def _plugins() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def stage_names() -> tuple[str, ...]:
    """Every stage name robot.toml may use, sorted."""
    return tuple(sorted({*BUILT_IN, *_plugins(), *_registered}))


def lookup(name: str) -> type[KinematicsStage]:
    """The stage class called `name`, or one line naming the stages there are."""
    if name in _registered:
        return _registered[name]
    target = BUILT_IN.get(name) or _plugins().get(name)
    if target is None:
        raise KinematicsError(
            f"[kinematics]: unknown stage {name!r}; known stages: {', '.join(stage_names())} "
            f"(a Python package adds one under the entry-point group {ENTRY_POINT_GROUP!r})")
    module, _, attr = target.partition(":")
    try:
        stage = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as e:
        raise KinematicsError(f"[kinematics]: stage {name!r} ({target}) cannot be loaded: "
                              f"{type(e).__name__}: {e}") from None
    if not (isinstance(stage, type) and issubclass(stage, KinematicsStage)):
        raise KinematicsError(f"[kinematics]: stage {name!r} ({target}) is not a KinematicsStage")
    return stage
