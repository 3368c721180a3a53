"""The synthetic conversation corpus: determinism, timing, rule events against audio and motion,
the loader's skip-with-warning behaviour, BEAT2 loading and bad CLI input."""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from dyadbot import smplx_layout as L
from dyadbot.audio import extract_features, load_audio
from dyadbot.cli.main import main
from dyadbot.corpus import (
    CorpusSkipSummary,
    CorpusSpec,
    LoadReport,
    SkippedClip,
    iter_beat2,
    iter_clips,
    read_events,
    synth_corpus,
)
from dyadbot.corpus.calibration import global_rotations, head_angles, joint_positions
from dyadbot.corpus.motion_rules import gaze_rest_pose
from dyadbot.corpus.turns import TurnTiming, sample_gap, sample_turn_duration
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")
FPS = 30.0


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    """Three 12 s clips made through the CLI (seed 7)."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed")
    out = tmp_path_factory.mktemp("corpus") / "c"
    rc = main(["corpus", "synth", "--hours", "0.01", "--clip-seconds", "12", "--seed", "7", "-o", str(out), "-q"])
    assert rc == 0
    return out


def _clips(root: Path):
    for d in sorted(root.glob("clip_*")):
        yield d, DyadMotion.load(d / "motion.npz"), read_events(d / "events.csv")


# --- determinism ------------------------------------------------------------------------------

@needs_espeak
def test_same_seed_same_bytes_with_any_job_count(corpus, tmp_path):
    again = tmp_path / "again"
    synth_corpus(CorpusSpec(again, 0.01, 7, clip_seconds=12, jobs=2), progress=False)
    first, second = _hashes(corpus), _hashes(again)
    assert len(first) == 3 * 4 + 1
    assert first == second


@needs_espeak
def test_same_seed_same_bytes_with_any_blas_thread_count(corpus, tmp_path):
    """The motion follows audio features computed with matrix products; a BLAS that splits
    them over other thread counts must not change a byte (it did: OpenBLAS, 1 vs 2)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        synth_corpus(CorpusSpec(tmp_path / "one", 0.01, 7, clip_seconds=12, jobs=1), progress=False)
    with threadpool_limits(limits=2):
        synth_corpus(CorpusSpec(tmp_path / "two", 0.01, 7, clip_seconds=12, jobs=1), progress=False)
    assert _hashes(tmp_path / "one") == _hashes(tmp_path / "two") == _hashes(corpus)


@needs_espeak
def test_different_seed_differs(corpus, tmp_path):
    other = tmp_path / "other"
    synth_corpus(CorpusSpec(other, 12 / 3600, 8, clip_seconds=12), progress=False)
    a, b = _hashes(corpus), _hashes(other)
    for f in ("motion.npz", "audio.wav", "events.csv"):
        assert a[f"clip_00000/{f}"] != b[f"clip_00000/{f}"]


@needs_espeak
def test_corpus_json(corpus):
    info = json.loads((corpus / "corpus.json").read_text())
    assert info["seed"] == 7 and info["n_clips"] == 3 and info["hours"] == 0.01
    assert len(info["identities"]) == 8 and "backchannel_rate" in info["identities"][0]
    assert info["rules"]["timing"]["gap_mean"] == 0.2
    assert info["counts"]["turn_start"] > 10 and info["counts"]["gesture_stroke"] > 10


# --- turn taking ------------------------------------------------------------------------------

def test_turn_timing_sampler_matches_levinson_torreira():
    rng, p = np.random.default_rng(0), TurnTiming()
    turns = np.array([sample_turn_duration(rng, p) for _ in range(20000)])
    gaps = np.array([sample_gap(rng, p) for _ in range(20000)])
    assert 1.85 < turns.mean() < 2.15
    assert 0.17 < gaps.mean() < 0.23 and 0.15 < np.median(gaps) < 0.25
    assert 0.12 < (gaps < 0).mean() < 0.3  # some overlap, a minority


