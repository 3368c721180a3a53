"""What a kinematics stage is, and how robot.toml describes its targets.

A stage maps K task-space targets (say head pitch/roll/yaw, head x/y/z and body yaw) to M
servo angles (body yaw and six Stewart-platform motors) and back. It knows nothing of
limits: those are robot.toml's (`TargetSpec` for the targets, the `[[joints]]` for the
motors), and `dyadbot.kinematics.workspace.Workspace` combines them with the stage.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from dyadbot.robot_rules import RetargetRule

UNITS = ("rad", "m")


class KinematicsStage(ABC):
    """Task-space targets ↔ servo angles for one robot design.

    Subclasses set the class attributes (readable without creating the stage, which may
    import a vendor's package) and implement `solve` and `forward`."""

    name: str = ""
    targets: tuple[str, ...] = ()  # input names, the columns of `solve`'s input
    units: tuple[str, ...] = ()  # per target: "rad" or "m"
    joints: tuple[str, ...] = ()  # the servos it drives, the columns of `solve`'s output

    @abstractmethod
    def solve(self, x: np.ndarray) -> np.ndarray:
        """(N, K) targets → (N, M) servo angles; a row the stage cannot reach is NaN."""

    @abstractmethod
    def forward(self, q: np.ndarray) -> np.ndarray:
        """(N, M) servo angles → (N, K) targets, the rows read as one path that starts from
        the stage's rest (numerical forward kinematics may need the path to converge)."""


@dataclass(frozen=True)
class TargetSpec:
    """One task-space target as robot.toml's `[[kinematics.targets]]` gives it."""

    name: str
    unit: str  # "rad" or "m", from the stage
    lower: float
    upper: float
    max_velocity: float  # unit/s
    max_acceleration: float  # unit/s²
    rest: float
    soft_margin: float  # kept free inside each limit (the target's unit)
    rule: RetargetRule


@dataclass(frozen=True)
class KinematicsSpec:
    """robot.toml's `[kinematics]`: the stage, its targets in the stage's order, and the
    ranges of the servos it drives (the soft margin already taken off).

    The stage object is made once per process, on first use (`stage`, `workspace`), and is
    not pickled: a vendor's solver (a Rust object) cannot cross into the bus process, which
    never needs it."""

    stage_name: str
    targets: tuple[TargetSpec, ...]
    stage_class: type[KinematicsStage] = field(repr=False)
    joint_lower: tuple[float, ...] = ()
    joint_upper: tuple[float, ...] = ()

    @property
    def target_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.targets)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The servos the stage drives, in the order of its `solve` columns."""
        return tuple(self.stage_class.joints)

    def array(self, key: str) -> np.ndarray:
        """One field of every target as an array (`lower`, `upper`, `rest`, ...)."""
        return np.array([getattr(t, key) for t in self.targets], dtype=float)

    @property
    def stage(self) -> KinematicsStage:
        if "_stage" not in self.__dict__:
            self.__dict__["_stage"] = self.stage_class()
        return self.__dict__["_stage"]

    @property
    def workspace(self):
        """The `dyadbot.kinematics.workspace.Workspace` of these targets and servos."""
        if "_workspace" not in self.__dict__:
            from dyadbot.kinematics.workspace import Workspace

            self.__dict__["_workspace"] = Workspace(
                stage=self.stage, lower=self.array("lower"), upper=self.array("upper"),
                rest=self.array("rest"), joint_lower=np.array(self.joint_lower),
                joint_upper=np.array(self.joint_upper))
        return self.__dict__["_workspace"]

    def use_stage(self, stage: KinematicsStage) -> None:
        """Take an already created stage (the robot loader's, which checked it)."""
        self.__dict__["_stage"] = stage
        self.__dict__.pop("_workspace", None)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("_stage", "_workspace")}
