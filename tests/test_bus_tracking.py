"""The tracking watchdog: a joint that stays far from its command stops both robots with a
clear reason; motion at the velocity caps never trips it."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import scservo_sdk
from bus_fixtures import (
    assert_goals_safe,
    dyadbot_cli,
    emulators,
    fast_options,
    goal_ticks,
    robots,
    torque_states,
    wild_trajectory,
)

from dyadbot.bus.play import play_trajectory
from dyadbot.bus.tracking import TrackingWatchdog, tracking_limits
from dyadbot.trajectory import RobotTrack, Trajectory

# the emulators are threads of this test process: tolerate a busy machine starving them
TOLERANT = ("--fault-after-ms", "600")


def test_limits_follow_the_servos_dynamics():
    dxl, sts = robots()
    lim = tracking_limits(dxl, [4.0], 0.01)
    # XL430: 1.4 N·m / 12 N·m/rad held + 0.05 margin + 4 rad/s × (0.08 s + 2 ticks of 10 ms)
    assert lim[0] == pytest.approx(1.4 / 12 + 0.05 + 4.0 * 0.10)
    assert tracking_limits(sts, [0.0], 0.01)[0] == pytest.approx(1.91 / 15 + 0.05)


def test_the_watchdog_needs_the_error_to_persist():
    w = TrackingWatchdog([0.3, 0.3], persist_s=0.2)
    assert w.check([0.5, 0.0], 0.0) is None
    assert w.check([0.5, 0.0], 0.15) is None
    assert w.check([0.1, 0.0], 0.18) is None  # back within the limit: starts over
    assert w.check([0.5, 0.0], 0.2) is None
    assert w.check([0.5, 0.0], 0.39) is None
    assert w.check([0.5, 0.4], 0.41) == 0


def test_motion_at_the_velocity_caps_never_trips_it():
    """The wild trajectory drives every joint into its caps (the limiter holds them there),
    with the emulators' wire timing: the largest tracking error stays below every limit (the
    emulators run at real-time priority where granted: one starved by other jobs would take in
    a burst of goals late, which no hardware does)."""
    rs = robots()
    with emulators(rs, wire_timing=True) as emus:
        report = play_trajectory(wild_trajectory(rs, seconds=3.0), {n: e.path for n, e in emus.items()}, rs,
                                 fast_options(100.0))
    assert report.ok, report.fault
    for r in rs:
        res = report.robots[r.name]
        lowest = tracking_limits(r, [j.max_velocity for j in r.joints], 0.01).min()
        assert res.completed and res.telemetry["error_max_rad"] < lowest, (r.name, res.telemetry)


def _swinging(robot_list, seconds: float = 12.0, fps: float = 50.0) -> Trajectory:
    """Every joint swings across the middle 60 % of its range every 2 s (within the caps)."""
    t = np.arange(int(seconds * fps) + 1) / fps
    tracks = []
    for robot in robot_list:
        cols = []
        for k, j in enumerate(robot.joints):
            mid, half = (j.upper + j.lower) / 2, 0.3 * (j.upper - j.lower)
            w = min(math.pi, 0.6 * j.max_velocity / half)
            ramp = np.minimum(t / 1.0, 1.0)
            cols.append(j.rest + ramp * (mid - j.rest + half * np.sin(w * t + k)))
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="test: swinging")


def test_torque_lost_to_another_program_stops_play_with_the_tracking_reason(tmp_path):
    """Another program on the Feetech bus turns torque off (what `dyadbot record` used to do
    to a running play): play stops both robots, says which joint and by how much, exit 1."""
    rs = robots()
    traj = tmp_path / "swing.npz"
    _swinging(rs).save(traj)
    with emulators(rs) as emus:
        sts = emus["desk-sts"]
        play = dyadbot_cli("play", str(traj), "--force", *TOLERANT,
                           *[a for n, e in emus.items() for a in ("--port", f"{n}={e.path}")])
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not all(len(s.logs.goals) > 250 for s in sts.servos.values()):
                time.sleep(0.02)
            # the other program: the vendor SDK straight on the port, torque off to every servo
            port, ph = scservo_sdk.PortHandler(sts.path), scservo_sdk.PacketHandler(0)
            assert port.openPort() and port.setBaudRate(1_000_000)
            off = scservo_sdk.GroupSyncWrite(port, ph, 40, 1)
            for s in sts.servos.values():
                off.addParam(s.id, [0])
            t_lost = time.monotonic()
            assert off.txPacket() == scservo_sdk.COMM_SUCCESS
            port.closePort()
            _, err = play.communicate(timeout=30)
        finally:
            if play.poll() is None:
                play.kill()
        for e in emus.values():
            assert not any(torque_states(e).values())
        for r in rs:
            assert_goals_safe(goal_ticks(emus[r.name], r), r, 100.0)
        dxl_off = max(t for s in emus["desk-dxl"].servos.values() for t, v in s.logs.torque if v == 0)
    assert play.returncode == 1, err
    errors = [x for x in err.splitlines() if x.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err, err
    line = errors[0]
    assert "desk-sts joint '" in line and "rad from its commanded position for 0.2 s" in line, line
    assert "its torque is off (turned off by another program on the bus" in line, line
    assert "desk-dxl on" in err and "stopped (hold: fault on desk-sts)" in err, err  # the other robot too
    assert dxl_off - t_lost < 2.0, f"the robots stopped {dxl_off - t_lost:.2f} s after torque was lost"


def test_a_joint_held_by_hand_stops_both_robots_naming_it():
    rs = robots()
    opts = fast_options(100.0)
    with emulators(rs) as emus:
        held = emus["desk-dxl"].servo(2)  # head_yaw

        def grab(_):
            time.sleep(1.5)
            held.held = True
        opts.on_armed = grab
        report = play_trajectory(_swinging(rs, seconds=8.0), {n: e.path for n, e in emus.items()}, rs, opts)
        for e in emus.values():
            assert not any(torque_states(e).values())
    assert report.exit_code == 1
    assert report.fault.startswith("desk-dxl joint 'head_yaw' (servo 2) stayed "), report.fault
    assert "it is held, blocked or overloaded, or another program is moving it" in report.fault
    assert all(r.stop_mode == "hold" and not r.completed for r in report.robots.values())