@needs_espeak
def test_turns_alternate_and_have_conversational_timing(corpus):
    durations, gaps = [], []
    for _, motion, events in _clips(corpus):
        starts = [e for e in events if e.kind == "turn_start"]
        ends = {int(e.value): e for e in starts}
        turn_ends = [e for e in events if e.kind == "turn_end"]
        people = [e.person for e in sorted(starts, key=lambda e: int(e.value))]
        assert all(a != b for a, b in zip(people, people[1:], strict=False)), "roles swap at every turn"
        assert motion.speaking[0].any() and motion.speaking[1].any()
        durations += [float(e.value) for e in turn_ends]
        order = sorted(starts, key=lambda e: int(e.value))
        end_times = sorted(e.time for e in turn_ends)
        gaps += [order[i + 1].time - end_times[i] for i in range(len(order) - 1)]
        assert len(ends) == len(turn_ends)
    assert 1.2 < np.mean(durations) < 3.0
    assert -0.1 < np.median(gaps) < 0.45
    assert min(gaps) >= -0.5


# --- events against audio and motion ---------------------------------------------------------

def _window_peak(x: np.ndarray, f: int, half: int = 3) -> int:
    lo = max(0, f - half)
    return lo + int(np.argmax(x[lo:f + half + 1]))


@needs_espeak
def test_speech_onsets_meet_an_energy_rise_in_that_channel(corpus):
    n = 0
    for d, _, events in _clips(corpus):
        y, sr = load_audio(d / "audio.wav", channel="all")
        energy = [extract_features(y[p], sr).energy[:, 0] for p in (0, 1)]
        for e in events:
            if e.kind != "speech_onset":
                continue
            E, f = energy[e.person], int(round(e.time * FPS))
            rise = max(E[min(k, E.size - 1)] - E[max(k - 2, 0)] for k in range(f - 2, f + 3))
            assert rise > 1.0, f"{d.name}: no energy rise at speech onset {e}"
            n += 1
    assert n > 10


@needs_espeak
def test_nods_strokes_and_smiles_show_in_the_motion(corpus):
    checked = {"nod": [0, 0], "gesture_stroke": [0, 0], "smile": [0, 0]}
    for _, motion, events in _clips(corpus):
        pitch = [head_angles(motion.poses[p])[:, 0] for p in (0, 1)]
        pos = [joint_positions(motion.poses[p]) for p in (0, 1)]
        smile_k = next(iter(L.EXPRESSION_CUES["smile"]))
        for e in events:
            f, p = int(round(e.time * FPS)), e.person
            if e.kind == "nod":
                ok = abs(_window_peak(pitch[p], f) - f) <= 2
            elif e.kind == "gesture_stroke":
                side = e.rule.rsplit("_", 1)[1]
                wrist = pos[p][:, L.joint_index(("right" if side == "both" else side) + "_wrist")]
                speed = np.linalg.norm(np.gradient(wrist, axis=0), axis=1) * FPS
                ok = abs(_window_peak(speed, f) - f) <= 2
            elif e.kind == "smile":
                s = motion.expressions[p][:, smile_k]
                ok = s[min(f + 9, s.size - 1)] > s[f] + 0.1
            else:
                continue
            checked[e.kind][0] += ok
            checked[e.kind][1] += 1
    for kind, (good, total) in checked.items():
        assert total > 0, f"no {kind} events"
        assert good >= 0.95 * total, f"{kind}: only {good} of {total} line up with the motion"


@needs_espeak
def test_fingers_curl_together_as_real_hands_do(corpus):
    """Neighbouring fingers' first-knuckle curls correlate (BEAT2: 0.65-0.88), index and
    pinky much less (0.2-0.26): a hand is a few synergies, not four free fingers."""
    def curl(poses, finger):
        return poses[:, L.pose_columns([L.joint_index(f"right_{finger}1")])][:, 2]

    poses = np.concatenate([m.poses[p] for _, m, _ in _clips(corpus) for p in (0, 1)])
    c = np.corrcoef(np.stack([curl(poses, f) for f in ("index", "middle", "ring", "pinky")]))
    assert min(c[0, 1], c[1, 2], c[2, 3]) > 0.5, c
    assert c[0, 3] < min(c[0, 1], c[1, 2], c[2, 3]), c


