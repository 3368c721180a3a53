"""`dyadbot data beat2`: BEAT2 recordings become speaker-only clips (one person, marked so),
with speaking flags from the TextGrid words, that the training reader loads.

The files are made here in BEAT2's layouts (flat `<id>.npz/.wav/.TextGrid` and the release's
`smplxflame_30/`, `wave16k/`, `textgrid/`); one test uses the real clip in ../shared/data and
says so (skipped when it is absent).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from beat2_data import BEAT2_DIR, BEAT2_NPZ
from data_fixtures import Participant, beat2_arrays, write_beat2

from dyadbot import smplx_layout as L
from dyadbot.cli.main import main
from dyadbot.corpus.dataset import LoadReport, iter_clips
from dyadbot.data import ConvertSpec, convert_beat2

WORDS = [("so", 0.5, 0.9), ("today", 1.0, 1.6), ("we", 1.7, 1.9), ("talk", 3.0, 3.5), ("now", 3.6, 4.0)]


def convert(src, out, **kw):
    spec = ConvertSpec((Path(src),), Path(out), **{"min_seconds": 2.0, "max_clip_seconds": 60.0, **kw})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary, info = convert_beat2(spec)
    return summary, info, [str(w.message) for w in caught]


def clips(out: Path) -> list:
    report = LoadReport()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        found = list(iter_clips(out, report=report))
    assert report.skipped == 0, report.reasons
    return found


def test_a_conversation_recording_is_a_speaker_only_clip_with_speaking_from_the_textgrid(tmp_path):
    write_beat2(tmp_path / "src", "2_scott_1_1_1", 150, WORDS)
    summary, info, notes = convert(tmp_path / "src", tmp_path / "out")
    assert notes == [] and summary.units[0].written == 1
    [clip] = clips(tmp_path / "out")
    assert clip.motion.n_people == 1 and clip.audio.shape == (1, 80000) and not clip.has_listener
    meta = json.loads((clip.folder / "clip.json").read_text())
    assert meta["roles"] == ["speaker"] and meta["speaker_only"] is True
    assert meta["streams"]["face"] is True and "mean hand" in meta["hands"]
    assert clip.motion.source.endswith("speaker-only 0.000-5.000 s")
    # words merged over pauses < 0.5 s: 0.5-1.9 and 3.0-4.0 s speak, the rest listens
    t = np.arange(150) / 30
    want = ((t >= 0.5) & (t < 1.9)) | ((t >= 3.0) & (t < 4.0))
    assert np.array_equal(clip.motion.speaking[0], want)
    assert [w.text for w in clip.words[0]] == [w for w, _, _ in WORDS]
    # the motion is BEAT2's own, untouched
    arr = beat2_arrays(150)
    np.testing.assert_allclose(clip.motion.poses[0], arr["poses"], atol=1e-6)
    np.testing.assert_allclose(clip.motion.expressions[0], arr["expressions"], atol=1e-6)
    data = json.loads(info.read_text())
    assert "speaker-only" in data["decisions"]["roles"] and "--smplx-model" in data["decisions"]["hands"]


def test_the_release_layout_is_read_and_long_recordings_are_split(tmp_path):
    release = tmp_path / "BEAT2" / "beat_english_v2.0.0"
    write_beat2(release, "2_scott_0_1_1", 400, [("a", 1.0, 12.0)], release=True)
    write_beat2(release, "2_scott_0_2_2", 200, None, release=True)  # monologue, no TextGrid
    summary, _, notes = convert(tmp_path / "BEAT2", tmp_path / "out", max_clip_seconds=6.0)
    assert notes == []
    got = {c.name: c for c in clips(tmp_path / "out")}
    assert sorted(got) == ["beat2-2_scott_0_1_1-000", "beat2-2_scott_0_1_1-001", "beat2-2_scott_0_1_1-002",
                           "beat2-2_scott_0_2_2-000", "beat2-2_scott_0_2_2-001"]
    assert got["beat2-2_scott_0_2_2-000"].motion.speaking.all()  # a monologue speaks throughout
    assert sum(c.motion.n_frames for n, c in got.items() if "0_1_1" in n) == 400


def test_smplx_model_makes_hands_absolute(tmp_path):
    write_beat2(tmp_path / "src", "2_scott_0_1_1", 90, WORDS)
    rng = np.random.default_rng(3)
    model = tmp_path / "SMPLX_NEUTRAL.npz"
    means = {"hands_meanl": rng.normal(0, 0.1, 45), "hands_meanr": rng.normal(0, 0.1, 45)}
    np.savez(model, hands_componentsl=np.eye(45), hands_componentsr=np.eye(45), **means)
    convert(tmp_path / "src", tmp_path / "out", smplx_model=model)
    [clip] = clips(tmp_path / "out")
    stored = beat2_arrays(90)["poses"]
    for joints, mean in ((L.LEFT_HAND, means["hands_meanl"]), (L.RIGHT_HAND, means["hands_meanr"])):
        cols = L.pose_columns(joints)
        np.testing.assert_allclose(clip.motion.poses[0][:, cols], stored[:, cols] + mean, atol=1e-6)
    body = L.pose_columns(L.BODY)
    np.testing.assert_allclose(clip.motion.poses[0][:, body], stored[:, body], atol=1e-6)
    assert json.loads((clip.folder / "clip.json").read_text())["hands"] == "absolute"


def test_bad_recordings_are_one_line_each_and_the_run_goes_on(tmp_path, capsys):
    src = write_beat2(tmp_path / "src", "2_scott_0_1_1", 90, WORDS)
    write_beat2(src, "2_scott_1_3_3", 90, None)  # a conversation without TextGrid
    write_beat2(src, "2_scott_0_4_4", 90, WORDS, audio_extra=2.5)  # audio 2.5 s longer
    np.savez(src / "2_scott_0_5_5.npz", **beat2_arrays(90))  # no wav
    (src / "2_scott_0_6_6.npz").write_bytes(b"PK\x03\x04garbage")
    (src / "2_scott_0_6_6.wav").write_bytes((src / "2_scott_0_1_1.wav").read_bytes())
    seamless = Participant("V00_S0001_I00000001_P0001", 90).arrays()
    seamless.pop("movement:frame_latent")
    np.savez(src / "V00_S0001_I00000001_P0001.npz", **seamless)  # a file of another dataset
    rc = main(["data", "beat2", str(src), "-o", str(tmp_path / "out"), "-q", "--min-seconds", "2"])
    captured = capsys.readouterr()
    notes = captured.err.strip().splitlines()
    assert rc == 0 and "Traceback" not in captured.err and len(notes) == 5, notes
    text = "\n".join(notes)
    assert "2_scott_1_3_3.npz: no TextGrid" in text
    assert "differ by more than 1 s" in text
    assert "no 2_scott_0_5_5.wav beside it" in text
    assert "2_scott_0_6_6.npz: not a readable .npz" in text
    assert "V00_S0001_I00000001_P0001.npz: not a BEAT2 motion file" in text
    assert [c.name for c in clips(tmp_path / "out")] == ["beat2-2_scott_0_1_1-000"]
    assert "1 written now" in captured.out and "not a file of this dataset" in captured.out


def test_nothing_usable_is_exit_2(tmp_path, capsys):
    write_beat2(tmp_path / "src", "2_scott_1_3_3", 90, None)
    rc = main(["data", "beat2", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err[-1].startswith("error: beat2: nothing usable") and len(err) == 2


def test_a_rerun_writes_nothing_new(tmp_path):
    write_beat2(tmp_path / "src", "2_scott_0_1_1", 90, WORDS)
    convert(tmp_path / "src", tmp_path / "out")
    folder = tmp_path / "out" / "beat2-2_scott_0_1_1-000"
    stamp = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    summary, info, _ = convert(tmp_path / "src", tmp_path / "out")
    assert summary.units[0].done_before and summary.units[0].written == 0 and info is not None
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == stamp


@pytest.mark.beat2
def test_the_real_beat2_clip_converts(beat2_npz, tmp_path):
    """Uses the real BEAT2 clip in ../shared/data (2_scott_0_1_1: a monologue, no TextGrid there)."""
    summary, info, notes = convert(BEAT2_DIR, tmp_path / "out")
    assert notes == [] and BEAT2_NPZ.stem == summary.units[0].key
    found = clips(tmp_path / "out")
    assert [c.motion.n_frames for c in found] == [953, 953]  # 1906 frames, split at a minute
    assert all(c.motion.speaking.all() for c in found)
