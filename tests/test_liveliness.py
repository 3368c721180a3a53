"""Per-part liveliness (dyadbot.liveliness) and `dyadbot corpus stats`: known signals with known
answers, masking and pooling, input checks, the CLI on a tiny corpus, and the DESIGN.md
reference figures on the real BEAT2 clip (../shared/data, skipped when absent)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from dyadbot import smplx_layout as L
from dyadbot.cli.main import main
from dyadbot.errors import InputError
from dyadbot.liveliness import (
    HEAD_BANDS,
    PARTS,
    LivelinessPool,
    liveliness,
    pooled_liveliness,
    ratio,
)
from dyadbot.motion import DyadMotion

FPS = 30.0


def _still(T: int) -> np.ndarray:
    return np.zeros((T, L.POSE_DIM))


def _col(joint: str, axis: int) -> int:
    return int(L.pose_columns([L.joint_index(joint)])[axis])


def _sine(T: int, amp: float, freq: float, phase: float = 0.0) -> np.ndarray:
    return amp * np.sin(2 * np.pi * freq * np.arange(T) / FPS + phase)


def _smooth_random(T: int, seed: int, offset: float = 0.0) -> np.ndarray:
    """Lively but smooth motion on every joint (sum of slow sines, random phases)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None] / FPS
    out = offset + np.zeros((T, L.POSE_DIM))
    for f in (0.3, 0.8, 1.7):
        out += rng.uniform(0.02, 0.2, L.POSE_DIM) * np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3, L.POSE_DIM))
    return out


# --- known signals ----------------------------------------------------------------------------

def test_a_sine_gives_the_analytic_std_and_speed():
    T, A, f = 300, 0.4, 0.5  # five whole periods
    poses = _still(T)
    poses[:, _col("left_elbow", 0)] = _sine(T, A, f)
    live = liveliness(poses, FPS)
    elbows = live.parts["elbows"]
    n_components = 3 * len(PARTS["elbows"])  # one of 6 components moves
    assert elbows.std == pytest.approx(A / math.sqrt(2) / n_components, rel=1e-6)
    mean_abs_derivative = 2 / math.pi * A * 2 * math.pi * f  # mean |A w cos(w t)|
    assert elbows.speed == pytest.approx(mean_abs_derivative / len(PARTS["elbows"]), rel=0.01)
    for name in PARTS:
        if name != "elbows":
            assert live.parts[name].std == 0 and live.parts[name].speed == 0
            assert math.isnan(live.parts[name].speed_over_std)
    assert live.frames == T and live.seconds == pytest.approx(T / FPS)


def test_white_noise_jitter_has_a_much_higher_speed_over_std_than_a_slow_sine():
    T = 600
    smooth, noisy = _still(T), _still(T)
    cols = L.pose_columns(PARTS["wrists"])
    smooth[:, cols] = _sine(T, 0.3, 0.5)[:, None]
    noisy[:, cols] = np.random.default_rng(0).normal(0, 0.3 / math.sqrt(2), (T, cols.size))
    a, b = liveliness(noisy, FPS), liveliness(smooth, FPS)
    assert a.parts["wrists"].std == pytest.approx(b.parts["wrists"].std, rel=0.1)
    # all 3 components follow the sine: speed = sqrt(3) * (2/pi) A w, std = A / sqrt(2)
    sine_jitter = math.sqrt(3) * (2 / math.pi) * 2 * math.pi * 0.5 * math.sqrt(2)
    assert b.parts["wrists"].speed_over_std == pytest.approx(sine_jitter, rel=0.01)
    assert a.parts["wrists"].speed_over_std > 10 * b.parts["wrists"].speed_over_std
    r = ratio(a, b)["wrists"]
    assert r.std_ratio == pytest.approx(1.0, rel=0.1) and r.jitter_ratio > 10