@needs_espeak
def test_the_wrist_turns_with_the_forearm_as_real_arms_do(corpus):
    """The wrist's x rotation (the forearm's turn) follows the elbow's, as on BEAT2 (wrist x
    1.03-1.13x the elbow's, correlation 0.85): drawn on its own, the body tokenizer could not
    keep the wrists (docs/decisions.md 15)."""
    poses = np.concatenate([m.poses[p] for _, m, _ in _clips(corpus) for p in (0, 1)])
    for side in ("left", "right"):
        elbow = poses[:, L.pose_columns([L.joint_index(f"{side}_elbow")])][:, 0]
        wrist = poses[:, L.pose_columns([L.joint_index(f"{side}_wrist")])][:, 0]
        assert np.corrcoef(elbow, wrist)[0, 1] > 0.7, side
        assert 0.8 < wrist.std() / elbow.std() < 1.5, side


@needs_espeak
def _holds_floor(events, person: int, t: float) -> bool:
    starts = [e.time for e in events if e.kind == "turn_start" and e.person == person]
    ends = [e.time for e in events if e.kind == "turn_end" and e.person == person]
    return any(a <= t <= b for a, b in zip(sorted(starts), sorted(ends), strict=True))


@needs_espeak
def test_listener_nods_and_backchannels_the_speaker_cues(corpus):
    n_bc = 0
    for _, _, events in _clips(corpus):
        for e in events:
            listener_rule = e.kind == "backchannel" or e.rule in ("phrase_end_nod", "backchannel_nod")
            if not listener_rule:
                continue
            assert e.role == "listener" and not _holds_floor(events, e.person, e.time), e
            if e.kind == "backchannel":
                n_bc += 1
                cue = [x for x in events if x.kind == "low_pitch_region" and x.person != e.person
                       and abs(e.time - x.time - 0.7) < 1e-3]
                assert cue and float(cue[0].value) >= 0.11
        for e in events:
            if e.rule == "pitch_accent_nod" or e.kind == "gesture_stroke":
                assert e.role == "speaker" and _holds_floor(events, e.person, e.time), e
    assert n_bc >= 1


@needs_espeak
def test_words_are_where_that_person_speaks(corpus):
    for d, motion, _ in _clips(corpus):
        words = json.loads((d / "words.json").read_text())
        assert words["names"] == list(motion.names)
        y, sr = load_audio(d / "audio.wav", channel="all")
        for p in (0, 1):
            inside = np.zeros(y.shape[1], bool)
            for w in words["words"][p]:
                inside[int((w["start"] - 0.002) * sr):int((w["end"] + 0.002) * sr)] = True
            assert inside.any()
            assert np.abs(y[p][~inside]).max() < 1e-3  # the channel is silent outside its words


def test_rest_pose_looks_at_the_partner_with_arms_down():
    pose = gaze_rest_pose()
    rot = global_rotations(pose[None])[0]
    assert np.allclose(rot[L.joint_index("head")][:, 2], [0, 0, 1], atol=1e-6)
    pos = joint_positions(pose[None])[0]
    for side in ("left", "right"):
        assert pos[L.joint_index(f"{side}_wrist"), 1] < pos[L.joint_index(f"{side}_shoulder"), 1] - 0.3


# --- loader ----------------------------------------------------------------------------------

@needs_espeak
def test_loader_skips_each_bad_clip_with_one_warning_and_a_count(corpus, tmp_path):
    good = corpus / "clip_00000"
    root = tmp_path / "bad"
    for name in ("a_good", "b_missing", "c_silent", "d_mono", "e_short"):
        shutil.copytree(good, root / name)
    (root / "b_missing" / "audio.wav").unlink()
    y, sr = sf.read(good / "audio.wav")
    sf.write(root / "c_silent" / "audio.wav", np.zeros_like(y), sr, subtype="PCM_16")
    sf.write(root / "d_mono" / "audio.wav", y[:, 0], sr, subtype="PCM_16")
    sf.write(root / "e_short" / "audio.wav", y[: len(y) - sr], sr, subtype="PCM_16")
    report = LoadReport()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clips = list(iter_clips(root, report=report))
    assert [c.name for c in clips] == ["a_good"]
    skipped = [str(w.message) for w in caught if w.category is SkippedClip]
    assert len(skipped) == 4 and all("\n" not in m for m in skipped)
    for name, why in (("b_missing", "missing audio.wav"), ("c_silent", "silent"),
                      ("d_mono", "mono"), ("e_short", "differ by")):
        assert sum(name in m and why in m for m in skipped) == 1, (name, skipped)
    summary = [str(w.message) for w in caught if w.category is CorpusSkipSummary]
    assert summary == [f"{root}: skipped 4 of 5 clip(s); used 1"]
    assert (report.used, report.skipped) == (1, 4)
    clip = clips[0]
    assert clip.audio.shape == (2, 12 * 16000) and clip.motion.n_people == 2 and clip.has_listener
    assert len(clip.words) == 2 and clip.events


