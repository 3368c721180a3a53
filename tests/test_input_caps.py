"""Size and rate bombs are refused from what the file declares, before any large allocation.

Each bomb is a few hundred bytes to a few kilobytes that declares gigabytes (an npy header, a
zip directory entry, a pickled tensor, a torch storage) or a frame rate that turns a few
frames into hours. The memory test loads every bomb in one fresh interpreter and measures
its peak RSS with `resource.getrusage`; no wall-clock times are asserted.
"""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import bad_inputs as b
import numpy as np
import pytest

from dyadbot import limits
from dyadbot.audio import load_audio
from dyadbot.audio.errors import AudioError, AudioNote
from dyadbot.errors import InputError, MotionFormatError, TrajectoryFormatError
from dyadbot.importers import load_motion
from dyadbot.motion import DyadMotion
from dyadbot.trajectory import Trajectory

RSS_GROWTH_LIMIT_KB = 500 * 1024


_PROBE = r"""
import json, resource, sys
from dyadbot.audio import load_audio
from dyadbot.errors import InputError
from dyadbot.importers import load_motion
from dyadbot.trajectory import Trajectory
import dyadbot.importers.safe_pickle, scipy.spatial.transform  # warm imports before the baseline
load = {"motion": load_motion, "trajectory": Trajectory.load, "audio": load_audio}
peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
base, out = peak(), {}
for name, (path, kind) in json.loads(sys.argv[1]).items():
    before = peak()
    try:
        load[kind](path)
        msg = None
    except InputError as e:
        msg = str(e)
    out[name] = {"error": msg, "growth_kb": peak() - before}
out["_total_growth_kb"] = peak() - base
print(json.dumps(out))
"""


def test_bombs_are_refused_without_large_memory(tmp_path):
    cases = b.bombs(tmp_path)
    arg = json.dumps({name: (str(path), kind) for name, (path, kind, _) in cases.items()})
    r = subprocess.run([sys.executable, "-c", _PROBE, arg], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout.strip().splitlines()[-1])
    for name, (path, _, text) in cases.items():
        got = result[name]
        assert got["error"] and text in got["error"] and "\n" not in got["error"], (name, got)
        assert str(path) in got["error"], (name, got["error"])
        assert got["growth_kb"] < RSS_GROWTH_LIMIT_KB, (name, got["growth_kb"])
    assert result["_total_growth_kb"] < RSS_GROWTH_LIMIT_KB
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p, _, _ in cases.values())


def test_bombs_are_refused_in_process(tmp_path):
    load = {"motion": load_motion, "trajectory": Trajectory.load, "audio": load_audio}
    for name, (path, kind, text) in b.bombs(tmp_path).items():
        with pytest.raises(InputError, match=text) as e:
            load[kind](path)
        assert "\n" not in str(e.value), name


def test_a_given_fps_is_checked_too(tmp_path):
    show = tmp_path / "clip.pkl"
    import pickle

    show.write_bytes(pickle.dumps({"global_orient": np.zeros((10, 3)), "body_pose_axis": np.zeros((10, 63))}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for fps in (0.001, 1e9, float("nan")):
            with pytest.raises(MotionFormatError, match="outside 1..1000 fps"):
                load_motion(show, fps=fps)
        assert load_motion(show, fps=25).fps == 25
        # a wrong stored rate can be corrected with fps=
        assert load_motion(b.save_arrays(tmp_path / "slow.npz", b.beat2_arrays(fps=0.001)), fps=30).fps == 30


def test_constructors_refuse_rates_outside_the_range():
    with pytest.raises(TrajectoryFormatError, match="outside"):
        Trajectory(0.001, ())
    m = DyadMotion.single(30, np.zeros((5, 165)))
    with pytest.raises(MotionFormatError, match="outside"):
        DyadMotion(1e9, m.poses, m.expressions, m.trans, m.betas, m.speaking, m.names)


def test_caps_are_overridable_by_environment(tmp_path, monkeypatch):
    motion = b.save_arrays(tmp_path / "m.npz", b.beat2_arrays(T=60))
    assert load_motion(motion).n_frames == 60
    monkeypatch.setenv("DYADBOT_MAX_FRAMES", "50")
    with pytest.raises(MotionFormatError, match="DYADBOT_MAX_FRAMES"):
        load_motion(motion)
    monkeypatch.setenv("DYADBOT_MAX_FRAMES", "lots")
    with pytest.raises(InputError, match="not a positive number"):
        load_motion(motion)
    monkeypatch.delenv("DYADBOT_MAX_FRAMES")
    monkeypatch.setenv("DYADBOT_MAX_ARRAY_BYTES", "1000")
    with pytest.raises(MotionFormatError, match="DYADBOT_MAX_ARRAY_BYTES"):
        load_motion(motion)
    monkeypatch.setenv("DYADBOT_MAX_FPS", "20")
    monkeypatch.delenv("DYADBOT_MAX_ARRAY_BYTES")
    with pytest.raises(MotionFormatError, match="outside 1..20 fps"):
        load_motion(motion)


def test_every_cap_is_named_and_documented():
    doc = (Path(__file__).parents[1] / "docs" / "motion-formats.md").read_text()
    for name in limits.DEFAULTS:
        assert getattr(limits, name) == limits.DEFAULTS[name]
        assert f"DYADBOT_{name}" in doc, name


def test_a_truncated_wav_is_loaded_with_a_note(tmp_path):
    path = b.truncate(b.wav(tmp_path / "cut.wav", seconds=2.0), keep=0.5)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        y, sr = load_audio(path)
    notes = [str(w.message) for w in seen if issubclass(w.category, AudioNote)]
    assert len(notes) == 1 and str(path) in notes[0] and "cut short" in notes[0] and "\n" not in notes[0]
    assert "about 1.0" in notes[0]  # 1 s of the 2 s are missing
    assert 0.9 < len(y) / sr < 1.1
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        load_audio(b.wav(tmp_path / "whole.wav"))
    assert not [w for w in seen if issubclass(w.category, AudioNote)]


def test_audio_too_long_is_refused_from_its_header(tmp_path, monkeypatch):
    path = b.wav(tmp_path / "a.wav", seconds=2.0)
    monkeypatch.setenv("DYADBOT_MAX_DURATION_S", "1")
    with pytest.raises(AudioError, match="more than the cap of 1 s"):
        load_audio(path)
