"""Trajectory: robot joint positions over time, for one or two robots.

Produced by retargeting or by recording from servos; consumed by the MuJoCo check, the
renderer and the bus streamer. All positions are radians at a fixed rate `fps` (1..1000 Hz;
a file is also capped in length, see `dyadbot.limits`). Robots are named, never given by
path: which robot.toml decides their limits is the command line's choice
(`dyadbot.robot_choice`).

File layout (.npz, written atomically, read with allow_pickle=False):
    fps            float
    robots         (R,) str           robot names (`desk-dxl`, not paths), in seat order
    joints_<i>     (J_i,) str         joint names of robot i
    positions_<i>  (N, J_i) float     radians
    t              (N,) float         optional sample times in seconds (default i / fps)
    source         str
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot import limits
from dyadbot.arrays import frozen, require_finite
from dyadbot.atomic import atomic_output
from dyadbot.errors import TrajectoryFormatError
from dyadbot.npz import read_npz, write_npz
from dyadbot.robot_names import name_problem


@dataclass(frozen=True, eq=False)
class RobotTrack:
    """One robot's joint positions: (N, J) radians, columns named by `joints`."""

    robot: str
    joints: tuple[str, ...]
    positions: np.ndarray

    def __post_init__(self) -> None:
        problem = name_problem(self.robot)
        if problem:
            raise TrajectoryFormatError(f"track robot: {problem}")
        q = np.asarray(self.positions, dtype=np.float64)
        joints = tuple(str(j) for j in self.joints)
        if q.ndim != 2 or q.shape[1] != len(joints):
            raise TrajectoryFormatError(
                f"track {self.robot!r}: positions have shape {q.shape}; expected (N, {len(joints)}) "
                "for its joints"
            )
        if len(set(joints)) != len(joints):
            raise TrajectoryFormatError(f"track {self.robot!r}: joint names repeat: {joints}")
        require_finite(f"positions of {self.robot}", q, "trajectory", TrajectoryFormatError)
        object.__setattr__(self, "positions", frozen(q))
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "robot", str(self.robot))

    def column(self, joint: str) -> np.ndarray:
        try:
            return self.positions[:, self.joints.index(joint)]
        except ValueError:
            raise TrajectoryFormatError(f"track {self.robot!r} has no joint {joint!r}") from None


@dataclass(frozen=True, eq=False)
class Trajectory:
    fps: float
    tracks: tuple[RobotTrack, ...]
    source: str = ""
    t: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        fps = limits.check_fps(self.fps, "trajectory", TrajectoryFormatError,
                               "retarget or record it again at a rate in the range")
        tracks = tuple(self.tracks)
        if not tracks:
            raise TrajectoryFormatError("trajectory has no robot tracks")
        lengths = {tr.positions.shape[0] for tr in tracks}
        if len(lengths) != 1:
            raise TrajectoryFormatError(f"trajectory tracks differ in length: {sorted(lengths)}")
        n = lengths.pop()
        if n < 2:
            raise TrajectoryFormatError(f"trajectory has {n} sample(s); at least 2 are needed")
        if self.t is not None:
            t = np.asarray(self.t, dtype=np.float64)
            if t.shape != (n,) or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
                raise TrajectoryFormatError("trajectory: 't' must be N finite, increasing times")
            object.__setattr__(self, "t", frozen(t))
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "tracks", tracks)

    @property
    def n_frames(self) -> int:
        return self.tracks[0].positions.shape[0]

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    @property
    def robots(self) -> tuple[str, ...]:
        return tuple(tr.robot for tr in self.tracks)

    @property
    def times(self) -> np.ndarray:
        """Sample times in seconds: `t` when recorded, else i / fps."""
        return self.t if self.t is not None else np.arange(self.n_frames) / self.fps

    def track(self, robot: str) -> RobotTrack:
        for tr in self.tracks:
            if tr.robot == robot:
                return tr
        raise TrajectoryFormatError(
            f"trajectory has no track for robot {robot!r}; it has {', '.join(self.robots)}"
        )

    # --- files ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        arrays: dict[str, np.ndarray] = {
            "fps": np.float64(self.fps),
            "robots": np.array(self.robots, dtype=str),
            "source": np.array(self.source, dtype=str),
        }
        for i, tr in enumerate(self.tracks):
            arrays[f"joints_{i}"] = np.array(tr.joints, dtype=str)
            arrays[f"positions_{i}"] = tr.positions
        if self.t is not None:
            arrays["t"] = self.t
        write_npz(path, arrays)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        data = read_npz(path, TrajectoryFormatError)
        if "fps" not in data or "robots" not in data:
            raise TrajectoryFormatError(
                f"{path}: not a dyadbot trajectory (no 'fps' or 'robots'); make one with "
                "`dyadbot retarget MOTION -o TRAJ.npz` or `dyadbot record`"
            )
        try:
            robots = [str(r) for r in np.asarray(data["robots"]).reshape(-1)]
            fps = limits.check_fps(float(np.asarray(data["fps"]).reshape(-1)[0]), "", TrajectoryFormatError,
                                   "retarget or record it again at a rate in the range", what="its rate")
            tracks = []
            for i, robot in enumerate(robots):
                if f"joints_{i}" not in data or f"positions_{i}" not in data:
                    raise TrajectoryFormatError(f"robot {robot!r} has no joints_{i}/positions_{i}")
                n = np.shape(data[f"positions_{i}"])[0] if np.ndim(data[f"positions_{i}"]) else 0
                limits.check_length(n, fps, f"robot {robot!r}", TrajectoryFormatError, "samples")
                tracks.append(RobotTrack(robot, tuple(data[f"joints_{i}"].tolist()), data[f"positions_{i}"]))
            traj = cls(fps, tuple(tracks), str(data.get("source", path)), data.get("t"))
            if traj.t is not None:
                limits.check_duration(float(traj.t[-1] - traj.t[0]), "", TrajectoryFormatError,
                                      what="its times 't' span")
            return traj
        except TrajectoryFormatError as e:
            raise TrajectoryFormatError(f"{path}: {e}") from None
        except (TypeError, ValueError, IndexError) as e:
            raise TrajectoryFormatError(f"{path}: malformed trajectory ({e})") from None

    def to_csv(self, path: str | Path) -> None:
        """Export as CSV: a time column, then one column per robot joint (`robot.joint`)."""
        header = ["t"] + [f"{tr.robot}.{j}" for tr in self.tracks for j in tr.joints]
        table = np.column_stack([self.times] + [tr.positions for tr in self.tracks])
        with atomic_output(path) as tmp, open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows([f"{v:.6f}" for v in row] for row in table)
