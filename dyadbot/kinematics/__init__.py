"""Kinematics stages: task-space targets → servo angles, for robots whose servos do not map
one to one onto what a person does (a Stewart-platform head: six motors for one head pose).

robot.toml names a stage (`[kinematics] stage = "reachy-mini-head"`) and gives each of its
task-space targets limits, caps, a rest value and a retarget rule (`[[kinematics.targets]]`);
the stage drives some of the robot's servos (docs/robot-description.md, "Kinematics
stages"). Stages are looked up by name in a small registry (`registry`): the ones dyadbot
ships, and any a Python package adds under the entry-point group `dyadbot.kinematics`.

`Workspace` holds what the stage may do — the targets' limits and the motors' ranges, with
the stage's own reach between them — and is what the retarget pipeline, the streaming
limiter (`retarget.task_limiter.TaskLimiter`) and the MuJoCo check all use.
"""

from dyadbot.kinematics.registry import lookup, register, stage_names
from dyadbot.kinematics.stage import KinematicsSpec, KinematicsStage, TargetSpec
from dyadbot.kinematics.workspace import Projection, Workspace

__all__ = ["KinematicsSpec", "KinematicsStage", "Projection", "TargetSpec", "Workspace", "lookup",
           "register", "stage_names"]
