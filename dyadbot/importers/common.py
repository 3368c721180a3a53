"""Checks shared by the importers: every bad input becomes one actionable MotionFormatError.

Importers tell the user about things they filled in or chose (hands left at rest, a second
clip ignored, an fps override) with `note`, which issues an `ImportNote` warning. The CLI
can print these as one-liners; library users can filter or record them with `warnings`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dyadbot import limits
from dyadbot.arrays import require_finite
from dyadbot.errors import MotionFormatError

DEFAULT_FPS = 30.0  # SHOW and TalkSHOW are 30 fps video fits and store no frame rate


class ImportNote(UserWarning):
    """Something an importer filled in or decided for the user; the motion is still usable."""


def note(message: str) -> None:
    """Tell the user about a choice the importer made (an `ImportNote` warning)."""
    warnings.warn(message, ImportNote, stacklevel=3)


def require_file(path: str | Path) -> Path:
    """The path as a Path, if it names a non-empty file."""
    p = Path(path)
    if p.is_dir():
        raise MotionFormatError(f"{p}: is a folder, not a file; give the path of a motion file")
    if not p.is_file():
        raise MotionFormatError(f"{p}: file not found; check the path")
    size = p.stat().st_size
    if size == 0:
        raise MotionFormatError(f"{p}: file is empty; re-export it")
    limits.check_total_bytes(size, "the file", str(p), MotionFormatError)
    return p


def numbers(value: object, key: str, where: str) -> np.ndarray:
    """`value` as a finite float64 array, or an error naming `key`."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise MotionFormatError(f"{where}: '{key}' is not an array of numbers ({e}); re-export the file") from None
    if arr.dtype.kind not in "iuf":
        raise MotionFormatError(
            f"{where}: '{key}' holds {_kind(arr.dtype)} values (dtype {arr.dtype}); expected numbers"
        )
    out = arr.astype(np.float64)
    require_finite(key, out, where, MotionFormatError)
    return out


def per_frame(value: object, key: str, where: str, width: int, n_frames: int | None = None) -> np.ndarray:
    """A (T, width) array; (T, width/3, 3) and a leading batch axis of 1 are accepted too."""
    arr = numbers(value, key, where)
    if arr.ndim == 3 and arr.shape[0] == 1 and arr.shape[2] == width:
        arr = arr[0]
    if arr.ndim == 3 and arr.shape[1] * arr.shape[2] == width:
        arr = arr.reshape(arr.shape[0], width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise MotionFormatError(f"{where}: '{key}' has shape {arr.shape}; expected (frames, {width})")
    if n_frames is not None and arr.shape[0] != n_frames:
        raise MotionFormatError(
            f"{where}: '{key}' has {arr.shape[0]} frames but the poses have {n_frames}; "
            "the file is inconsistent, re-export it"
        )
    return arr


def shape_vector(value: object, key: str, where: str) -> np.ndarray:
    """Body-shape coefficients as (B,); (1, B) is accepted."""
    arr = numbers(value, key, where)
    if arr.ndim == 2 and arr.shape[0] == 1:
        arr = arr[0]
    if arr.ndim != 1:
        raise MotionFormatError(f"{where}: '{key}' has shape {arr.shape}; expected (B,) shape coefficients")
    return arr


def frame_rate(value: object, key: str, where: str) -> float:
    """A stored frame rate as a positive float (`choose_fps` checks its range)."""
    arr = numbers(value, key, where)
    if arr.size != 1 or float(arr.reshape(-1)[0]) <= 0:
        raise MotionFormatError(f"{where}: '{key}' is {arr.reshape(-1)[:3].tolist()}; expected one positive frame rate")
    return float(arr.reshape(-1)[0])


def choose_fps(stored: float | None, given: float | None, where: str) -> float:
    """The frame rate to use: `given` wins (with a note when it differs), else `stored`, else 30;
    within MIN_FPS..MAX_FPS of `dyadbot.limits`."""
    if given is not None:
        fps = limits.check_fps(given, where, MotionFormatError, "give a rate within the range",
                               what="the frame rate given (--fps)")
        if stored is not None and abs(stored - fps) > 1e-6:
            note(f"{where}: the file says {stored:g} fps; using the {fps:g} fps you gave")
        return fps
    if stored is None:
        return DEFAULT_FPS
    return limits.check_fps(stored, where, MotionFormatError, "give the right rate with --fps",
                            what="the stored frame rate")


def first_present(data: Mapping[str, object], keys: tuple[str, ...]) -> str | None:
    """The first of `keys` that `data` holds."""
    return next((k for k in keys if k in data), None)


def _kind(dtype: np.dtype) -> str:
    return {"U": "text", "S": "byte-string", "O": "Python-object", "b": "true/false",
            "c": "complex", "M": "date", "m": "time-delta", "V": "raw"}.get(dtype.kind, "non-numeric")