def test_missing_corpus_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError):
        list(iter_clips(tmp_path / "nope"))


@pytest.mark.beat2
def test_beat2_loads_as_speaker_only(beat2_npz):
    clips = list(iter_beat2(beat2_npz.parent))
    assert len(clips) == 1
    c = clips[0]
    assert c.roles == ("speaker",) and not c.has_listener and c.motion.speaking.all()
    assert abs(c.audio.shape[1] / c.sr - c.motion.duration) < 1 / 30


@pytest.mark.beat2
def test_calibration_figures_are_the_ones_measured_on_beat2(beat2_npz):
    from dyadbot.corpus.calibration import BEAT2, measure_motion

    got = measure_motion(np.load(beat2_npz)["poses"], 30.0).to_dict()
    for key, want in BEAT2.to_dict().items():
        assert np.allclose(got[key], want, rtol=0.02, atol=0.006), key


# --- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("args", [
    ["--hours", "-1"], ["--hours", "0"], ["--hours", "abc"], ["--hours", "nan"],
    ["--hours", "0.01", "--jobs", "0"], ["--hours", "0.01", "--clip-seconds", "1"],
    ["--hours", "0.01", "--seed", "-3"],
])
def test_bad_cli_input_is_one_line_and_exit_2(args, tmp_path, capsys):
    rc = main(["corpus", "synth", "-o", str(tmp_path / "out"), "-q", *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("error:")
    assert not (tmp_path / "out").exists()


@needs_espeak
def test_unwritable_output_is_one_line_and_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        rc = main(["corpus", "synth", "--hours", "0.001", "-o", str(out), "-q"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and str(blocker) in err


def test_missing_espeak_is_a_clear_input_error(tmp_path, monkeypatch, capsys):
    import dyadbot.corpus.speech as speech

    monkeypatch.setattr(speech.shutil, "which", lambda name: None)
    with pytest.raises(InputError, match="install"):
        synth_corpus(CorpusSpec(tmp_path / "x", 0.001, 0), progress=False)
    rc = main(["corpus", "synth", "--hours", "0.001", "-o", str(tmp_path / "y"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "espeak-ng" in err and len(err.strip().splitlines()) == 1


@needs_espeak
def test_emotion_changes_the_voice():
    """happy: higher, wider pitch and faster; sad: lower, flatter and slower (same words, same person)."""
    import itertools

    from dyadbot.audio.pitch import pitch_features
    from dyadbot.corpus import make_identities
    from dyadbot.corpus.speech import SR, speak_words
    from dyadbot.corpus.text import word_stream

    who = make_identities(0)[0]
    tokens = list(itertools.islice(word_stream(np.random.default_rng(1)), 10))
    got = {}
    for emotion in ("sad", "neutral", "happy"):
        s = speak_words(tokens, who, emotion, 1.0, False, np.random.default_rng(2))
        pf = pitch_features(s.samples, SR, np.arange(int(s.duration * FPS)) / FPS)
        st = 12 / np.log(2) * pf.log_f0[pf.voiced[:, 0] > 0, 0]
        got[emotion] = (np.median(st), np.subtract(*np.percentile(st, [90, 10])), len(tokens) / s.duration)
    (sad_f0, sad_range, sad_rate), (f0, _, rate), (happy_f0, happy_range, happy_rate) = (
        got["sad"], got["neutral"], got["happy"])
    assert sad_f0 < f0 < happy_f0
    assert sad_range < happy_range
    assert sad_rate < rate < happy_rate
