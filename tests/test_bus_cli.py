"""The hardware commands: bad input gives one line and exit code 2 with nothing moved;
scan, calibrate, record, play (check, --force, --dry-run, Ctrl-C) and emulate work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest
from bus_fixtures import copy_robot, emulators, gentle_trajectory, goal_ticks, robots, torque_states

from dyadbot.bus.calibration import calibration_path, load_calibration
from dyadbot.bus.driver import ServoBus
from dyadbot.cli.main import main
from dyadbot.robot import load_robot
from dyadbot.servos.registry import vendor_for
from dyadbot.trajectory import RobotTrack, Trajectory


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: ")
    return lines[0]


def _nothing_moved(emu) -> None:
    for s in emu.servos.values():
        assert not s.logs.goals and not s.logs.torque, f"servo {s.id} was touched"


@pytest.fixture
def dxl_traj(tmp_path):
    path = tmp_path / "dxl.npz"
    gentle_trajectory([load_robot("desk-dxl")], seconds=0.5).save(path)
    return path


def test_unknown_port(dxl_traj, capsys):
    assert main(["play", str(dxl_traj), "--port", "desk-dxl=/dev/ttyUSB_nope", "--force"]) == 2
    assert "/dev/ttyUSB_nope does not exist" in _one_error_line(capsys)


def test_wrong_baud(tmp_path, capsys):
    robot = load_robot("desk-dxl")
    toml = copy_robot(robot, tmp_path / "slow", baudrate=57600)
    out = tmp_path / "rec.npz"
    with emulators([robot]) as emus:
        rc = main(["record", "--robot", str(toml), "--port", emus["desk-dxl"].path, "-o", str(out),
                   "--duration", "0.2"])
        _nothing_moved(emus["desk-dxl"])
    assert rc == 2 and not out.exists()
    line = _one_error_line(capsys)
    assert "57600 baud" in line and "answer at 1000000 baud" in line and "baudrate = 1000000" in line


def test_missing_ids(dxl_traj, capsys):
    robot = load_robot("desk-dxl")
    with emulators([robot], missing_ids=[7, 8]) as emus:
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"]) == 2
        _nothing_moved(emus["desk-dxl"])
    line = _one_error_line(capsys)
    assert "servo 7 (left_shoulder_roll), servo 8 (left_elbow) of desk-dxl did not answer" in line
    assert "dyadbot scan" in line


def test_model_number_mismatch(dxl_traj, capsys):
    with emulators([load_robot("desk-dxl")], model_number=1020) as emus:
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"]) == 2
        _nothing_moved(emus["desk-dxl"])
    line = _one_error_line(capsys)
    assert "model 1020 (XM430-W350)" in line and "expects 1060 (XL430-W250)" in line


def test_the_other_protocol_on_the_port_is_named(dxl_traj, capsys):
    with emulators([load_robot("desk-sts")]) as emus:
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-sts'].path}", "--force"]) == 2
        _nothing_moved(emus["desk-sts"])
    assert "feetech_sts servos answer there" in _one_error_line(capsys)


def test_trajectory_for_another_robot(tmp_path, capsys):
    dxl, sts = load_robot("desk-dxl"), load_robot("desk-sts")
    wrong = tmp_path / "wrong.npz"
    n = 20
    Trajectory(50.0, (RobotTrack("desk-dxl", sts.joint_names, np.zeros((n, len(sts.joints)))),)).save(wrong)
    with emulators([dxl]) as emus:
        port = emus["desk-dxl"].path
        assert main(["play", str(wrong), "--port", f"desk-dxl={port}", "--force"]) == 2
        assert "made for another robot" in _one_error_line(capsys)
        dxl_only = tmp_path / "dxl.npz"
        gentle_trajectory([dxl]).save(dxl_only)
        assert main(["play", str(dxl_only), "--port", f"desk-sts={port}", "--force"]) == 2
        assert "no track for robot 'desk-sts'" in _one_error_line(capsys)
        _nothing_moved(emus["desk-dxl"])


def test_corrupt_calibration(dxl_traj, capsys):
    path = calibration_path("desk-dxl")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('{"format": 1, "robot": "desk-dxl", "joints": {"torso_yaw": {"zero_ticks": "x"}}}')
    with emulators([load_robot("desk-dxl")]) as emus:
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"]) == 2
        _nothing_moved(emus["desk-dxl"])
        line = _one_error_line(capsys)
        assert "is corrupt" in line and "dyadbot calibrate --robot desk-dxl" in line
        path.write_text("{ not json")
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"]) == 2
        _nothing_moved(emus["desk-dxl"])
    assert "is corrupt" in _one_error_line(capsys)


def test_bad_input_in_a_subprocess_has_no_traceback(tmp_path, dxl_traj):
    out = tmp_path / "rec.npz"
    with emulators([load_robot("desk-dxl")], missing_ids=[3]) as emus:
        runs = [
            [sys.executable, "-m", "dyadbot.cli.main", "play", str(dxl_traj), "--port", "desk-dxl=/dev/nope", "--force"],
            [sys.executable, "-m", "dyadbot.cli.main", "record", "--robot", "desk-dxl", "--port",
             emus["desk-dxl"].path, "-o", str(out), "--duration", "0.2"],
        ]
        for cmd in runs:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            assert proc.returncode == 2, proc.stderr
            assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
            assert proc.stdout == ""
        _nothing_moved(emus["desk-dxl"])
    assert not out.exists()


def test_scan_finds_both_families(capsys):
    with emulators(robots()) as emus:
        assert main(["scan", "--port", emus["desk-dxl"].path, "--baud", "1000000", "--protocol",
                     "dynamixel2", "--quiet"]) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        assert len(lines) == 11 and "model 1060 (XL430-W250)" in lines[0]
        assert main(["scan", "--port", emus["desk-sts"].path, "--baud", "1000000,500000", "--ids", "1-10",
                     "--quiet"]) == 0
        out = capsys.readouterr().out
        assert out.count("feetech_sts") == 8 and "model 777 (STS3215)" in out and "dynamixel2" not in out
        assert main(["scan", "--port", emus["desk-sts"].path, "--baud", "500000", "--ids", "1-3",
                     "--protocol", "feetech_sts", "--quiet"]) == 1


def test_calibrate_then_play_uses_the_calibration(tmp_path, capsys):
    robot = load_robot("desk-sts")
    offset = 100  # every horn sits 100 ticks off robot.toml's zero
    with emulators([robot]) as emus:
        emu = emus[robot.name]
        for j in robot.joints:
            emu.servo(j.id).present = j.zero_ticks + offset
        assert main(["calibrate", "--robot", "desk-sts", "--port", emu.path, "--yes"]) == 0
        assert "wrote" in capsys.readouterr().out
        cal = load_calibration(robot)
        assert cal is not None and all(z == j.zero_ticks + offset for j, z in
                                       zip(robot.joints, cal.zero_ticks.values(), strict=True))
        for j in robot.joints:  # the robot now stands at its (calibrated) rest pose
            emu.servo(j.id).present = j.zero_ticks + offset + j.rest * 4096 / (2 * np.pi)
        traj = tmp_path / "sts.npz"
        gentle_trajectory([robot], seconds=0.4).save(traj)
        assert main(["play", str(traj), "--port", f"desk-sts={emu.path}", "--force", "--quiet"]) == 0
        goals = goal_ticks(emu, robot)
        rest = [j.zero_ticks + offset + round(j.rest * 4096 / (2 * np.pi)) for j in robot.joints]
        assert np.abs(goals[-1] - rest).max() <= 1


def test_calibration_that_does_not_fit_is_refused(capsys):
    robot = load_robot("desk-dxl")
    with emulators([robot]) as emus:
        emus["desk-dxl"].servo(6).present = 3900  # shoulder: +2.6 rad would be beyond tick 4095
        assert main(["calibrate", "--robot", "desk-dxl", "--port", emus["desk-dxl"].path, "--yes"]) == 2
    assert "outside the encoder range" in _one_error_line(capsys)
    assert not calibration_path("desk-dxl").exists()


def test_record_command_writes_a_trajectory_that_play_and_check_accept(tmp_path, capsys):
    robot = load_robot("desk-sts")
    out = tmp_path / "rec.npz"
    with emulators([robot]) as emus:
        assert main(["record", "--robot", "desk-sts", "--port", emus["desk-sts"].path, "-o", str(out),
                     "--duration", "0.4", "--fps", "50", "--quiet"]) == 0
        assert not any(torque_states(emus["desk-sts"]).values())
        assert main(["play", str(out), "--port", emus["desk-sts"].path, "--force", "--quiet"]) == 0
    traj = Trajectory.load(out)
    assert traj.robots == ("desk-sts",) and traj.n_frames >= 15
    try:
        from sim.check import check_trajectory
    except ImportError:
        pytest.skip("sim.check is not available yet")
    assert check_trajectory(traj, [robot]).passed


def test_play_refuses_a_trajectory_that_fails_the_check(tmp_path, capsys):
    try:
        import sim.check  # noqa: F401
    except ImportError:
        pytest.skip("sim.check is not available yet: the MuJoCo gate cannot be tested")
    robot = load_robot("desk-dxl")
    bad = tmp_path / "bad.npz"
    t = np.arange(30) / 30
    q = np.column_stack([np.full_like(t, j.upper + 1.0) * np.sin(20 * t) for j in robot.joints])
    Trajectory(30.0, (RobotTrack(robot.name, robot.joint_names, q),)).save(bad)
    with emulators([robot]) as emus:
        assert main(["play", str(bad), "--port", f"desk-dxl={emus['desk-dxl'].path}"]) == 2
        assert "MuJoCo check failed" in _one_error_line(capsys)
        _nothing_moved(emus["desk-dxl"])
        good = tmp_path / "good.npz"
        gentle_trajectory([robot], seconds=0.5).save(good)
        assert main(["play", str(good), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--quiet"]) == 0


def test_dry_run_and_telemetry(tmp_path, capsys):
    traj = tmp_path / "both.npz"
    gentle_trajectory(robots(), seconds=0.5).save(traj)
    tele = tmp_path / "t.jsonl"
    assert main(["play", str(traj), "--dry-run", "--telemetry", str(tele), "--control-rate", "200"]) == 0
    err = capsys.readouterr().err
    assert "dry run" in err and "desk-dxl on" in err and "desk-sts on" in err
    summaries = [json.loads(x) for x in tele.read_text().splitlines() if '"summary"' in x]
    assert {s["robot"] for s in summaries} == {"desk-dxl", "desk-sts"}
    assert all(s["target_hz"] == 200 for s in summaries)


def test_ctrl_c_during_play_exits_130_with_torque_off(tmp_path, capsys):
    robot = load_robot("desk-dxl")
    traj = tmp_path / "long.npz"
    gentle_trajectory([robot], seconds=5.0).save(traj)
    with emulators([robot]) as emus:
        timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        rc = main(["play", str(traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"])
        timer.cancel()
        assert rc == 130
        assert not any(torque_states(emus["desk-dxl"]).values())
    assert "torque is off" in capsys.readouterr().err


def test_emulate_command_serves_a_port():
    proc = subprocess.Popen([sys.executable, "-m", "dyadbot.cli.main", "emulate", "--robot", "desk-sts"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        bus = ServoBus(vendor_for("feetech_sts"), path, 1_000_000, timeout_ms=10).open()
        try:
            assert bus.ping(1) == 777
        finally:
            bus.close()
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0


def test_a_servo_with_a_standing_alarm_is_refused(dxl_traj, capsys):
    with emulators([load_robot("desk-dxl")]) as emus:
        emus["desk-dxl"].trip(4)  # overload left over from an earlier run
        assert main(["play", str(dxl_traj), "--port", f"desk-dxl={emus['desk-dxl'].path}", "--force"]) == 2
        assert all(not s.logs.goals and not s.torque for s in emus["desk-dxl"].servos.values())
    assert "servo 4 (head_roll) of desk-dxl reports overload from before" in _one_error_line(capsys)


def test_play_options_from_replay_arguments_keep_the_control_rate():
    """`dyadbot replay ... --port` builds PlayOptions from its own arguments: its --rate is
    the trajectory's, so the buses keep their 100 Hz control rate."""
    import argparse

    from dyadbot.cli.hardware import play_on_ports, play_options

    traj = gentle_trajectory(robots(), seconds=0.4)
    args = argparse.Namespace(rate="30", force=False, json=False, quiet=True)  # replay's --rate is the trajectory's
    options = play_options(args)
    assert options.settings.rate_hz == 100.0 and options.status is False
    with emulators(robots()) as emus:
        specs = [f"{n}={e.path}" for n, e in emus.items()]
        assert play_on_ports(traj, specs, options) == 0
        for name, emu in emus.items():
            assert len(goal_ticks(emu, load_robot(name))) > 40  # 100 Hz control, not 30
            assert not any(torque_states(emu).values())


def test_sigterm_during_play_stops_softly_with_torque_off(tmp_path):
    """A `kill` (SIGTERM) of a real `dyadbot play` process: it brakes, turns torque off and says so."""
    robot = load_robot("desk-dxl")
    traj = tmp_path / "long.npz"
    gentle_trajectory([robot], seconds=6.0).save(traj)
    with emulators([robot]) as emus:
        emu = emus["desk-dxl"]
        proc = subprocess.Popen(
            [sys.executable, "-m", "dyadbot.cli.main", "play", str(traj), "--port",
             f"desk-dxl={emu.path}", "--force", "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = threading.Event()
            # wait until streaming has started (goals arrive), then terminate
            for _ in range(200):
                if any(len(s.logs.goals) > 20 for s in emu.servos.values()):
                    break
                deadline.wait(0.05)
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode not in (0, None), err
        assert "Traceback" not in err and "torque" in err
        assert not any(torque_states(emu).values())
