"""Evaluation metrics on signals whose right answer is known: each test can fail."""

from __future__ import annotations

import numpy as np
import pytest

from dyadbot import smplx_layout as L
from dyadbot.evaluation import beat, rules
from dyadbot.evaluation.correlation import LagCorrelation, ccc, ccc_columns
from dyadbot.evaluation.face import face_l2, face_lvd
from dyadbot.evaluation.features import arm_elevation, arm_speed, nod_signal
from dyadbot.evaluation.frechet import frechet_distance
from dyadbot.evaluation.roles import role_masks, role_windows
from dyadbot.evaluation.table import num
from dyadbot.evaluation.variation import SeedVariation, TimeVariation
from dyadbot.smplx_layout import rest_pose

FPS = 30.0


def test_frechet_is_zero_for_identical_sets_and_grows_with_a_shift():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 12))
    assert frechet_distance(x, x) == pytest.approx(0.0, abs=1e-8)
    fds = [frechet_distance(x, x + s) for s in (0.25, 0.5, 1.0, 2.0)]
    # a shift of every coordinate by s adds exactly 12 s²
    assert fds == pytest.approx([12 * s * s for s in (0.25, 0.5, 1.0, 2.0)], rel=1e-6)
    scaled = frechet_distance(x, 2 * x)
    assert scaled == pytest.approx(12.0, rel=0.1)  # tr(1 + 4 − 2·2) per coordinate = 1
    # a constant set (the mean-pose baseline) is finite and no warning reaches the user
    assert np.isfinite(frechet_distance(np.zeros((50, 12)), x))


def _arm_motion(seconds: float, period: float) -> np.ndarray:
    """Both shoulders swing as A·sin(2πt/period): speed minima at the swing's ends."""
    t = np.arange(int(seconds * FPS)) / FPS
    poses = np.tile(rest_pose(), (t.size, 1))
    for side in ("left", "right"):
        cols = L.pose_columns([L.joint_index(f"{side}_shoulder")])
        poses[:, cols[0]] += 0.4 * np.sin(2 * np.pi * t / period)
    return poses


def _clicks(times: np.ndarray, seconds: float, sr: int = 16000) -> np.ndarray:
    y = np.random.default_rng(1).normal(0, 1e-4, int(seconds * sr)).astype(np.float32)
    for t in times:
        i = int(t * sr)
        y[i:i + 400] += np.hanning(400).astype(np.float32) * np.sin(np.arange(400) * 0.9).astype(np.float32)
    return y


def test_beat_consistency_high_on_the_onsets_low_when_shifted():
    seconds, period = 12.0, 1.0
    speed = arm_speed(_arm_motion(seconds, period), FPS)
    beats = beat.motion_beats(speed, FPS)
    on = np.arange(0.25, seconds - 0.5, period / 2)  # where the swing turns: speed minima
    assert np.abs(beat.beat_distances(on, beats)).max() < 0.05
    aligned = beat.beat_consistency(on, beats)
    shifted = beat.beat_consistency(on + period / 4, beats)  # onsets at the speed maxima
    assert aligned > 0.85 and shifted < 0.1
    assert beat.beat_consistency(on, np.zeros(0)) == 0.0
    assert np.isnan(beat.beat_consistency(np.zeros(0), beats))
    # audio onsets found by librosa from clicks land on the clicks
    y = _clicks(on, seconds)
    found = beat.audio_onsets(y, 16000)
    assert np.abs(beat.beat_distances(on, found)).max() < 0.03
    assert beat.beat_consistency(found, beats) > 0.8


def test_still_motion_has_no_beats():
    poses = np.tile(rest_pose(), (300, 1))
    assert beat.motion_beats(arm_speed(poses, FPS), FPS).size == 0


def test_ccc_one_for_identical_zero_for_independent_negative_for_inverted():
    rng = np.random.default_rng(2)
    x = rng.normal(size=5000)
    assert ccc(x, x) == pytest.approx(1.0)
    assert abs(ccc(x, rng.normal(size=5000))) < 0.05
    assert ccc(x, -x) < -0.95
    assert ccc(np.zeros(100), x[:100]) == 0.0  # constant: no agreement
    assert ccc(x, x + 1.0) < ccc(x, x)  # a bias lowers it (unlike Pearson)
    cols = np.stack([x, 2 * x, np.ones_like(x)], axis=1)  # third column is constant: skipped
    assert ccc_columns(cols, cols) == pytest.approx(1.0)


def test_tlcc_finds_a_known_lag():
    from scipy.ndimage import gaussian_filter1d

    rng = np.random.default_rng(3)
    lc = LagCorrelation(30)
    for _ in range(4):  # pooled over pieces
        s = gaussian_filter1d(rng.normal(size=900), 3)
        lc.add(s, np.roll(s, 9) + 0.3 * s.std() * rng.normal(size=900))
    r, lag = lc.peak()
    assert lag == 9 and r > 0.8
    neg = LagCorrelation(30)
    s = gaussian_filter1d(rng.normal(size=900), 3)
    neg.add(s, np.roll(s, -5))
    assert neg.peak()[1] == -5
    assert np.isnan(LagCorrelation(5).peak()[0])


