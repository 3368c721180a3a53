"""`dyadbot data hoco`: HoCo-style two-person folders (the layout the corpus loader calls
HoCo-like, or one motion and one wav per person) become clips of the training layout."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import soundfile as sf
from data_fixtures import beat2_arrays

from dyadbot.cli.main import main
from dyadbot.corpus.dataset import LoadReport, iter_clips
from dyadbot.corpus.events import Event, write_events
from dyadbot.data import ConvertSpec, convert_hoco
from dyadbot.motion import DyadMotion


def tone(seconds: float, hz: float, sr: int) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    return (0.2 * np.sin(2 * np.pi * hz * t)).astype(np.float32)


def joint_folder(folder: Path, frames: int) -> DyadMotion:
    folder.mkdir(parents=True)
    rng = np.random.default_rng(1)
    speaking = np.zeros((2, frames), bool)
    speaking[0, : frames // 2] = True
    speaking[1, frames // 2 :] = True
    m = DyadMotion(30.0, rng.normal(0, 0.1, (2, frames, 165)), np.zeros((2, frames, 100)),
                   np.zeros((2, frames, 3)), np.zeros((2, 10)), speaking, ("ann", "bob"), "own capture")
    m.save(folder / "motion.npz")
    sr = 44100
    sf.write(folder / "audio.wav", np.stack([tone(frames / 30, 200, sr), tone(frames / 30, 300, sr)], 1), sr)
    words = {"names": ["ann", "bob"], "words": [[{"word": "hello", "start": 1.0, "end": 1.5}],
                                                [{"word": "hi", "start": 50.0, "end": 50.4}]]}
    (folder / "words.json").write_text(json.dumps(words))
    write_events(folder / "events.csv", [Event(2.0, 1, "listener", "nod", "0.1", "neutral", "annotated"),
                                         Event(70.0, 0, "listener", "nod", "0.1", "neutral", "annotated")])
    with open(folder / "events.csv", "a") as f:
        f.write("3.0,1,listener,laugh,1,neutral,annotated\n")  # a kind the corpus does not know
    return m


def convert(src, out, **kw):
    spec = ConvertSpec((Path(src),), Path(out), **{"min_seconds": 2.0, **kw})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary, info = convert_hoco(spec)
    return summary, info, [str(w.message) for w in caught]


def clips(out: Path) -> list:
    report = LoadReport()
    found = list(iter_clips(out, report=report))
    assert report.skipped == 0, report.reasons
    return found


def test_a_joint_folder_is_resampled_split_and_keeps_its_flags_words_and_events(tmp_path):
    m = joint_folder(tmp_path / "src" / "talk1", 2700)  # 90 s
    summary, info, notes = convert(tmp_path / "src", tmp_path / "out")
    assert notes == [] and summary.units[0].figures == {"events_left_out": 1}
    a, b = clips(tmp_path / "out")
    assert (a.name, b.name) == ("hoco-talk1-000", "hoco-talk1-001")
    assert a.motion.n_frames + b.motion.n_frames == 2700 and a.sr == 16000 and a.audio.shape[0] == 2
    start = json.loads((b.folder / "clip.json").read_text())["start_frame"]
    assert np.array_equal(b.motion.speaking, m.speaking[:, start:])
    assert [w.text for w in a.words[0]] == ["hello"] and [w.start for w in b.words[1]] == [round(50.0 - start / 30, 4)]
    assert [(e.kind, e.time) for e in a.events] == [("nod", 2.0)]
    assert [(e.kind, round(e.time, 3)) for e in b.events] == [("nod", round(70.0 - start / 30, 3))]
    assert json.loads(info.read_text())["folder"]["clips"] == 2


def test_per_person_files_are_joined_and_speaking_comes_from_the_words(tmp_path):
    folder = tmp_path / "src" / "talk2"
    folder.mkdir(parents=True)
    np.savez(folder / "person0.npz", **beat2_arrays(300))  # BEAT2-style SMPL-X, 100 expressions
    amass = {"poses": np.zeros((301, 156)), "trans": np.zeros((301, 3)), "betas": np.zeros(16),
             "mocap_framerate": np.array(30.0)}
    np.savez(folder / "person1.npz", **amass)  # AMASS SMPL-H, no expressions, one frame longer
    sf.write(folder / "person0.wav", tone(10, 200, 16000), 16000)
    sf.write(folder / "person1.wav", tone(10, 300, 22050), 22050)
    (folder / "person0.json").write_text(json.dumps([{"word": "well", "start": 1.0, "end": 1.4},
                                                     {"word": "then", "start": 1.6, "end": 2.5}]))
    (folder / "person1.json").write_text(json.dumps([{"word": "yeah", "start": 1.5, "end": 1.8},
                                                     {"word": "so", "start": 4.0, "end": 5.5}]))
    _, _, notes = convert(tmp_path / "src", tmp_path / "out")
    [clip] = clips(tmp_path / "out")
    assert clip.motion.n_frames == 300 and clip.motion.expressions.shape == (2, 300, 100)
    t = np.arange(300) / 30
    assert np.array_equal(clip.motion.speaking[0], (t >= 1.0) & (t < 2.5))
    assert np.array_equal(clip.motion.speaking[1], (t >= 4.0) & (t < 5.5))  # "yeah" is a backchannel


def test_bad_folders_are_one_line_each(tmp_path, capsys):
    joint_folder(tmp_path / "src" / "good", 300)
    (tmp_path / "src" / "empty").mkdir()
    mono = tmp_path / "src" / "mono"
    joint_folder(mono, 300)
    sf.write(mono / "audio.wav", tone(10, 200, 16000), 16000)
    rc = main(["data", "hoco", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "-q", "--min-seconds", "2"])
    captured = capsys.readouterr()
    notes = captured.err.strip().splitlines()
    assert rc == 0 and len(notes) == 2 and "Traceback" not in captured.err, notes
    assert "empty: needs person0" in notes[0] and "mono; it needs one channel per person" in notes[1]
    assert [c.name for c in clips(tmp_path / "out")] == ["hoco-good-000"]
