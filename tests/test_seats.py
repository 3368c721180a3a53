"""Seats: two robots of one name are told apart by seat (`NAME@SEAT`) in `--port`, in the bus
process and in every result; the forms that name a robot by its name keep working."""

from __future__ import annotations

import numpy as np
import pytest
from bus_fixtures import emulators, gentle_trajectory

from dyadbot.bus.errors import BusError, TrajectoryMismatchError
from dyadbot.bus.play import PlayOptions, play_trajectory
from dyadbot.bus.streamer import StreamSettings
from dyadbot.cli.hardware import parse_ports
from dyadbot.robot import load_robot
from dyadbot.seats import seat_keys, seat_of, split_key
from dyadbot.trajectory import Trajectory

TWO = ("reachy-mini", "reachy-mini")


def test_seat_keys_are_names_unless_a_name_repeats():
    assert seat_keys(("desk-dxl", "desk-sts")) == ("desk-dxl", "desk-sts")
    assert seat_keys(TWO) == ("reachy-mini@0", "reachy-mini@1")
    assert split_key("reachy-mini@1") == ("reachy-mini", 1) and split_key("desk-dxl") == ("desk-dxl", None)
    assert seat_of("desk-sts@1", ("desk-dxl", "desk-sts")) == 1  # NAME@SEAT also for a unique name
    with pytest.raises(ValueError, match="say which: reachy-mini@0, reachy-mini@1"):
        seat_of("reachy-mini", TWO)
    with pytest.raises(ValueError, match="names no seat"):
        seat_of("reachy-mini@2", TWO)


@pytest.mark.parametrize("specs, names, want", [
    (["desk-dxl=/dev/ttyUSB0", "desk-sts=/dev/ttyUSB1"], ("desk-dxl", "desk-sts"),
     {"desk-dxl": "/dev/ttyUSB0", "desk-sts": "/dev/ttyUSB1"}),  # as always
    (["/dev/ttyUSB0"], ("desk-dxl",), {"desk-dxl": "/dev/ttyUSB0"}),  # a bare port, one robot
    (["reachy-mini=daemon://a:8000", "reachy-mini=daemon://b:8000"], TWO,
     {"reachy-mini@0": "daemon://a:8000", "reachy-mini@1": "daemon://b:8000"}),  # seats in order
    (["reachy-mini@1=daemon://b:8000"], TWO, {"reachy-mini@1": "daemon://b:8000"}),
    (["reachy-mini@1=daemon://b:8000", "reachy-mini=daemon://a:8000"], TWO,
     {"reachy-mini@1": "daemon://b:8000", "reachy-mini@0": "daemon://a:8000"}),
    (["desk-sts@1=/dev/ttyUSB1"], ("desk-dxl", "desk-sts"), {"desk-sts": "/dev/ttyUSB1"}),
])
def test_port_forms(specs, names, want):
    assert parse_ports(specs, names) == want


@pytest.mark.parametrize("specs, names, error, says", [
    (["reachy-mini@2=daemon://a:1"], TWO, BusError, "names no seat"),
    (["reachy-mini@x=daemon://a:1"], TWO, BusError, "must be a number"),
    ([f"reachy-mini=daemon://{h}:1" for h in "abc"], TWO, BusError, "more often than the trajectory has seats"),
    (["reachy-mini@0=daemon://a:1", "reachy-mini@0=daemon://b:1"], TWO, BusError, "twice"),
    (["desk-dxl@1=/dev/ttyUSB0"], ("desk-dxl", "desk-sts"), BusError, "names no seat"),
    (["daemon://a:1"], TWO, BusError, "say which robot it drives, e.g. --port reachy-mini@0=daemon://a:1"),
    (["desk-sts=/dev/ttyUSB0"], ("desk-dxl",), TrajectoryMismatchError, "no track for robot 'desk-sts'"),
])
def test_bad_port_forms(specs, names, error, says):
    with pytest.raises(error, match=says):
        parse_ports(specs, names)


def test_two_robots_of_one_name_play_on_two_buses():
    """Two desk-dxl facing each other, each on its own (emulated) bus: both play their own track."""
    robot = load_robot("desk-dxl")
    one = gentle_trajectory([robot], seconds=1.0)
    q = one.tracks[0].positions
    rest = np.array([j.rest for j in robot.joints])
    other = one.tracks[0].__class__(robot.name, robot.joint_names, rest - (q - rest))  # the opposite
    traj = Trajectory(one.fps, (one.tracks[0], other))
    settings = StreamSettings(rate_hz=100.0, keep_commands=True, fault_after_s=0.6)
    with emulators([robot]) as a, emulators([robot]) as b:
        ports = {"desk-dxl@0": a[robot.name].path, "desk-dxl@1": b[robot.name].path}
        report = play_trajectory(traj, ports, [robot, robot], PlayOptions(settings=settings, status=False))
    assert report.exit_code == 0, report.fault
    assert set(report.robots) == {"desk-dxl@0", "desk-dxl@1"}
    peak = {k: np.array(r.commands) for k, r in report.robots.items()}
    k = int(np.argmax(np.abs(q - rest).max(axis=1)))
    for key, want in (("desk-dxl@0", q[k]), ("desk-dxl@1", 2 * rest - q[k])):
        assert np.abs(peak[key] - want).max(axis=1).min() < 0.02, key  # each played its own seat
        assert report.robots[key].torque_off and not report.robots[key].unanswered


def test_play_dry_run_of_two_robots_of_one_name(tmp_path, capsys):
    from dyadbot.cli.main import main

    robot = load_robot("desk-dxl")
    one = gentle_trajectory([robot], seconds=0.6)
    path = tmp_path / "two.npz"
    Trajectory(one.fps, (one.tracks[0], one.tracks[0])).save(path)
    code = main(["play", str(path), "--dry-run", "--force", "--fault-after-ms", "600"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "dry run: streaming to emulated buses desk-dxl@0=" in err and ", desk-dxl@1=" in err, err
    assert sum(line.startswith(("desk-dxl@0 on ", "desk-dxl@1 on ")) for line in err.splitlines()) == 2, err


def test_one_run_drives_daemons_or_serial_buses_not_both():
    """`dyadbot.drive` refuses a mix before anything is contacted (nothing listens at either
    address); the serial-bus player refuses a daemon, naming the one that plays it."""
    import dyadbot.drive
    from dyadbot.live.robots import open_robots

    robot = load_robot("desk-dxl")
    traj = Trajectory(50.0, (gentle_trajectory([robot]).tracks[0],) * 2)
    ports = {"desk-dxl@0": "/dev/no-such-port", "desk-dxl@1": "daemon://127.0.0.1:1"}
    mixed = ("desk-dxl@1 on a Reachy Mini daemon and desk-dxl@0 on a serial port: one run drives "
             "either daemons or serial buses, not both")
    with pytest.raises(BusError, match=rf"^{mixed} \(play them as two runs\)$"):
        dyadbot.drive.play_trajectory(traj, ports, [robot, robot], PlayOptions(status=False))
    with pytest.raises(BusError, match=rf"^{mixed}$"):
        open_robots([robot, robot], ports, PlayOptions(status=False))
    with pytest.raises(BusError, match=r"^desk-dxl@1 on a Reachy Mini daemon: dyadbot.bus plays serial "
                                       r"buses; play daemons with dyadbot.drive.play_trajectory$"):
        play_trajectory(traj, {"desk-dxl@1": "daemon://127.0.0.1:1"}, [robot, robot], PlayOptions(status=False))
