"""TalkSHOW generated .npy: (T,265) per frame, in TalkSHOW's own order.

Columns: jaw 0:3, left eye 3:6, right eye 6:9, global 9:12, body 12:75, left hand 75:120,
right hand 120:165, expression 165:265. Hands are full axis-angles relative to SMPL-X's mean
hand (TalkSHOW renders with flat_hand_mean=False): with a `HandBasis` the mean is added,
without one they are used as they are. The root is in camera coordinates and is turned
upright (see `world`). TalkSHOW writes 30 fps and stores no rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.array_headers import EMPTY_ZIP, NPY_MAGIC, ZIP_MAGIC, check_npy_header, read_npy_header
from dyadbot.errors import MotionFormatError
from dyadbot.importers import common as c
from dyadbot.importers import world
from dyadbot.importers.hands import HandBasis
from dyadbot.motion import DyadMotion

WIDTH = 265
# (first column, SMPL-X joints) of each pose part, in TalkSHOW's order.
_PARTS = (
    (0, L.JAW), (3, (L.joint_index("left_eye"),)), (6, (L.joint_index("right_eye"),)),
    (9, L.GLOBAL), (12, L.BODY), (75, L.LEFT_HAND), (120, L.RIGHT_HAND),
)  # fmt: skip
_SOURCE = np.concatenate([np.arange(start, start + 3 * len(j)) for start, j in _PARTS])
_TARGET = np.concatenate([L.pose_columns(j) for _, j in _PARTS])
_EXPRESSION = slice(L.POSE_DIM, WIDTH)
assert sorted(_SOURCE.tolist()) == list(range(L.POSE_DIM))


def to_smplx(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T,265) TalkSHOW rows as (T,165) SMPL-X poses and (T,100) expressions."""
    poses = np.empty((rows.shape[0], L.POSE_DIM))
    poses[:, _TARGET] = rows[:, _SOURCE]
    return poses, rows[:, _EXPRESSION]


def _load_npy(p: Path, where: str) -> np.ndarray:
    """The array of an .npy file, its header checked against the caps before loading."""
    with open(p, "rb") as f:
        head = f.read(len(NPY_MAGIC))
        if head[:4] in (ZIP_MAGIC, EMPTY_ZIP):
            raise MotionFormatError(f"{where}: is an .npz archive, not an .npy array; name it .npz")
        if head != NPY_MAGIC:
            raise MotionFormatError(f"{where}: not a valid .npy file (no numpy header); the file is "
                                    "damaged or in another format")
        f.seek(0)
        shape, dtype = read_npy_header(f, where, MotionFormatError)
    check_npy_header(shape, dtype, "the array", where, MotionFormatError,
                     "save the motion as a plain numeric array")
    try:
        return np.load(p, allow_pickle=False)
    except ValueError as e:
        raise MotionFormatError(f"{where}: not a readable .npy array ({e}); the file may be truncated") from None
    except (OSError, EOFError) as e:
        raise MotionFormatError(f"{where}: not a readable .npy array ({type(e).__name__}: {e})") from None


def read(path: str | Path, fps: float | None = None, hand_basis: HandBasis | None = None) -> DyadMotion:
    """Read a TalkSHOW generated motion."""
    p = c.require_file(path)
    where = str(p)
    arr = _load_npy(p, where)
    rows = c.numbers(arr, "array", where)
    if rows.ndim == 3 and rows.shape[2] == WIDTH:
        if rows.shape[0] > 1:
            c.note(f"{where}: holds {rows.shape[0]} generated samples; using the first")
        rows = rows[0]
    if rows.ndim != 2 or rows.shape[1] != WIDTH:
        raise MotionFormatError(
            f"{where}: array has shape {rows.shape}; TalkSHOW motion is (frames, {WIDTH})"
        )
    poses, expression = to_smplx(rows)
    if hand_basis is not None:
        for side, joints in (("left", L.LEFT_HAND), ("right", L.RIGHT_HAND)):
            cols = L.pose_columns(joints)
            poses[:, cols] = hand_basis.absolute(side, poses[:, cols])
    poses, trans = world.reorient(poses, np.zeros((rows.shape[0], 3)), world.CAMERA_TO_Y_UP)
    return DyadMotion.single(c.choose_fps(None, fps, where), poses, expression, trans,
                             name=p.stem, source=f"talkshow:{p.name}")

