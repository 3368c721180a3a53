"""robot.toml's `[kinematics]`: a named stage, its task-space targets, and the servos it drives.

    [kinematics]
    stage = "reachy-mini-head"          # a name in dyadbot.kinematics.registry

    [[kinematics.targets]]              # one per target of the stage, any order
    name = "head_pitch"
    lower = -0.6                        # the target's unit (rad or m, the stage says which)
    upper = 0.6
    max_velocity = 3.0                  # unit/s
    max_acceleration = 40.0             # unit/s²
    rest = 0.0                          # optional, default 0
    soft_margin = 0.05                  # optional, default [retarget] soft_margin
    retarget = { rule = "euler", chain = ["neck", "head"], order = "YXZ", component = 1 }

The servos the stage drives are `[[joints]]` entries without `retarget` or `rest`: their
rest is what the stage solves for the targets' rest, which must lie inside their ranges.
"""

from __future__ import annotations

from dataclasses import dataclass

from dyadbot.errors import KinematicsError, RobotDescriptionError, RobotExtraMissing
from dyadbot.kinematics.registry import lookup
from dyadbot.kinematics.stage import UNITS, KinematicsSpec, KinematicsStage, TargetSpec
from dyadbot.robot_package import install_hint
from dyadbot.robot_rules import parse_rule
from dyadbot.robot_table import Table


@dataclass(frozen=True)
class KinematicsTable:
    """`[kinematics]` as read, before the stage is created."""

    stage_name: str
    stage_class: type[KinematicsStage]
    targets: tuple[TargetSpec, ...]

    @property
    def driven(self) -> tuple[str, ...]:
        return tuple(self.stage_class.joints)


def parse_kinematics(raw: object, default_margin: float) -> KinematicsTable:
    """Read `[kinematics]` (no stage is created yet); every problem is one line."""
    t = Table(raw, "[kinematics]")
    name = t.get("stage", str)
    cls = lookup(name)
    raw_targets = t.get("targets", list)
    t.done()
    if len(cls.units) != len(cls.targets) or any(u not in UNITS for u in cls.units):
        raise KinematicsError(f"[kinematics]: stage {name!r} declares bad units {cls.units!r}")
    given: dict[str, TargetSpec] = {}
    for k, entry in enumerate(raw_targets):
        tt = Table(entry, f"[[kinematics.targets]] #{k + 1}")
        tname = tt.get("name", str)
        tt.where = f"target {tname!r}"
        if tname not in cls.targets:
            raise RobotDescriptionError(f"[[kinematics.targets]]: {tname!r} is not a target of stage "
                                        f"{name!r}; its targets are {', '.join(cls.targets)}")
        if tname in given:
            raise RobotDescriptionError(f"[[kinematics.targets]]: {tname!r} is given twice")
        spec = TargetSpec(
            name=tname, unit=cls.units[cls.targets.index(tname)],
            lower=tt.get("lower", float), upper=tt.get("upper", float),
            max_velocity=tt.positive("max_velocity"), max_acceleration=tt.positive("max_acceleration"),
            rest=tt.get("rest", float, 0.0), soft_margin=tt.get("soft_margin", float, default_margin),
            rule=parse_rule(tt.get("retarget", dict), f"target {tname!r} retarget"))
        tt.done()
        _check_target(spec)
        given[tname] = spec
    missing = [n for n in cls.targets if n not in given]
    if missing:
        raise RobotDescriptionError(f"[kinematics]: stage {name!r} needs a [[kinematics.targets]] "
                                    f"entry for {', '.join(missing)}")
    return KinematicsTable(name, cls, tuple(given[n] for n in cls.targets))


def _check_target(t: TargetSpec) -> None:
    where = f"target {t.name!r}"
    if t.lower >= t.upper:
        raise RobotDescriptionError(f"{where}: lower {t.lower} must be below upper {t.upper}")
    if not t.lower <= t.rest <= t.upper:
        raise RobotDescriptionError(f"{where}: rest {t.rest} is outside [{t.lower}, {t.upper}]")
    if t.soft_margin < 0 or 2 * t.soft_margin >= t.upper - t.lower:
        raise RobotDescriptionError(f"{where}: soft_margin {t.soft_margin} must be >= 0 and leave a "
                                    f"range ({t.unit})")


def build_kinematics(table: KinematicsTable, joints: tuple, margin: float, robot: str,
                     extra: str | None) -> tuple[KinematicsSpec, dict[str, float]]:
    """Create the stage, check that the targets' rest is reachable inside the motors' ranges,
    and return the spec with each driven servo's rest angle."""
    by_name = {j.name: j for j in joints}
    missing = [n for n in table.driven if n not in by_name]
    if missing:
        raise RobotDescriptionError(f"[kinematics]: stage {table.stage_name!r} drives "
                                    f"{', '.join(missing)}; add a [[joints]] entry for each")
    try:
        stage = table.stage_class()
    except ModuleNotFoundError as e:
        raise RobotExtraMissing(install_hint(robot, extra, (e.name or "?").split(".")[0])) from None
    except RobotDescriptionError:
        raise
    except Exception as e:  # noqa: BLE001 - a stage's own failure, shown as one line
        raise KinematicsError(f"[kinematics]: stage {table.stage_name!r} cannot start "
                              f"({type(e).__name__}: {' '.join(str(e).split())})") from None
    driven = [by_name[n] for n in table.driven]
    spec = KinematicsSpec(table.stage_name, table.targets, table.stage_class,
                          joint_lower=tuple(j.lower + margin for j in driven),
                          joint_upper=tuple(j.upper - margin for j in driven))
    spec.use_stage(stage)
    workspace = spec.workspace
    q_rest = stage.solve(workspace.rest[None])[0]
    if not workspace.allowed_joints(q_rest[None])[0]:
        shown = ", ".join(f"{j.name} {q:.3f}" for j, q in zip(driven, q_rest, strict=True))
        raise RobotDescriptionError(
            f"[kinematics]: the targets' rest pose solves to {shown} rad, not inside every motor's "
            f"range less the soft margin {margin:g}; change the targets' rest or the joints' limits")
    return spec, {j.name: float(q) for j, q in zip(driven, q_rest, strict=True)}
