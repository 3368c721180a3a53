"""Trajectory: validation, npz round trip and CSV export."""

import csv

import numpy as np
import pytest

from dyadbot.errors import TrajectoryFormatError
from dyadbot.trajectory import RobotTrack, Trajectory


def traj(n=50):
    q = np.linspace(0, 1, n)[:, None] * np.array([[0.1, -0.2]])
    return Trajectory(100.0, (RobotTrack("a", ("j1", "j2"), q), RobotTrack("b", ("k",), q[:, :1])), "t")


def test_roundtrip_and_csv(tmp_path):
    t = traj()
    t.save(tmp_path / "t.npz")
    back = Trajectory.load(tmp_path / "t.npz")
    assert back.robots == ("a", "b") and back.fps == 100.0
    np.testing.assert_array_equal(back.track("a").positions, t.track("a").positions)
    t.to_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "a.j1", "a.j2", "b.k"] and len(rows) == 51
    assert float(rows[2][0]) == pytest.approx(0.01)


def test_tracks_must_share_length_and_match_joints():
    q = np.zeros((10, 2))
    with pytest.raises(TrajectoryFormatError, match="length"):
        Trajectory(100, (RobotTrack("a", ("x", "y"), q), RobotTrack("b", ("x", "y"), q[:5])))
    with pytest.raises(TrajectoryFormatError, match="shape"):
        RobotTrack("a", ("x",), q)
    with pytest.raises(TrajectoryFormatError, match="NaN"):
        RobotTrack("a", ("x", "y"), np.full((10, 2), np.nan))


def test_unknown_robot_track_named_in_error():
    with pytest.raises(TrajectoryFormatError, match="has a, b"):
        traj().track("zzz")


def test_non_trajectory_npz_is_explained(tmp_path):
    np.savez(tmp_path / "x.npz", poses=np.zeros((3, 165)))
    with pytest.raises(TrajectoryFormatError, match="not a dyadbot trajectory"):
        Trajectory.load(tmp_path / "x.npz")
