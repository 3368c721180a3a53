"""Check a trajectory in simulation: tracking, limits, saturation, speed and contacts.

`check_trajectory` seats the trajectory's robots on the table (sim.scene), runs the
commands through the physics (sim.simulate) and measures per joint and per contact
category what docs/simulation.md describes. The verdict fails, with one short line per
reason, on any contact, on commands outside the limits or over max_velocity, on a
tracking error above TRACKING_MAX_ERROR, or on saturation for more than
SATURATION_MAX_FRACTION of the time.

A robot with a kinematics stage is also judged in its task space: the stage's forward
kinematics of the commanded servo angles gives each target over time, which must stay
inside its robot.toml limits (within TARGET_LIMIT_EPS) and under its velocity cap (a
warning beyond SPEED_TOLERANCE, since the joints' own caps are what the servos see). A robot
with closed chains (equality constraints in its MJCF) fails when a chain opens by more than
CHAIN_MAX_GAP in the simulation.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from dyadbot.robot import RobotDescription
from dyadbot.trajectory import Trajectory
from sim.contacts import ContactSummary, summarise
from sim.scene import build_scene
from sim.simulate import SimResult, simulate
from sim.tracks import match_tracks

# Thresholds (docs/simulation.md explains each figure).
LIMIT_EPS = 1e-3  # rad: a command this close to a limit counts as "at the limit"
SATURATION_FORCE = 0.98  # |actuator force| ≥ this × stall torque counts as saturated
SATURATION_MAX_FRACTION = 0.20  # fail when saturated longer than this share of the time
SPEED_TOLERANCE = 0.01  # fail when a commanded speed exceeds max_velocity by more than 1 %
ACCEL_TOLERANCE = 0.01  # warn when a commanded acceleration exceeds the cap by more than 1 %
TRACKING_MAX_ERROR = 0.20  # rad: fail when |sim - command| ever exceeds this
TARGET_LIMIT_EPS = {"rad": 1e-3, "m": 1e-4}  # a target this far past a limit is outside it
CHAIN_MAX_GAP = 1e-3  # m: fail when a closed chain opens wider than this

THRESHOLDS = {
    "limit_eps_rad": LIMIT_EPS,
    "saturation_force_fraction": SATURATION_FORCE,
    "saturation_max_time_fraction": SATURATION_MAX_FRACTION,
    "speed_tolerance": SPEED_TOLERANCE,
    "acceleration_tolerance": ACCEL_TOLERANCE,
    "tracking_max_error_rad": TRACKING_MAX_ERROR,
    "target_limit_eps": dict(TARGET_LIMIT_EPS),
    "chain_max_gap_m": CHAIN_MAX_GAP,
}


@dataclass(frozen=True)
class JointReport:
    """Figures of one joint over the whole trajectory (radians, seconds)."""

    seat: int
    robot: str
    joint: str
    rms_error: float
    max_error: float
    at_limit_fraction: float  # commanded within LIMIT_EPS of (or beyond) a limit
    outside_limits: int  # samples commanded beyond a limit
    saturation_fraction: float
    max_command_speed: float
    max_sim_speed: float
    max_velocity: float
    command_speed_over_fraction: float
    sim_speed_over_fraction: float
    max_command_acceleration: float
    max_acceleration: float
    command_acceleration_over_fraction: float


@dataclass(frozen=True)
class TargetReport:
    """One task-space target of a kinematics stage, from the commanded servo angles."""

    seat: int
    robot: str
    target: str
    unit: str
    lower: float
    upper: float
    min_value: float
    max_value: float
    outside_limits: int  # samples beyond a limit by more than TARGET_LIMIT_EPS
    max_speed: float  # unit/s
    max_velocity: float


@dataclass(frozen=True)
class ChainReport:
    """How far one seat's closed chains (equality constraints) opened in the simulation."""

    seat: int
    robot: str
    constraints: int
    max_gap: float  # m (or rad for angular constraints)
    rms_gap: float


