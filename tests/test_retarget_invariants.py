"""Retargeting never produces an unsafe trajectory, whatever the input motion.

Random and adversarial motion (noise, jumps every frame, poses far past every limit, very
short clips, odd frame rates) must still give: every sample inside the joint limits, no step
over the velocity cap, no second difference over the acceleration cap, and duration × rate
samples.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dyadbot.motion import DyadMotion
from dyadbot.robot import load_robot
from retarget import retarget_motion, retarget_person
from retarget.limits import cap_acceleration, cap_velocity, soft_clamp

ROBOTS = [load_robot("desk-dxl"), load_robot("desk-sts")]
TOL = 1e-9


def assert_safe(track, robot, rate, n_expected):
    q = track.positions
    assert q.shape == (n_expected, len(robot.joints))
    lower = np.array([j.lower for j in robot.joints])
    upper = np.array([j.upper for j in robot.joints])
    vmax = np.array([j.max_velocity for j in robot.joints]) / rate
    amax = np.array([j.max_acceleration for j in robot.joints]) / rate**2
    assert np.all(q >= lower - TOL) and np.all(q <= upper + TOL)
    assert np.all(np.abs(np.diff(q, axis=0)) <= vmax + TOL)
    if len(q) > 2:
        assert np.all(np.abs(np.diff(q, n=2, axis=0)) <= amax + TOL)


def motion_from(poses, expr, fps):
    return DyadMotion.single(fps, poses, expressions=expr)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), T=st.integers(2, 400), fps=st.sampled_from([15.0, 24.0, 30.0, 59.94, 120.0]),
       rate=st.sampled_from([25.0, 50.0, 100.0, 333.0]), scale=st.sampled_from([0.01, 0.5, 3.0, 30.0]),
       kind=st.sampled_from(["noise", "flip", "steps", "constant"]))
def test_random_and_adversarial_motion_is_always_safe(seed, T, fps, rate, scale, kind):
    rng = np.random.default_rng(seed)
    if kind == "noise":
        poses = rng.normal(0, scale, (T, 165))
    elif kind == "flip":  # every frame jumps between two far-apart poses
        a, b = rng.normal(0, scale, (2, 165))
        poses = np.where((np.arange(T) % 2)[:, None] == 0, a, b)
    elif kind == "steps":
        poses = np.repeat(rng.normal(0, scale, (max(1, T // 37 + 1), 165)), 37, axis=0)[:T]
    else:
        poses = np.tile(rng.normal(0, scale, 165), (T, 1))
    expr = rng.normal(0, scale * 10, (T, 100))
    m = motion_from(poses, expr, fps)
    n_expected = max(2, int(round(T / fps * rate)))
    for robot in ROBOTS:
        track, summary = retarget_person(m, robot, rate=rate)
        assert_safe(track, robot, rate, n_expected)
        assert len(summary.joints) == len(robot.joints)


def test_two_people_map_to_two_robots_in_order():
    rng = np.random.default_rng(1)
    a = motion_from(rng.normal(0, 0.2, (90, 165)), np.zeros((90, 10)), 30.0)
    b = motion_from(rng.normal(0, 0.2, (90, 165)), np.zeros((90, 10)), 30.0)
    traj, summaries = retarget_motion(DyadMotion.stack([a, b]), ROBOTS, rate=100.0)
    assert traj.robots == ("desk-dxl", "desk-sts") and traj.n_frames == 300
    assert [s.robot for s in summaries] == ["desk-dxl", "desk-sts"]
    for track, robot in zip(traj.tracks, ROBOTS, strict=True):
        assert_safe(track, robot, 100.0, 300)


def test_velocity_cap_leaves_slow_signals_alone_and_limits_fast_ones():
    t = np.linspace(0, 2, 201)[:, None]
    slow = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    y, changed = cap_velocity(slow, np.array([10.0]), 100.0)
    np.testing.assert_array_equal(y, slow)
    assert not changed.any()
    step = (t > 1).astype(float)
    y, changed = cap_velocity(step, np.array([2.0]), 100.0)
    assert np.abs(np.diff(y, axis=0)).max() <= 0.02 + TOL
    assert y[0, 0] == 0 and y[-1, 0] == 1 and changed.any()


def test_acceleration_cap_keeps_range_and_velocity():
    rng = np.random.default_rng(3)
    x, _ = cap_velocity(rng.uniform(-1, 1, (500, 3)), np.array([3.0, 3.0, 3.0]), 100.0)
    y, widths = cap_acceleration(x, np.array([20.0, 20.0, 20.0]), 100.0)
    assert np.all(widths > 1)
    assert np.abs(np.diff(y, 2, axis=0)).max() <= 20.0 / 100**2 + TOL
    assert np.abs(np.diff(y, axis=0)).max() <= 3.0 / 100 + TOL
    assert y.min() >= x.min() - TOL and y.max() <= x.max() + TOL


def test_soft_clamp_is_identity_inside_and_never_reaches_a_limit():
    x = np.linspace(-5, 5, 1001)[:, None]
    y = soft_clamp(x, np.array([-1.0]), np.array([1.0]), 0.1)
    inside = np.abs(x) <= 0.9
    np.testing.assert_array_equal(y[inside], x[inside])
    assert y.max() <= 1.0 and y.min() >= -1.0
    assert np.all(np.diff(y[:, 0]) >= 0)  # monotone: a bigger demand never gives a smaller angle


@pytest.mark.parametrize("people, mirror, n_robots, match", [
    (2, True, 2, "one-person"), (2, False, 1, "two robots")])
def test_robot_person_mismatch_is_explained(people, mirror, n_robots, match):
    from dyadbot.errors import InputError

    a = motion_from(np.zeros((30, 165)), np.zeros((30, 10)), 30.0)
    m = DyadMotion.stack([a] * people)
    with pytest.raises(InputError, match=match):
        retarget_motion(m, ROBOTS[:n_robots], mirror=mirror)
