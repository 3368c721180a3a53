"""The retargeting pipeline: rules → smooth → resample → soft clamp → velocity cap → acceleration cap.

A robot with a kinematics stage first takes its stage's task-space targets through the same
stages and the stage's workspace (`retarget.task_space`); the servo angles the stage solves
then join the other joints for the joint caps, so every servo keeps its own caps.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dyadbot import limits
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion
from dyadbot.robot import RobotDescription
from dyadbot.trajectory import RobotTrack, Trajectory
from retarget.limits import cap_acceleration, cap_velocity, soft_clamp
from retarget.resample import n_output_frames, resample, smooth
from retarget.rules import PoseRotations, evaluate_rule
from retarget.task_space import TaskSpaceResult, retarget_targets

DEFAULT_RATE = 100.0


@dataclass(frozen=True)
class JointSummary:
    """What the safety stages did to one joint (fractions are of output samples)."""

    joint: str
    soft_clamped: float  # fraction of samples inside the soft margin of a limit
    beyond_limit: float  # fraction where the human motion asked for more than the limit
    velocity_capped: float  # fraction changed by the velocity cap
    smoothing_width: int  # moving-average width (samples) the acceleration cap needed; 1 = none
    max_change: float  # largest |output − demand| in radians (a target's unit for targets)
    reach_limited: float = 0.0  # targets: fraction the kinematics stage's reach pulled back


@dataclass(frozen=True)
class RetargetSummary:
    robot: str
    person: str
    joints: tuple[JointSummary, ...]
    targets: tuple[JointSummary, ...] = ()  # a kinematics stage's task-space targets

    def to_dict(self) -> dict:
        return {"robot": self.robot, "person": self.person,
                "joints": [asdict(j) for j in self.joints],
                "targets": [asdict(t) for t in self.targets]}

    def format(self) -> str:
        lines = [f"{self.robot} ← {self.person}",
                 f"  {'joint':22s} {'soft':>6s} {'beyond':>7s} {'v-cap':>6s} {'a-win':>6s} {'maxΔ':>7s}"]
        for j in self.joints:
            lines.append(
                f"  {j.joint:22s} {j.soft_clamped:6.1%} {j.beyond_limit:7.1%} "
                f"{j.velocity_capped:6.1%} {j.smoothing_width:6d} {j.max_change:7.3f}"
            )
        if self.targets:
            lines.append(f"  {'target':22s} {'soft':>6s} {'beyond':>7s} {'v-cap':>6s} {'a-win':>6s} "
                         f"{'maxΔ':>7s} {'reach':>6s}")
            for t in self.targets:
                lines.append(
                    f"  {t.joint:22s} {t.soft_clamped:6.1%} {t.beyond_limit:7.1%} "
                    f"{t.velocity_capped:6.1%} {t.smoothing_width:6d} {t.max_change:7.3f} "
                    f"{t.reach_limited:6.1%}")
        return "\n".join(lines)


def retarget_person(motion: DyadMotion, robot: RobotDescription, person: int = 0,
                    rate: float = DEFAULT_RATE) -> tuple[RobotTrack, RetargetSummary]:
    """Map one person of `motion` onto `robot`, at `rate` Hz, within every limit and cap."""
    if not rate > 0:
        raise InputError(f"control rate must be positive, got {rate}")
    n_out = n_output_frames(motion.n_frames, motion.fps, rate)
    if n_out > limits.cap("MAX_FRAMES"):
        raise InputError(
            f"{motion.source or 'motion'}: {motion.duration:.1f} s at {rate:g} Hz would be {n_out} samples, "
            f"more than the cap of {limits.cap('MAX_FRAMES'):g}; lower --rate or split the motion "
            f"({limits.env_name('MAX_FRAMES')} changes the cap)")
    poses = motion.poses[person]
    rot = PoseRotations(poses)
    expressions, speaking = motion.expressions[person], np.asarray(motion.speaking[person])
    driven = set(robot.driven_joints)
    free = [k for k, j in enumerate(robot.joints) if j.name not in driven]
    lower = np.array([j.lower for j in robot.joints])
    upper = np.array([j.upper for j in robot.joints])
    margin = robot.retarget.soft_margin
    demand = np.zeros((n_out, len(robot.joints)))
    if free:
        rules = np.column_stack([evaluate_rule(robot.joints[k].rule, rot, expressions,
                                               robot.joints[k].rest, speaking) for k in free])
        demand[:, free] = resample(smooth(rules, motion.fps, robot.retarget.smooth_hz), motion.fps, rate)
    q = soft_clamp(demand, lower, upper, margin)
    task = None
    if robot.kinematics is not None:
        task = retarget_targets(robot.kinematics, rot, expressions, speaking, motion.fps, rate,
                                robot.retarget.smooth_hz)
        cols = [robot.joint_names.index(n) for n in robot.kinematics.joint_names]
        demand[:, cols] = q[:, cols] = task.joints
    q, v_changed = cap_velocity(q, np.array([j.max_velocity for j in robot.joints]), rate)
    q, widths = cap_acceleration(q, np.array([j.max_acceleration for j in robot.joints]), rate)
    q = np.clip(q, lower, upper)
    summary = RetargetSummary(robot.name, motion.names[person], tuple(
        JointSummary(
            joint=j.name,
            soft_clamped=float(np.mean((demand[:, k] > upper[k] - margin) | (demand[:, k] < lower[k] + margin))),
            beyond_limit=float(np.mean((demand[:, k] > upper[k]) | (demand[:, k] < lower[k]))),
            velocity_capped=float(np.mean(v_changed[:, k])),
            smoothing_width=int(widths[k]),
            max_change=float(np.max(np.abs(q[:, k] - demand[:, k]))),
        )
        for k, j in enumerate(robot.joints)
    ), targets=_target_summaries(robot, task))
    return RobotTrack(robot.name, robot.joint_names, q), summary


def _target_summaries(robot: RobotDescription, task: TaskSpaceResult | None) -> tuple[JointSummary, ...]:
    """What the task-space stages and the stage's reach did to each target."""
    if task is None:
        return ()
    kin = robot.kinematics
    lo, hi, m = kin.array("lower"), kin.array("upper"), kin.array("soft_margin")
    d, x = task.demand, task.targets
    return tuple(
        JointSummary(
            joint=t.name,
            soft_clamped=float(np.mean((d[:, k] > hi[k] - m[k]) | (d[:, k] < lo[k] + m[k]))),
            beyond_limit=float(np.mean((d[:, k] > hi[k]) | (d[:, k] < lo[k]))),
            velocity_capped=float(np.mean(task.velocity_capped[:, k])),
            smoothing_width=int(task.widths[k]),
            max_change=float(np.max(np.abs(x[:, k] - d[:, k]))),
            reach_limited=float(np.mean(task.reach_limited)),
        )
        for k, t in enumerate(kin.targets))


def retarget_motion(motion: DyadMotion, robots: list[RobotDescription], rate: float = DEFAULT_RATE,
                    mirror: bool = False) -> tuple[Trajectory, list[RetargetSummary]]:
    """Person 1 → robots[0], person 2 → robots[1].

    A one-person motion drives robots[0] only, or — with `mirror` — both robots, the second
    performing the left/right mirror image (as a partner facing the first would).
    """
    if not robots:
        raise InputError("no robot given to retarget onto")
    if motion.n_people == 2:
        if mirror:
            raise InputError("--mirror is for one-person motion; this file holds two people")
        if len(robots) != 2:
            raise InputError("this motion holds two people; give two robots (one per person)")
        people = [(motion, 0, robots[0]), (motion, 1, robots[1])]
    elif mirror:
        if len(robots) != 2:
            raise InputError("--mirror drives two robots; give two robots")
        from dyadbot.mirror import mirror_motion

        people = [(motion, 0, robots[0]), (mirror_motion(motion), 0, robots[1])]
    else:
        people = [(motion, 0, robots[0])]
    results = [retarget_person(m, robot, i, rate) for m, i, robot in people]
    traj = Trajectory(rate, tuple(tr for tr, _ in results), source=motion.source)
    return traj, [s for _, s in results]