def test_masking_removes_the_jump_between_segments():
    poses = _still(200)
    c = _col("head", 0)
    poses[100:110, c] = 1.0  # a burst outside the mask
    poses[110:, c] = 0.5  # a different posture after it
    mask = np.ones(200, bool)
    mask[100:110] = False
    masked = liveliness(poses, FPS, mask)
    assert masked.parts["neck+head"].speed == 0.0  # no pair crosses the gap
    assert masked.frames == 190
    held = np.r_[np.zeros(100), np.full(90, 0.5)]
    assert masked.parts["neck+head"].std == pytest.approx(held.std() / 6)
    assert liveliness(poses, FPS).parts["neck+head"].speed > 0.1  # the jumps count without the mask


def test_pooling_equals_the_concatenation_split_by_the_mask():
    a, b = _smooth_random(400, 1), _smooth_random(350, 2, offset=0.3)  # different means
    mask_a = np.ones(400, bool)
    mask_a[50:80] = False
    pooled = pooled_liveliness([(a, FPS, mask_a), (b, FPS, None)])
    joined = np.concatenate([a, np.zeros((1, L.POSE_DIM)), b])
    mask = np.concatenate([mask_a, [False], np.ones(350, bool)])
    whole = liveliness(joined, FPS, mask)
    assert pooled.frames == whole.frames == 720
    assert pooled.seconds == pytest.approx(whole.seconds)
    for name in PARTS:
        assert pooled.parts[name].std == pytest.approx(whole.parts[name].std, rel=1e-9)
        assert pooled.parts[name].speed == pytest.approx(whole.parts[name].speed, rel=1e-9)
    assert pooled.stroke_rate == pytest.approx(whole.stroke_rate)
    assert pooled.head_peak_rate == pytest.approx(whole.head_peak_rate)
    for k in pooled.head_bands:
        assert pooled.head_bands[k] == pytest.approx(whole.head_bands[k], rel=1e-9)
    # not a mean of per-clip stds: the offset between the clips adds to the pooled std
    per_clip = np.mean([liveliness(a, FPS, mask_a).parts["hands"].std, liveliness(b, FPS).parts["hands"].std])
    assert pooled.parts["hands"].std > 1.2 * per_clip


def test_a_one_hertz_nod_shows_in_the_head_band_and_the_peak_rate():
    T = 20 * int(FPS)
    poses = _still(T)
    poses[:, _col("head", 0)] = _sine(T, math.radians(10), 1.0)
    live = liveliness(poses, FPS)
    assert set(live.head_bands) == {label for label, _, _ in HEAD_BANDS}
    assert sum(live.head_bands.values()) == pytest.approx(1.0)
    assert live.head_bands["0.5-2 Hz"] > 0.95
    assert live.head_peak_rate == pytest.approx(1.0, abs=0.06)
    small = _still(T)
    small[:, _col("head", 0)] = _sine(T, math.radians(1), 1.0)  # 2 degrees peak to trough: no nod
    assert liveliness(small, FPS).head_peak_rate == 0
    assert all(math.isnan(v) for v in liveliness(_still(T), FPS).head_bands.values())  # a still head


def test_strokes_are_counted_from_elbow_and_wrist_speed_peaks():
    T = 20 * int(FPS)
    poses = _still(T)
    poses[:, _col("right_elbow", 1)] = _sine(T, 0.5, 1.0)  # |speed| peaks twice a period at 3.1 rad/s
    assert liveliness(poses, FPS).stroke_rate == pytest.approx(2.0, abs=0.1)
    slow = _still(T)
    slow[:, _col("right_elbow", 1)] = _sine(T, 0.1, 1.0)  # peaks at 0.6 rad/s: below the threshold
    assert liveliness(slow, FPS).stroke_rate == 0


