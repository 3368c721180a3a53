"""Inputs for the viewer tests, made with the project's own commands (small and fast)."""

from __future__ import annotations

from pathlib import Path

import soundfile as sf

from dyadbot.cli.generate_commands import EXAMPLE
from dyadbot.cli.main import main

RUN_SECONDS = 3.0


def make_run_folder(folder: Path, seconds: float = RUN_SECONDS) -> Path:
    """What `dyadbot run` writes for the first `seconds` of the bundled conversation: the
    stereo sound it was given, the generated motion and the robots' trajectory."""
    folder.mkdir(parents=True, exist_ok=True)
    audio, sr = sf.read(EXAMPLE / "conversation.wav")
    sf.write(folder / "conversation.wav", audio[: int(seconds * sr)], sr)
    code = main(["run", str(folder / "conversation.wav"), "-o", str(folder / "run_motion.npz"),
                 "--trajectory", str(folder / "run_trajectory.npz"), "--quiet"])
    assert code == 0, "dyadbot run failed"
    return folder
