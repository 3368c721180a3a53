"""`dyadbot demo`: the README's first command, on the bundled conversation and shipped model."""

from __future__ import annotations

import subprocess

import imageio_ffmpeg
import numpy as np
import soundfile as sf

from dyadbot.cli.generate_commands import EXAMPLE
from dyadbot.cli.main import main
from dyadbot.motion import DyadMotion


def _streams(video) -> str:
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(video)],
                           capture_output=True, text=True)
    return probe.stderr


def test_bundled_conversation_is_a_stereo_dialogue():
    info = sf.info(EXAMPLE / "conversation.wav")
    assert info.channels == 2 and 20 <= info.duration <= 30
    for who in "ab":
        assert (EXAMPLE / f"conversation_{who}.json").is_file()


def test_demo_generates_checks_and_renders_with_sound(tmp_path, capsys):
    """The whole bundled conversation, generated, checked and rendered. The robots are
    filmed by the side camera alone (`--view side`: one render a frame instead of three;
    the default view's layout is checked in test_scene_views), which halves the render."""
    out = tmp_path / "demo"
    code = main(["demo", "-o", str(out), "--size", "128x72", "--view", "side", "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    for name in ("demo.mp4", "demo_joints.png", "demo_motion.npz", "demo_trajectory.npz",
                 "demo_check.json"):
        assert (out / name).is_file(), name
    assert "PASS" in text
    changes = int(text.split("turns: ")[1].split()[0])
    assert changes >= 2, text
    motion = DyadMotion.load(out / "demo_motion.npz")
    assert motion.n_people == 2 and abs(motion.duration - 25.0) < 0.1
    # both people move, and each speaks for part of the conversation
    assert all(np.ptp(motion.poses[p], axis=0).max() > 0.1 for p in range(2))
    assert all(0.2 < motion.speaking[p].mean() < 0.7 for p in range(2))
    streams = _streams(out / "demo.mp4")
    assert "Video:" in streams and "Audio:" in streams


def test_scripted_demo_needs_no_model(tmp_path, capsys):
    code = main(["demo", "--scripted", "--duration", "2", "-o", str(tmp_path / "s"),
                 "--size", "128x72", "--quiet"])
    assert code == 0 and "scripted exchange" in capsys.readouterr().out


def test_demo_refuses_a_file_as_its_folder(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["demo", "-o", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and err.count("\n") == 1