def test_results_are_read_only():
    live = liveliness(_smooth_random(100, 3), FPS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        live.stroke_rate = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        live.parts["jaw"].std = 1.0
    with pytest.raises(TypeError):
        live.parts["jaw"] = None
    with pytest.raises(TypeError):
        live.head_bands["0-0.5 Hz"] = 0.0


@pytest.mark.parametrize("poses, mask, match", [
    (np.zeros((50, 164)), None, r"shape \(50, 164\)"),
    (np.zeros((50, 55, 3)), None, r"expected \(T, 165\)"),
    (np.zeros((1, 165)), None, "at least 2"),
    (np.zeros((50, 165)), np.r_[True, np.zeros(49, bool)], "at least 2"),
    (np.zeros((50, 165)), np.tile([True, False], 25), "consecutive"),
    (np.zeros((50, 165)), np.ones(49, bool), r"mask has shape \(49,\)"),
    (np.zeros((50, 165)), np.full(50, 0.5), "booleans"),
])
def test_bad_input_is_a_clear_input_error(poses, mask, match):
    with pytest.raises(InputError, match=match):
        liveliness(poses, FPS, mask)


def test_nan_and_bad_fps_are_input_errors():
    poses = _still(50)
    poses[7, 12] = np.nan
    with pytest.raises(InputError, match="NaN.*frame 7"):
        liveliness(poses, FPS)
    for fps in (0, -30, float("nan"), "fast"):
        with pytest.raises(InputError, match="fps"):
            liveliness(_still(50), fps)


def test_an_empty_pool_is_an_input_error():
    pool = LivelinessPool()
    assert not pool.usable
    with pytest.raises(InputError, match="0 frame"):
        pool.result()


# --- the CLI ----------------------------------------------------------------------------------

def _dyad(T: int, seed: int) -> DyadMotion:
    """Person 0 speaks the first half and gestures; person 1 speaks the second half, stiller."""
    lively = _smooth_random(T, seed)
    calm = 0.2 * _smooth_random(T, seed + 100)
    speaking = np.zeros((2, T), bool)
    speaking[0, : T // 2] = True
    speaking[1, T // 2:] = True
    poses = np.stack([np.where(speaking[0][:, None], lively, calm), np.where(speaking[1][:, None], lively, calm)])
    return DyadMotion(FPS, poses, np.zeros((2, T, 10)), np.zeros((2, T, 3)), np.zeros((2, 10)), speaking,
                      ("a", "b"), f"test:{seed}")


@pytest.fixture
def corpus(tmp_path):
    root = tmp_path / "corpus"
    motions = [_dyad(300, 1), _dyad(240, 2)]
    for i, m in enumerate(motions):
        (root / f"clip_{i:05d}").mkdir(parents=True)
        m.save(root / f"clip_{i:05d}" / "motion.npz")
    return root, motions


@pytest.fixture
def reference(tmp_path):
    path = tmp_path / "real.npz"
    DyadMotion.single(FPS, _smooth_random(400, 9), name="real").save(path)  # speaking all False
    return path


def _expected(motions, speaking: bool):
    items = [(m.poses[i], m.fps, m.speaking[i] == speaking) for m in motions for i in range(m.n_people)]
    return pooled_liveliness(items)


def test_cli_stats_prints_speaker_and_listener_rows(corpus, capsys):
    root, motions = corpus
    assert main(["corpus", "stats", str(root)]) == 0
    out = capsys.readouterr().out
    assert f"{root} [speaker]" in out and f"{root} [listener]" in out and "ratio" not in out
    speaker, listener = _expected(motions, True), _expected(motions, False)
    assert speaker.parts["elbows"].std > 2 * listener.parts["elbows"].std
    assert f"{speaker.frames} frames" in out and "2 clip(s), 4 person-clip(s)" in out
    elbow_lines = [line.split() for line in out.splitlines() if line.strip().startswith("elbows")]
    assert [float(w[1]) for w in elbow_lines] == pytest.approx(
        [speaker.parts["elbows"].std, listener.parts["elbows"].std], abs=6e-5)
    assert "stroke rate" in out and "head peak rate" in out and "0.5-2 Hz" in out


def test_cli_stats_against_a_reference_writes_ratios_and_json(corpus, reference, tmp_path, capsys):
    root, motions = corpus
    out_json = tmp_path / "stats.json"
    rc = main(["corpus", "stats", str(root), "--against", str(reference), "--json", str(out_json)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "std ratio" in out and "jitter ratio" in out
    assert "[listener]" in out.split(str(root))[-1]  # the input has both rows
    data = json.loads(out_json.read_text())
    assert list(data["reference"]["rows"]) == ["speaker"]  # no speaking annotation: all frames
    ref = liveliness(DyadMotion.load(reference).poses[0], FPS)
    assert data["reference"]["rows"]["speaker"]["frames"] == 400
    [block] = data["inputs"]
    assert block["clips"] == 2 and block["person_clips"] == 4 and set(block["rows"]) == {"speaker", "listener"}
    for role, speaking in (("speaker", True), ("listener", False)):
        want = ratio(_expected(motions, speaking), ref)
        got = block["rows"][role]["ratio"]
        for name in PARTS:
            assert got[name]["std_ratio"] == pytest.approx(want[name].std_ratio, rel=1e-4)
            assert got[name]["jitter_ratio"] == pytest.approx(want[name].jitter_ratio, rel=1e-4)
    speaker = block["rows"]["speaker"]
    assert set(speaker["parts"]["hands"]) == {"std", "speed", "speed_over_std"}
    assert sum(speaker["head_bands"].values()) == pytest.approx(1.0)
    assert not list(tmp_path.glob(".stats.json.*"))  # no temporary file left behind


def test_cli_stats_reads_single_motion_files(reference, capsys):
    assert main(["corpus", "stats", str(reference)]) == 0
    out = capsys.readouterr().out
    assert "[speaker]" in out and "[listener]" not in out and "400 frames" in out


def _bad_inputs(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    return [
        [str(tmp_path / "missing")],
        [str(tmp_path / "empty")],
        [str(tmp_path / "junk.npz")],
        [str(tmp_path / "empty"), "--against", str(tmp_path / "missing")],
    ]


@pytest.mark.parametrize("case", range(4))
def test_cli_stats_bad_input_is_one_line_and_exit_2(case, tmp_path, capsys):
    args = _bad_inputs(tmp_path)[case]
    out_json = tmp_path / "out.json"
    rc = main(["corpus", "stats", *args, "--json", str(out_json)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("error:")
    assert not out_json.exists()


def test_cli_stats_bad_json_path_is_refused_before_work(corpus, tmp_path, capsys):
    root, _ = corpus
    rc = main(["corpus", "stats", str(root), "--json", str(tmp_path / "nofolder" / "x.json")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error:") and len(err.splitlines()) == 1


# --- the real BEAT2 clip ----------------------------------------------------------------------

# DESIGN.md's reference liveliness of 2_scott_0_1_1 (speed rad/s, std rad), as printed there.
BEAT2_REFERENCE = {
    "neck+head": (0.31, 0.056), "collars+shoulders": (0.54, 0.106), "elbows": (1.41, 0.346),
    "wrists": (1.18, 0.190), "jaw": (0.11, 0.005), "hands": (0.80, 0.107),
}


def _close(got: float, printed: float, decimals: int) -> bool:
    """Within 5 %, or within the rounding of a figure printed with `decimals` decimals."""
    return abs(got - printed) <= max(0.05 * printed, 0.5 * 10.0**-decimals)


@pytest.mark.beat2
def test_beat2_reproduces_the_design_reference_figures(beat2_npz):
    from dyadbot.importers import load_motion

    motion = load_motion(beat2_npz)
    live = liveliness(motion.poses[0], motion.fps)
    for name, (speed, std) in BEAT2_REFERENCE.items():
        got = live.parts[name]
        assert abs(got.speed - speed) <= 0.05 * speed, (name, got.speed)
        assert _close(got.std, std, 3), (name, got.std)
        assert 4 <= got.speed_over_std <= 8 or name == "jaw"
    assert live.head_peak_rate == pytest.approx(0.68, abs=0.01)  # = corpus calibration's figure
    assert 1.0 < live.stroke_rate < 2.0
    assert live.head_bands["0-0.5 Hz"] > live.head_bands["0.5-2 Hz"] > live.head_bands["2-4 Hz"]


@pytest.mark.beat2
def test_beat2_against_itself_gives_unit_ratios(beat2_npz, tmp_path, capsys):
    out_json = tmp_path / "s.json"
    assert main(["corpus", "stats", str(beat2_npz), "--against", str(beat2_npz), "--json", str(out_json)]) == 0
    ratios = json.loads(out_json.read_text())["inputs"][0]["rows"]["speaker"]["ratio"]
    for name in PARTS:
        assert ratios[name]["std_ratio"] == pytest.approx(1.0) and ratios[name]["jitter_ratio"] == pytest.approx(1.0)