@dataclass(frozen=True)
class CheckReport:
    robots: tuple[str, ...]
    fps: float
    duration: float
    joints: tuple[JointReport, ...]
    contacts: tuple[ContactSummary, ...]
    reasons: tuple[str, ...]
    warnings: tuple[str, ...] = ()
    wall_seconds: float = 0.0
    thresholds: dict = field(default_factory=lambda: dict(THRESHOLDS))
    targets: tuple[TargetReport, ...] = ()
    chains: tuple[ChainReport, ...] = ()

    @property
    def passed(self) -> bool:
        return not self.reasons

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    def joint(self, robot_or_seat: str | int, joint: str) -> JointReport:
        for j in self.joints:
            if j.joint == joint and robot_or_seat in (j.seat, j.robot):
                return j
        raise KeyError(f"no joint {joint!r} for {robot_or_seat!r} in the report")

    def to_json(self) -> dict:
        """A JSON-serialisable dict of the whole report."""
        return {
            "passed": self.passed,
            "reasons": list(self.reasons),
            "warnings": list(self.warnings),
            "robots": list(self.robots),
            "fps": self.fps,
            "duration_s": self.duration,
            "thresholds": dict(self.thresholds),
            "joints": [asdict(j) for j in self.joints],
            "targets": [asdict(t) for t in self.targets],
            "chains": [asdict(c) for c in self.chains],
            "contacts": [c.to_json() for c in self.contacts],
            "timing": {"wall_s": self.wall_seconds, "realtime_factor": _finite(self.realtime_factor)},
        }

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2)

    def format_table(self) -> str:
        """A terminal table: one row per joint, then contacts and the verdict."""
        head = (f"{'joint':<34} {'err rms':>7} {'err max':>7} {'@lim%':>5} {'sat%':>5} "
                f"{'v cmd':>6} {'v sim':>6} {'v cap':>5} {'a cmd':>6} {'a cap':>5}")
        lines = [f"MuJoCo check of {' + '.join(self.robots)}: {self.duration:.2f} s at {self.fps:g} Hz"
                 f" ({self.realtime_factor:.0f}x real time)", head, "-" * len(head)]
        for j in self.joints:
            flag = "!" if (j.max_command_speed > j.max_velocity * (1 + SPEED_TOLERANCE)
                           or j.max_error > TRACKING_MAX_ERROR
                           or j.saturation_fraction > SATURATION_MAX_FRACTION
                           or j.outside_limits) else " "
            lines.append(
                f"{flag}{f's{j.seat} {j.robot}.{j.joint}':<33} {j.rms_error:7.3f} {j.max_error:7.3f} "
                f"{100 * j.at_limit_fraction:5.1f} {100 * j.saturation_fraction:5.1f} "
                f"{j.max_command_speed:6.2f} {j.max_sim_speed:6.2f} {j.max_velocity:5.1f} "
                f"{j.max_command_acceleration:6.1f} {j.max_acceleration:5.1f}")
        if self.targets:
            lines.append(f"{'target (kinematics stage)':<34} {'min':>8} {'max':>8} {'lower':>8} "
                         f"{'upper':>8} {'v max':>7} {'v cap':>6}")
        for t in self.targets:
            flag = "!" if t.outside_limits else " "
            lines.append(f"{flag}{f's{t.seat} {t.robot}.{t.target} ({t.unit})':<33} {t.min_value:8.3f} "
                         f"{t.max_value:8.3f} {t.lower:8.3f} {t.upper:8.3f} {t.max_speed:7.2f} "
                         f"{t.max_velocity:6.2f}")
        for c in self.chains:
            lines.append(f"{'!' if c.max_gap > CHAIN_MAX_GAP else ' '}s{c.seat} {c.robot}: "
                         f"{c.constraints} closed-chain constraints open at most {1000 * c.max_gap:.3f} mm "
                         f"(rms {1000 * c.rms_gap:.3f} mm)")
        lines.append("contacts: none" if not self.contacts else "contacts:")
        for c in self.contacts:
            lines.append(f"  {c.category}: from {c.first_time:.2f} s, {c.ticks} samples")
            lines += [f"    {a} - {b}: from {p.first_time:.2f} s, {p.ticks} samples"
                      for p in c.pairs for a, b in [p.geoms]]
        lines += [f"warning: {w}" for w in self.warnings]
        lines.append("PASS" if self.passed else "FAIL")
        lines += [f"  {r}" for r in self.reasons]
        return "\n".join(lines)


