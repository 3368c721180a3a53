"""Fault injection: noisy replies, a servo that vanishes, a port that vanishes, an overload."""

from __future__ import annotations

import threading
import time

from bus_fixtures import (
    FaultPlan,
    assert_goals_safe,
    emulators,
    fast_options,
    gentle_trajectory,
    goal_ticks,
    robots,
    torque_states,
)

from dyadbot.bus.play import play_trajectory

TICKS = 10_000


def test_two_percent_bad_replies_over_10000_ticks_never_send_an_unsafe_goal():
    rs = robots()
    rate = 1000.0
    # every tick runs (late ones back to back), so each bus really does 10,000 ticks
    opts = fast_options(rate, skip_missed=False)
    opts.timeout_ms = 2.0
    traj = gentle_trajectory(rs, seconds=TICKS / rate, fps=100.0, amp=0.3)
    faults = FaultPlan(drop_rate=0.01, corrupt_rate=0.01, seed=3)
    with emulators(rs, faults=faults) as emus:
        report = play_trajectory(traj, {n: e.path for n, e in emus.items()}, rs, opts)
        assert report.ok, report.fault
        for r in rs:
            emu, res = emus[r.name], report.robots[r.name]
            assert res.completed and res.trajectory_ticks >= TICKS
            assert emu.stats.dropped > 0.005 * emu.stats.replies
            assert emu.stats.corrupted > 0.005 * emu.stats.replies
            assert res.bus["timeouts"] > 0 and res.bus["corrupt"] > 0
            assert res.telemetry["reads_failed"] > 0  # counted, and the loop carried on
            goals = goal_ticks(emu, r)
            assert len(goals) == res.ticks + 1 >= TICKS
            assert_goals_safe(goals, r, rate)
            assert not any(torque_states(emu).values())


def test_failed_reads_are_retried_within_the_tick():
    rs = robots()
    with emulators(rs, faults=FaultPlan(drop_rate=0.03, seed=5)) as emus:
        report = play_trajectory(gentle_trajectory(rs, seconds=1.0), {n: e.path for n, e in emus.items()},
                                 rs, fast_options(100.0))
    assert report.ok, report.fault
    for res in report.robots.values():
        t = res.telemetry
        assert t["read_retries"] > 0
        assert res.bus["retries"] >= t["read_retries"] and res.bus["timeouts"] > 0


def _play_with(fault, robot_name: str, at: float = 0.8):
    """Play 3 s on both robots; `fault(emulator)` runs `at` s after torque on."""
    rs = robots()
    opts = fast_options(100.0)
    injected: list[float] = []
    with emulators(rs) as emus:
        def inject():
            injected.append(time.monotonic())
            fault(emus[robot_name])

        def armed(_):
            threading.Timer(at, inject).start()
        opts.on_armed = armed
        report = play_trajectory(gentle_trajectory(rs, seconds=3.0), {n: e.path for n, e in emus.items()},
                                 rs, opts)
        return report, emus, injected[0]


def test_a_servo_that_vanishes_stops_both_robots_within_half_a_second():
    report, emus, t_fault = _play_with(lambda emu: emu.remove_servo(3), "desk-dxl")
    assert report.exit_code == 1
    assert "servo 3 (head_pitch) of desk-dxl stopped answering" in report.fault
    for name, res in report.robots.items():
        assert not res.completed and res.stop_mode == "hold"
        assert res.stop_time - t_fault <= 0.5, f"{name} took {res.stop_time - t_fault:.3f} s to stop"
        assert not any(torque_states(emus[name]).values()), name
        robot = next(r for r in robots() if r.name == name)
        assert_goals_safe(goal_ticks(emus[name], robot), robot, 100.0)
    assert report.robots["desk-dxl"].unanswered == [3]


def test_a_port_that_vanishes_stops_the_other_robot_within_half_a_second():
    report, emus, t_fault = _play_with(lambda emu: emu.vanish(), "desk-sts")
    assert report.exit_code == 1
    sts, dxl = report.robots["desk-sts"], report.robots["desk-dxl"]
    assert "lost the serial port" in sts.fault and "switch their power off" in sts.fault
    assert dxl.stop_mode == "hold" and dxl.stop_time - t_fault <= 0.5
    assert not any(torque_states(emus["desk-dxl"]).values())
    assert sorted(sts.unanswered) == sorted(j.id for j in robots()[1].joints)


def test_an_overload_stops_the_robots_with_a_clear_message():
    report, emus, t_fault = _play_with(lambda emu: emu.trip(5), "desk-sts", at=0.5)
    assert report.exit_code == 1
    assert "servo 5 (left_ear) of desk-sts reports overload" in report.fault
    for name, res in report.robots.items():
        assert res.stop_mode == "hold" and res.stop_time - t_fault < 1.0
        assert not any(torque_states(emus[name]).values())


def test_only_the_faulty_robot_stops_when_asked():
    rs = robots()
    opts = fast_options(100.0)
    opts.stop_others_on_fault = False
    with emulators(rs) as emus:
        opts.on_armed = lambda _: threading.Timer(0.5, emus["desk-dxl"].remove_servo, (7,)).start()
        report = play_trajectory(gentle_trajectory(rs, seconds=1.5), {n: e.path for n, e in emus.items()},
                                 rs, opts)
    assert report.robots["desk-dxl"].stop_mode == "hold"
    assert report.robots["desk-sts"].completed and report.robots["desk-sts"].stop_mode == "rest"
    assert report.exit_code == 1
