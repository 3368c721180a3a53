"""Streaming retarget and the goal feed: continuity and caps across windows, no burst when
compute is starved (a slow generator on emulated buses), idle fallback in telemetry."""

from __future__ import annotations

import json

import numpy as np
import pytest
from bus_fixtures import assert_goals_safe, emulators, goal_ticks, robots, torque_states
from live_helpers import MODEL, SR, conversation, fast_live

from dyadbot.bus.feed import GoalFeed
from dyadbot.bus.joints import JointMap
from dyadbot.demo_motion import scripted_exchange
from dyadbot.generator import load_model
from dyadbot.live.file_source import FileSource
from dyadbot.live.idle import IdleMotion
from dyadbot.live.loop import run_live
from retarget import retarget_person
from retarget.streaming import StreamRetargeter


@pytest.mark.parametrize("person, name", [(0, "desk-dxl"), (1, "desk-sts")])
def test_streaming_retarget_keeps_caps_across_windows_and_follows_offline(person, name):
    m = scripted_exchange()
    robot = next(r for r in robots() if r.name == name)

    def run(sizes):
        sr, out, f, k = StreamRetargeter(robot, m.fps), [], 0, 0
        while f < m.poses.shape[1]:
            n = sizes[k % len(sizes)]
            c = sr.push(m.poses[person, f:f + n], m.expressions[person, f:f + n], f)
            assert not out or c.first == out[-1].first + out[-1].n
            out.append(c)
            f, k = f + n, k + 1
        return np.vstack([c.positions for c in out])

    q = run([4])
    np.testing.assert_allclose(run([1, 7, 3, 4, 9]), q, atol=1e-12)  # windows do not matter
    vmax = np.array([j.max_velocity for j in robot.joints])
    amax = np.array([j.max_acceleration for j in robot.joints])
    assert np.all(np.abs(np.diff(q, axis=0)) * 100 <= vmax * (1 + 1e-6))
    assert np.all(np.abs(np.diff(q, 2, axis=0)) * 1e4 <= amax * (1 + 1e-6))
    lo, hi = [np.array([getattr(j, a) for j in robot.joints]) for a in ("lower", "upper")]
    assert np.all(q >= lo) and np.all(q <= hi)
    offline, _ = retarget_person(m, robot, person, 100)
    n = min(len(q), len(offline.positions))
    lag = 4  # ~38 ms: the causal low-pass's delay
    err = np.abs(q[lag:n] - offline.positions[: n - lag])
    assert err.mean() < 0.01 and np.percentile(err, 99) < 0.2


def test_goal_feed_blends_to_idle_without_bursting_and_announces_it():
    robot = robots()[1]
    idle = IdleMotion(robot)
    events = []
    feed = GoalFeed.startup_to_idle(np.array([j.rest for j in robot.joints]), idle, 0.3, 0.01,
                                    blend_s=0.2, on_event=events.append, announce_s=0.05)
    feed.bind_clock(0.0)
    feed.set_origin(0.3)  # goal 0 is due at tick 30
    wave = np.array([j.rest for j in robot.joints]) + 0.3 * np.sin(np.arange(400) / 40)[:, None]
    feed.put(0, wave[:100])
    feed.put(200, wave[200:400])  # goals 100..199 never come (compute behind)
    q = np.array([feed.target(k)[0] for k in range(0, 430)])  # goal 399 plays at tick 429
    assert not feed.ended(430)
    feed.close()
    assert feed.ended(430) and not feed.ended(429)
    kinds = [e.kind for e in events]
    assert kinds == ["idle", "resumed"], kinds
    assert feed.stats.idle_episodes == 1 and feed.stats.idle_ticks == 100
    # motion up to the gap is the goals themselves, then it eases to idle and back over
    # blend_s (20 ticks): no step is bigger than the motion's own plus the blend's share
    np.testing.assert_allclose(q[30 + 60:130], wave[60:100])
    far = np.abs(wave - idle(0.0)).max()
    assert np.abs(np.diff(q, axis=0)).max() <= np.abs(np.diff(wave, axis=0)).max() + 1.5 * far / 20
    assert np.abs(q[230:] - wave[200:400]).max(axis=1)[-1] < 1e-9  # caught up: the goals again