def check_trajectory(traj: Trajectory, robots: list[RobotDescription] | None = None,
                     spacing: float | None = None) -> CheckReport:
    """Simulate `traj` on its robots (default: the installed robot per track) and judge it.

    `spacing` overrides the base-to-base distance the robots' sizes need (`sim.scene`)."""
    matched = match_tracks(traj, robots)
    scene = build_scene([mt.robot for mt in matched], spacing=spacing)
    command = np.concatenate([mt.positions for mt in matched], axis=1)
    result = simulate(scene, command, traj.times)
    joints = _joint_reports(scene, result)
    contacts = summarise(scene, result.contact_tick, result.contact_geoms, result.times)
    targets = tuple(t for s, mt in zip(scene.seats, matched, strict=True)
                    for t in _target_reports(s.index, mt.robot, mt.positions, traj.times))
    chains = _chain_reports(scene, result)
    reasons, warnings = _verdict(joints, contacts)
    more_reasons, more_warnings = _task_verdict(targets, chains)
    return CheckReport(
        robots=tuple(mt.robot.name for mt in matched), fps=traj.fps,
        duration=float(traj.n_frames / traj.fps), joints=joints, contacts=contacts,
        reasons=tuple(reasons + more_reasons), warnings=tuple(warnings + more_warnings),
        wall_seconds=result.wall_seconds, targets=targets, chains=chains,
    )


def _target_reports(seat: int, robot: RobotDescription, positions: np.ndarray,
                    times: np.ndarray) -> tuple[TargetReport, ...]:
    """A kinematics stage's targets as the commanded servo angles make them."""
    kin = robot.kinematics
    if kin is None:
        return ()
    cols = [robot.joint_names.index(n) for n in kin.joint_names]
    x = kin.stage.forward(positions[:, cols])
    speed = np.abs(np.diff(x, axis=0)) / np.diff(times)[:, None]
    out = []
    for k, t in enumerate(kin.targets):
        eps = TARGET_LIMIT_EPS[t.unit]
        outside = int(np.sum((x[:, k] < t.lower - eps) | (x[:, k] > t.upper + eps)))
        out.append(TargetReport(seat=seat, robot=robot.name, target=t.name, unit=t.unit,
                                lower=t.lower, upper=t.upper, min_value=float(x[:, k].min()),
                                max_value=float(x[:, k].max()), outside_limits=outside,
                                max_speed=float(speed[:, k].max(initial=0.0)),
                                max_velocity=t.max_velocity))
    return tuple(out)


def _chain_reports(scene, r: SimResult) -> tuple[ChainReport, ...]:
    if r.chain_gap is None:
        return ()
    out = []
    for s in scene.seats:
        count = int(np.sum(scene.eq_seat == s.index))
        if count:
            gap = r.chain_gap[:, s.index]
            out.append(ChainReport(seat=s.index, robot=s.robot.name, constraints=count,
                                   max_gap=float(gap.max()), rms_gap=float(np.sqrt(np.mean(gap**2)))))
    return tuple(out)


def _task_verdict(targets: tuple[TargetReport, ...],
                  chains: tuple[ChainReport, ...]) -> tuple[list[str], list[str]]:
    reasons, warnings = [], []
    for t in targets:
        name = f"s{t.seat} {t.robot}.{t.target}"
        if t.outside_limits:
            reasons.append(f"{name}: the commanded servo angles put it outside its limits "
                           f"[{t.lower:g}, {t.upper:g}] {t.unit} in {t.outside_limits} samples "
                           f"({t.min_value:.3f}..{t.max_value:.3f})")
        if t.max_speed > t.max_velocity * (1 + SPEED_TOLERANCE):
            warnings.append(f"{name}: moves at up to {t.max_speed:.2f} {t.unit}/s, above its "
                            f"max_velocity {t.max_velocity:g}")
    for c in chains:
        if c.max_gap > CHAIN_MAX_GAP:
            reasons.append(f"s{c.seat} {c.robot}: a closed chain opened by {1000 * c.max_gap:.2f} mm "
                           f"(limit {1000 * CHAIN_MAX_GAP:g} mm); the servos fight the mechanism")
    return reasons, warnings