def test_face_l2_and_lvd():
    rng = np.random.default_rng(4)
    f = rng.normal(size=(200, 13))
    assert face_l2(f, f) == 0.0 and face_lvd(f, f) == 0.0
    off = np.zeros(13)
    off[3] = 0.5
    assert face_l2(f + off, f) == pytest.approx(0.5)
    assert face_lvd(f + off, f) == pytest.approx(0.0, abs=1e-12)  # same motion, other offset
    assert face_lvd(f[::-1].copy(), f) > 0.5
    mask = np.zeros(200, bool)
    mask[:50] = True
    g = f.copy()
    g[100:] += 1.0
    assert face_l2(g, f, mask) == 0.0


def test_variation_over_time_and_seeds():
    rng = np.random.default_rng(5)
    x = rng.normal(0, 0.2, size=(4000, 6))
    tv = TimeVariation()
    tv.add(x, np.ones(4000, bool))
    assert tv.value() == pytest.approx(0.2, rel=0.05)
    sv = SeedVariation()
    sv.add(np.stack([x, x, x]), np.ones(4000, bool))
    assert sv.value() == pytest.approx(0.0, abs=1e-12)
    sv = SeedVariation()
    sv.add(np.stack([x, x + 0.2]), np.ones(4000, bool))  # std of {a, a + 0.2} is 0.1
    assert sv.value() == pytest.approx(0.1)


def test_roles_from_speaking_flags():
    s = np.zeros((2, 100), bool)
    s[0, :40] = True
    s[1, 50:] = True
    s[0, 90:] = True  # overlap
    m = role_masks(s)
    assert m["speaker"][0, :40].all() and m["listener"][1, :40].all()
    assert not m["speaker"][:, 40:50].any() and not m["listener"][:, 40:50].any()  # gap
    assert not m["speaker"][:, 90:].any()  # overlap belongs to neither
    w = role_windows(s, 32, 16)
    assert (0, 0, "speaker") in w and (1, 0, "listener") in w
    assert (1, 64, "speaker") in w and (0, 64, "listener") in w


def test_nods_are_detected_and_timed_after_phrase_ends():
    t = np.arange(600) / FPS
    poses = np.tile(rest_pose(), (600, 1))
    head = L.pose_columns([L.joint_index("head")])[0]
    ends = np.array([2.0, 6.0, 10.0, 14.0])
    for e in ends:  # raised-cosine nods 0.3 s after each phrase end, 0.5 s wide
        x = np.clip((t - e - 0.3) / 0.25, -1, 1)
        poses[:, head] += 0.1 * 0.5 * (1 + np.cos(np.pi * x))
    poses[:, head] += np.random.default_rng(6).normal(0, 0.002, 600)
    nods = rules.detect_nods(nod_signal(poses), FPS)
    assert nods == pytest.approx(ends + 0.3, abs=0.04)
    timing = rules.NodTiming()
    timing.add(ends, nods, np.ones(600, bool), FPS)
    assert timing.hit_rate == 1.0 and timing.delay == pytest.approx(0.3, abs=0.04)
    assert timing.chance < 0.25  # 4 nods × 0.8 s windows in 20 s
    late = rules.NodTiming()
    late.add(ends + 1.0, nods, np.ones(600, bool), FPS)  # nods came before these "ends"
    assert late.hit_rate == 0.0


def test_stroke_lift_sees_arm_speed_at_the_strokes():
    speed = np.full(900, 0.2)
    strokes = np.array([3.0, 9.0, 15.0, 21.0])
    for s in strokes:
        speed[int(s * FPS)] = 2.0
    lift = rules.StrokeLift()
    lift.add(strokes, speed, np.ones(900, bool), FPS)
    assert lift.lift > 5 and lift.control == pytest.approx(1.0, rel=0.05)


def test_angular_velocity_does_not_jump_where_an_axis_angle_flips():
    from dyadbot.evaluation.features import angular_velocity

    t = np.arange(60) / FPS
    poses = np.zeros((60, L.POSE_DIM))
    elbow = L.pose_columns([L.joint_index("right_elbow")])
    angle = 2.8 + 1.0 * t  # passes π at t ≈ 0.34 s
    poses[:, elbow[1]] = angle
    # the file stores the same rotations the way scipy writes them: angle ≤ π, axis flipped
    from scipy.spatial.transform import Rotation

    poses[:, elbow] = Rotation.from_rotvec(poses[:, elbow]).as_rotvec()
    assert np.abs(np.diff(poses[:, elbow], axis=0)).max() > 6  # the raw axis-angle jumps by 2π
    w = angular_velocity(poses, (L.joint_index("right_elbow"),), FPS)
    assert np.allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-6)  # steady 1 rad/s


def test_arm_elevation_reads_the_upper_arm_angle():
    tpose = np.zeros((1, L.POSE_DIM))  # SMPL-X zero pose: arms straight out
    assert np.degrees(arm_elevation(tpose))[0] == pytest.approx(90.0)
    rest = arm_elevation(rest_pose()[None])[0]
    raised = rest_pose()
    for side, sign in (("left", 1), ("right", -1)):  # towards the T-pose, about z
        cols = L.pose_columns([L.joint_index(f"{side}_shoulder")])
        raised[cols[2]] += sign * 0.5
    assert np.degrees(rest) < 30 and arm_elevation(raised[None])[0] > rest + 0.3


def test_numbers_in_the_table():
    assert num(float("nan")) == "—" and num(None) == "—"
    assert num(5.53e-16) == "0" and num(0.012345) == "0.0123" and num(1234.5) == "1,234"
    assert num(0.000123) == "1.23e-04"
