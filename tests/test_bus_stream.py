"""End to end through the real SDKs and the pty emulator: both robots, both protocols at once."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from bus_fixtures import (
    assert_goals_safe,
    emulators,
    fast_options,
    gentle_trajectory,
    goal_ticks,
    off_rest_positions,
    robots,
    torque_states,
    wild_trajectory,
)

from dyadbot.bus.connect import open_robot
from dyadbot.bus.joints import JointMap
from dyadbot.bus.limiter import Limiter
from dyadbot.bus.play import play_trajectory
from dyadbot.bus.record import record_trajectory
from dyadbot.bus.sampling import ticks_from_track, track_positions


def test_limiter_never_exceeds_limits_or_caps():
    rng = np.random.default_rng(7)
    for _ in range(60):
        n, dt = 4, float(rng.choice([0.001, 0.01, 0.02]))
        lo, hi = -rng.uniform(0.1, 2, n), rng.uniform(0.1, 2, n)
        vm, am = rng.uniform(0.5, 5, n), rng.uniform(5, 100, n)
        lim = Limiter(lo, hi, vm, am, dt)
        lim.reset(rng.uniform(lo, hi))
        qs, prev = [lim.q], None
        for k in range(300):
            target = [rng.uniform(lo * 1.5, hi * 1.5), hi * 1.3 * np.sin(k * dt * 20),
                      np.where((k // 40) % 2, hi, lo) * 1.2][k % 3 if rng.random() < 0.1 else 0]
            velocity = None if prev is None else (target - prev) / dt * rng.uniform(0, 2)
            prev = target
            qs.append(lim.step(target, velocity))
        q = np.array(qs)
        v = np.diff(q, axis=0) / dt
        a = np.diff(v, axis=0) / dt
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
        assert np.all(np.abs(v) <= vm * (1 + 1e-9))
        assert np.all(np.abs(a) <= am * (1 + 1e-6))


def test_limiter_tracks_feasible_motion_exactly():
    dt = 0.01
    t = np.arange(300) * dt
    x = (0.5 * (1 - np.cos(2 * t)))[:, None]
    v = np.vstack([[0.0], np.diff(x, axis=0) / dt])
    lim = Limiter([-1], [1.2], [4], [40], dt)
    lim.reset(x[0])
    out = np.array([lim.step(p, w) for p, w in zip(x[1:], v[1:], strict=True)])
    assert np.abs(out - x[1:]).max() < 1e-9


def test_played_trajectory_arrives_safely_on_both_buses():
    rs = robots()
    rate = 100.0
    traj = wild_trajectory(rs)
    with emulators(rs, positions=off_rest_positions) as emus:
        starts = {r.name: {j.id: emus[r.name].servo(j.id).get("present_position") for j in r.joints} for r in rs}
        report = play_trajectory(traj, {n: e.path for n, e in emus.items()}, rs,
                                 fast_options(rate, keep_commands=True))
        assert report.ok, report.fault
        for r in rs:
            emu, res = emus[r.name], report.robots[r.name]
            goals = goal_ticks(emu, r)
            # one goal per tick after the arming write (goal = present), and they arrived
            assert len(goals) == res.ticks + 1
            np.testing.assert_array_equal(goals[0], [starts[r.name][j.id] for j in r.joints])
            assert_goals_safe(goals, r, rate)
            # the startup did not jump: the first tick is within one tick of the start pose
            jm = JointMap.build(r)
            first_step = np.abs(goals[1] - goals[0]) / jm.scale
            assert np.all(first_step <= jm.vmax / rate + 1.01 / jm.scale)
            # the trajectory itself arrived: where it is feasible the goals follow it
            plan_q = ticks_from_track(traj.times, track_positions(traj, r), 1 / rate)
            sent = np.array(res.commands[res.trajectory_start:res.trajectory_start + len(plan_q)])
            clipped = np.clip(plan_q, jm.lower, jm.upper)
            corr = [np.corrcoef(sent[:, k], clipped[:len(sent), k])[0, 1] for k in range(len(r.joints))]
            assert np.mean(corr) > 0.8, corr
            # it ended at rest with torque off everywhere
            assert res.completed and res.stop_mode == "rest"
            assert not any(torque_states(emu).values())
            assert sorted(res.torque_off) == sorted(j.id for j in r.joints)
            rest_ticks = np.array(list(jm.to_ticks(jm.rest).values()))
            assert np.abs(goals[-1] - rest_ticks).max() <= 1
            t = res.telemetry
            assert t["ticks"] == res.ticks and t["rate_hz"] > 0.9 * rate


def test_ctrl_c_holds_and_turns_torque_off_within_half_a_second():
    """Ctrl-C brakes to a standstill where the joints are and turns torque off: safe within
    0.5 s of the signal (DESIGN.md's target), with no second Ctrl-C. (It used to ease to the
    rest pose first, which took 1-1.7 s.)"""
    rs = robots()
    traj = gentle_trajectory(rs, seconds=3.0)
    opts = fast_options(100.0)
    opts.handle_signals = True
    sent: list[float] = []

    def interrupt():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN in a background job
    with emulators(rs) as emus:
        timers = []
        opts.on_armed = lambda _: timers.append(threading.Timer(0.9, interrupt)) or timers[-1].start()
        try:
            report = play_trajectory(traj, {n: e.path for n, e in emus.items()}, rs, opts)
        finally:
            for t in timers:
                t.cancel()
        assert report.interrupted and report.exit_code == 130 and report.fault is None
        for r in rs:
            res = report.robots[r.name]
            assert not res.completed and res.stop_mode == "hold"
            assert "Ctrl-C" in res.stop_reason
            assert not any(torque_states(emus[r.name]).values())
            off = max(t for s in emus[r.name].servos.values() for t, v in s.logs.torque if v == 0)
            assert off - sent[0] <= 0.5, f"{r.name}: torque off {off - sent[0]:.3f} s after SIGINT"
            assert_goals_safe(goal_ticks(emus[r.name], r), r, 100.0)
    assert signal.getsignal(signal.SIGINT) is before  # play put back what was there


def test_stop_event_and_telemetry_lines(tmp_path):
    import json

    rs = robots()
    traj = gentle_trajectory(rs, seconds=4.0)
    opts = fast_options(100.0)
    opts.stop_event = threading.Event()
    opts.telemetry_path = tmp_path / "run.jsonl"
    opts.telemetry_every_s = 0.3
    with emulators(rs) as emus:
        threading.Timer(1.2, opts.stop_event.set).start()
        report = play_trajectory(traj, {n: e.path for n, e in emus.items()}, rs, opts)
        assert all(not any(torque_states(e).values()) for e in emus.values())
    assert not report.interrupted and all(r.stop_mode == "rest" for r in report.robots.values())
    lines = [json.loads(x) for x in opts.telemetry_path.read_text().splitlines()]
    kinds = {(x["type"], x["robot"]) for x in lines}
    assert {("telemetry", "desk-dxl"), ("summary", "desk-sts")} <= kinds
    summary = next(x for x in lines if x["type"] == "summary" and x["robot"] == "desk-dxl")
    for key in ("rate_hz", "jitter_p50_ms", "jitter_p99_ms", "missed_deadlines", "read_retries",
                "error_max_rad", "torque_off"):
        assert key in summary


def test_record_then_play_round_trips_within_a_tick():
    robot = robots()[1]  # Feetech: sign-magnitude positions
    jm = JointMap.build(robot)
    fps, seconds = 50.0, 1.2
    t_ref: list[float] = []

    def motion(k, j):
        rest = jm.zero[k] + jm.direction[k] * j.rest * jm.scale
        sign = 1.0 if j.upper - j.rest > j.rest - j.lower else -1.0  # swing into the range
        amp = 0.25 * jm.scale * sign * jm.direction[k]

        def ticks(now: float) -> float:
            if not t_ref:
                return rest
            s = min(max((now - t_ref[0] - 0.2) / 0.8, 0.0), 1.0)  # still, then one smooth swing
            return rest + amp * 0.5 * (1 - math.cos(math.pi * s))
        return ticks

    with emulators([robot]) as emus:
        emu = emus[robot.name]
        for k, j in enumerate(robot.joints):
            emu.servo(j.id).external = motion(k, j)
        rb = open_robot(robot, emu.path, timeout_ms=3.0)
        try:
            def first(n, t):
                if not t_ref:
                    t_ref.append(time.monotonic())
            traj, clipped = record_trajectory(rb, fps=fps, duration=seconds, on_sample=first)
        finally:
            rb.close()
    assert clipped == 0 and traj.robots == (robot.name,) and traj.t is not None
    q = traj.track(robot.name).positions
    assert len(q) >= 0.9 * seconds * fps
    swing = q[-1] - q[0]
    assert np.allclose(np.abs(swing), 0.25, atol=2 / jm.scale)

    with emulators([robot]) as emus:
        emu = emus[robot.name]
        rate = 100.0
        # every tick runs (late ones back to back), so that a stalled machine cannot skip plan ticks
        report = play_trajectory(traj, {robot.name: emu.path}, [robot], fast_options(rate, skip_missed=False))
        assert report.ok, report.fault
        res = report.robots[robot.name]
        goals = goal_ticks(emu, robot)
    plan = ticks_from_track(traj.times, q, 1 / rate)
    want = np.array([list(jm.to_ticks(row).values()) for row in plan])
    sent = goals[1 + res.trajectory_start: 1 + res.trajectory_start + len(want)]
    assert len(sent) == len(want)
    assert np.abs(sent - want).max() <= 1, res.telemetry  # within one encoder tick of what was recorded


def test_a_bad_start_pose_is_refused_before_anything_moves():
    from dyadbot.bus.errors import BusError

    robot = robots()[0]
    j = robot.joints[0]
    with emulators([robot], positions={j.name: j.upper + 0.5}) as emus:
        with pytest.raises(BusError, match="outside its limits"):
            play_trajectory(gentle_trajectory([robot]), {robot.name: emus[robot.name].path}, [robot],
                            fast_options())
        assert all(not s.logs.goals and not s.logs.torque for s in emus[robot.name].servos.values())