def _joint_reports(scene, r: SimResult) -> tuple[JointReport, ...]:
    t, cmd = r.times, r.command
    lower = np.concatenate([s.lower for s in scene.seats])
    upper = np.concatenate([s.upper for s in scene.seats])
    stall = np.concatenate([np.full(len(s.joint_names), s.stall_torque) for s in scene.seats])
    vcap = np.array([j.max_velocity for s in scene.seats for j in s.robot.joints])
    acap = np.array([j.max_acceleration for s in scene.seats for j in s.robot.joints])

    err = np.abs(r.qpos - cmd)
    at_limit = (cmd <= lower + LIMIT_EPS) | (cmd >= upper - LIMIT_EPS)
    outside = (cmd < lower) | (cmd > upper)
    saturated = np.abs(r.force) >= SATURATION_FORCE * stall
    dt = np.diff(t)[:, None]
    v = np.abs(np.diff(cmd, axis=0)) / dt
    if len(t) >= 3:
        a = np.abs(np.diff(np.diff(cmd, axis=0) / dt, axis=0)) / (0.5 * (t[2:] - t[:-2]))[:, None]
    else:
        a = np.zeros((1, cmd.shape[1]))
    vsim = np.abs(r.qvel)

    stats = {
        "rms_error": np.sqrt(np.mean(err**2, axis=0)), "max_error": err.max(axis=0),
        "at_limit_fraction": at_limit.mean(axis=0), "outside_limits": outside.sum(axis=0),
        "saturation_fraction": saturated.mean(axis=0), "max_command_speed": v.max(axis=0),
        "max_sim_speed": vsim.max(axis=0), "command_speed_over_fraction": (v > vcap).mean(axis=0),
        "sim_speed_over_fraction": (vsim > vcap).mean(axis=0),
        "max_command_acceleration": a.max(axis=0),
        "command_acceleration_over_fraction": (a > acap).mean(axis=0),
    }
    out, k = [], 0
    for s in scene.seats:
        for spec in s.robot.joints:
            vals = {key: (int(col[k]) if key == "outside_limits" else float(col[k]))
                    for key, col in stats.items()}
            out.append(JointReport(seat=s.index, robot=s.robot.name, joint=spec.name,
                                   max_velocity=spec.max_velocity,
                                   max_acceleration=spec.max_acceleration, **vals))
            k += 1
    return tuple(out)


def _verdict(joints: tuple[JointReport, ...], contacts: tuple[ContactSummary, ...]) -> tuple[list[str], list[str]]:
    reasons, warnings = [], []
    for c in contacts:
        a, b = c.pairs[0].geoms
        more = f" and {len(c.pairs) - 1} more pair(s)" if len(c.pairs) > 1 else ""
        reasons.append(f"{c.category} contact from {c.first_time:.2f} s for {c.ticks} samples: "
                       f"{a} touches {b}{more}")
    for j in joints:
        name = f"s{j.seat} {j.robot}.{j.joint}"
        if j.outside_limits:
            reasons.append(f"{name}: commanded outside its limits in {j.outside_limits} samples")
        if j.max_command_speed > j.max_velocity * (1 + SPEED_TOLERANCE):
            reasons.append(
                f"{name}: commanded speed {j.max_command_speed:.2f} rad/s exceeds max_velocity "
                f"{j.max_velocity:g} rad/s ({100 * j.command_speed_over_fraction:.0f}% of samples)")
        if j.max_error > TRACKING_MAX_ERROR:
            reasons.append(f"{name}: tracking error up to {j.max_error:.3f} rad "
                           f"(limit {TRACKING_MAX_ERROR:g} rad)")
        if j.saturation_fraction > SATURATION_MAX_FRACTION:
            reasons.append(f"{name}: servo saturated {100 * j.saturation_fraction:.0f}% of the time "
                           f"(limit {100 * SATURATION_MAX_FRACTION:.0f}%)")
        if j.max_command_acceleration > j.max_acceleration * (1 + ACCEL_TOLERANCE):
            warnings.append(
                f"{name}: commanded acceleration {j.max_command_acceleration:.1f} rad/s² exceeds "
                f"max_acceleration {j.max_acceleration:g} ({100 * j.command_acceleration_over_fraction:.0f}% of samples)")
    return reasons, warnings


def _finite(x: float) -> float | None:
    return x if np.isfinite(x) else None