def test_compute_behind_from_the_first_goal_is_announced_as_idle():
    """Every goal arrives after its tick (a machine that is always too slow): no goal plays,
    each is dropped as late, and the gap is still an "idle" event — not silent."""
    robot = robots()[1]
    idle = IdleMotion(robot)
    events = []
    feed = GoalFeed.startup_to_idle(np.array([j.rest for j in robot.joints]), idle, 0.1, 0.01,
                                    on_event=events.append, announce_s=0.05)
    feed.bind_clock(0.0)
    feed.set_origin(0.1)  # goal 0 is due at tick 10
    rest = np.array([j.rest for j in robot.joints])
    for k in range(0, 200):
        feed.target(k)
        if k >= 20 and k % 10 == 0:  # each window comes 10 ticks after its first goal's tick
            feed.put(k - 20, np.tile(rest, (10, 1)))
    assert feed.stats.goals_played == 0 and feed.stats.goals_late == feed.stats.goals_in > 100
    assert [e.kind for e in events] == ["idle"] and feed.stats.idle_announced == 1


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def test_a_starved_generator_never_bursts_and_says_so(model, tmp_path):
    """Each generator step takes 0.2 s (longer than the 0.133 s of audio it covers): the
    robots fall back to idle, goals that come late are dropped, every goal stays within the
    caps, telemetry says so, and the run still ends with torque off."""
    audio = conversation(3.5, [(0, 0.2, 3.3)])
    rs = robots()
    tel = tmp_path / "t.jsonl"
    with emulators(rs) as emus:
        report = run_live(FileSource(samples=audio, sr=SR), model, rs,
                          {n: e.path for n, e in emus.items()},
                          options=fast_live(slow_step_s=0.2, delay_s=0.45, telemetry_path=str(tel)))
        for r in rs:
            assert_goals_safe(goal_ticks(emus[r.name], r), r, 100.0)
            assert not any(torque_states(emus[r.name]).values())
    assert report.exit_code == 0 and report.ended, (report.fault, report.audio_error)
    for name, f in report.feeds.items():
        assert f["goals_late"] > 50 and f["idle_announced"] >= 1, (name, f)
    assert any(ev.kind == "idle" for _, ev in report.events)
    lines = [json.loads(x) for x in tel.read_text().splitlines()]
    assert any(r["idle"] for x in lines if x["type"] == "live" for r in x["robots"].values())
    assert lines[-1]["type"] == "summary" and lines[-1]["feeds"]["desk-dxl"]["idle_announced"] >= 1


def test_live_gives_rules_their_speaking_term(model):
    """A rule's speaking term (Reachy Mini's antennas open while their person speaks) works
    live as it does offline: here desk-dxl's jaw follows only whether A speaks (+0.3 rad)."""
    import dataclasses

    from dyadbot.robot_rules import LinearRule

    dxl, sts = robots()
    joints = tuple(dataclasses.replace(j, rule=LinearRule(speaking=0.3)) if j.name == "jaw" else j
                   for j in dxl.joints)
    dxl = dataclasses.replace(dxl, joints=joints)
    rs = [dxl, sts]
    audio = conversation(4.0, [(0, 0.3, 3.7)])
    with emulators(rs) as emus:
        report = run_live(FileSource(samples=audio, sr=SR), model, rs,
                          {n: e.path for n, e in emus.items()}, options=fast_live())
        goals = goal_ticks(emus[dxl.name], dxl)
    assert report.exit_code == 0 and report.ended, (report.fault, report.audio_error)
    jaw = next(k for k, j in enumerate(dxl.joints) if j.name == "jaw")
    jm = JointMap.build(dxl)
    q = np.array([jm.to_radians(dict(zip(jm.ids, g, strict=True)))[jaw] for g in goals])
    assert q.max() > 0.25, q.max()  # opened while A spoke (it stayed shut without the flags)
