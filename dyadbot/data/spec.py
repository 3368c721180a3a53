"""What a conversion run is asked to do: the output folder, the workers and the clip rules.

One frozen dataclass for every dataset; `check_spec` refuses unusable settings with one line
before any work starts. Defaults (docs/data.md, "Gaps and clip lengths"): bridge validity gaps
up to 0.5 s, keep pieces of at least 10 s (the `paper` preset's context), cut clips of at most
60 s (the trainer holds every clip in memory and caches features per clip).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from dyadbot.errors import InputError

FPS = 30.0  # every clip is written at the trainer's frame rate
SR = 16000  # audio.wav sample rate, as the corpus writes it


@dataclass(frozen=True)
class ConvertSpec:
    """Settings shared by every dataset converter."""

    sources: tuple[Path, ...]
    out: Path
    jobs: int = 1
    min_seconds: float = 10.0  # shorter valid pieces are dropped
    max_gap_seconds: float = 0.5  # invalid runs up to this long are bridged by slerp
    max_clip_seconds: float = 60.0  # longer pieces are split into near-equal clips
    centre_head: bool = True  # Seamless: remove each person's mean neck and head rotation
    smplx_model: Path | None = None  # BEAT2: SMPL-X model file to make hands absolute
    progress: bool = False

    @property
    def min_frames(self) -> int:
        return int(math.ceil(self.min_seconds * FPS - 1e-9))

    @property
    def max_gap_frames(self) -> int:
        return int(math.floor(self.max_gap_seconds * FPS + 1e-9))

    @property
    def max_clip_frames(self) -> int:
        return int(math.floor(self.max_clip_seconds * FPS + 1e-9))

    def rules(self) -> dict:
        """The settings that decide what is written (info JSON; a resumed run must keep them)."""
        return {"fps": FPS, "sample_rate": SR, "min_seconds": float(self.min_seconds),
                "max_gap_seconds": float(self.max_gap_seconds),
                "max_clip_seconds": float(self.max_clip_seconds), "centre_head": self.centre_head,
                "smplx_model": str(self.smplx_model) if self.smplx_model else None}


def check_spec(spec: ConvertSpec) -> None:
    """Raise InputError (one line) for settings that cannot work."""
    if not spec.sources:
        raise InputError("give at least one source folder or file")
    for src in spec.sources:
        if not src.exists():
            raise InputError(f"{src}: no such file or folder; check the source path")
    if not 1 <= spec.jobs <= 256:
        raise InputError(f"--jobs {spec.jobs}: use 1 to 256 processes")
    if not (math.isfinite(spec.min_seconds) and 1.0 <= spec.min_seconds <= 600.0):
        raise InputError(f"--min-seconds {spec.min_seconds:g}: use 1 to 600 seconds")
    if not (math.isfinite(spec.max_gap_seconds) and 0.0 <= spec.max_gap_seconds <= 5.0):
        raise InputError(f"--max-gap {spec.max_gap_seconds:g}: use 0 to 5 seconds")
    if not (math.isfinite(spec.max_clip_seconds) and spec.max_clip_seconds <= 3600.0):
        raise InputError(f"--max-clip-seconds {spec.max_clip_seconds:g}: use at most 3600 seconds")
    if spec.max_clip_seconds < 2 * spec.min_seconds:
        raise InputError(f"--max-clip-seconds {spec.max_clip_seconds:g} must be at least twice "
                         f"--min-seconds ({spec.min_seconds:g}) so that split clips stay long enough")
    if spec.smplx_model is not None and not spec.smplx_model.is_file():
        raise InputError(f"--smplx-model {spec.smplx_model}: file not found; give a SMPL-X model .npz")
