"""Motion importers: read any supported motion file into a `DyadMotion`.

`load_motion` picks the format from the extension and, for .npz, from the arrays inside:

- .npz with the DyadMotion keys: our own format (`DyadMotion.load`)
- .npz with `poses` (T,165) and `expressions`: BEAT2
- .npz with `poses` (T,156) or (T,165) and no expressions: AMASS (SMPL-H or SMPL-X)
- .pkl/.pickle/.pt/.pth: a SHOW/TalkSHOW clip, read by the restricted unpickler
- .npy (T,265): a TalkSHOW generated motion

Nothing is ever unpickled with the standard unpickler, and numpy files are read with
allow_pickle=False. Every failure is a `MotionFormatError` with one actionable line; things an
importer fills in or decides are reported as `ImportNote` warnings.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from dyadbot.errors import MotionFormatError
from dyadbot.importers import amass, beat2, show, talkshow
from dyadbot.importers.common import ImportNote, choose_fps, require_file
from dyadbot.importers.hands import HandBasis
from dyadbot.motion import FORMAT_KEYS, DyadMotion
from dyadbot.npz import read_npz

__all__ = ["ACCEPTED", "MOTION_SUFFIXES", "HandBasis", "ImportNote", "detect_npz", "load_motion"]

ACCEPTED = ("DyadMotion .npz, BEAT2 .npz, AMASS .npz (SMPL-H or SMPL-X), "
            "SHOW/TalkSHOW .pkl, TalkSHOW generated .npy")
PICKLE_SUFFIXES = (".pkl", ".pickle", ".pt", ".pth")
MOTION_SUFFIXES = (".npz", *PICKLE_SUFFIXES, ".npy")  # what load_motion reads (folders are searched for these)


def load_motion(path: str | Path, fps: float | None = None, *,
                hand_basis: HandBasis | None = None) -> DyadMotion:
    """Read a motion file of any supported format.

    `fps` sets the frame rate of formats that store none (SHOW, TalkSHOW: 30 when not given)
    and overrides a stored one, with a note. `hand_basis` (from a SMPL-X model file the user
    has) decodes SHOW's PCA hands; without it they are left at rest.
    """
    p = Path(path)
    if fps is not None:  # before reading: a bad rate is refused before any note about the file
        choose_fps(None, fps, str(p))
    suffix = p.suffix.lower()
    if suffix == ".npz":
        return _load_npz(p, fps)
    if suffix in PICKLE_SUFFIXES:
        return show.read(p, fps, hand_basis)
    if suffix == ".npy":
        return talkshow.read(p, fps, hand_basis)
    require_file(p)
    raise MotionFormatError(f"{p}: unknown motion file type {suffix or '(no extension)'!r}; dyadbot reads {ACCEPTED}")


def detect_npz(keys: Iterable[str], pose_width: int | None) -> str:
    """'dyadmotion', 'beat2', 'amass' or 'unknown' for an .npz holding `keys` (poses `pose_width` wide)."""
    names = set(keys)
    if set(FORMAT_KEYS) <= names:
        return "dyadmotion"
    if "poses" in names and pose_width is not None:
        return "beat2" if "expressions" in names and pose_width != 156 else "amass"
    return "unknown"


def _load_npz(p: Path, fps: float | None) -> DyadMotion:
    data = read_npz(p, MotionFormatError)
    poses = data.get("poses")
    width = poses.shape[-1] if poses is not None and poses.ndim >= 1 else None
    kind = detect_npz(data, width)
    if kind == "dyadmotion":
        m = DyadMotion.load(p)
        rate = choose_fps(m.fps, fps, str(p))
        if rate == m.fps:
            return m
        return DyadMotion(rate, m.poses, m.expressions, m.trans, m.betas, m.speaking, m.names, m.source)
    if kind == "beat2":
        return beat2.from_arrays(data, p, fps)
    if kind == "amass" or "betas" in data:
        return amass.from_arrays(data, p, fps)
    raise MotionFormatError(
        f"{p}: unrecognised .npz (arrays: {', '.join(sorted(data)) or 'none'}); dyadbot reads {ACCEPTED}"
    )
