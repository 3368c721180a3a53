"""SHOW / TalkSHOW dataset .pkl: one clip per file, a dict of per-frame SMPL-X parameters.

Keys read: `global_orient` (T,3), `body_pose_axis` (T,63) or (T,21,3), `jaw_pose`,
`leye_pose`, `reye_pose` (T,3), `expression` (T,E), `transl` (T,3), `betas` (B,), and
`left_hand_pose`/`right_hand_pose` as 12 PCA coefficients. Values may be numpy arrays or torch
tensors (read without torch, see `safe_pickle`). Jaw, eyes, expression, transl and betas are
zeros when absent. Hands need SMPL-X's hand PCA basis: with a `HandBasis` they are decoded,
without one they are left at rest and an `ImportNote` says so. A file holding several clips
(a list, or a dict of clip dicts) yields its first clip, with a note. SHOW fits are in camera
coordinates and are turned upright (see `world`). SHOW stores no frame rate: 30 fps.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import MotionFormatError
from dyadbot.importers import common as c
from dyadbot.importers import safe_pickle, world
from dyadbot.importers.hands import HAND_DIM, HandBasis
from dyadbot.motion import DyadMotion

BODY_KEYS = ("body_pose_axis", "body_pose")
FPS_KEYS = ("fps", "mocap_frame_rate", "mocap_framerate")
# Optional three-value-per-frame parts and the joints they drive.
_FACE_PARTS = (("jaw_pose", L.JAW), ("leye_pose", (L.joint_index("left_eye"),)),
               ("reye_pose", (L.joint_index("right_eye"),)))
_HANDS = (("left", "left_hand_pose", L.LEFT_HAND), ("right", "right_hand_pose", L.RIGHT_HAND))


def read(path: str | Path, fps: float | None = None, hand_basis: HandBasis | None = None) -> DyadMotion:
    """Read a SHOW/TalkSHOW clip from a .pkl (plain pickle or torch.save file)."""
    p = Path(path)
    clip = pick_clip(safe_pickle.load(p), str(p))
    return from_clip(clip, p, fps, hand_basis)


def is_clip(obj: object) -> bool:
    """Whether `obj` looks like one SHOW clip."""
    return isinstance(obj, Mapping) and "global_orient" in obj and any(k in obj for k in BODY_KEYS)


def pick_clip(obj: object, where: str) -> Mapping:
    """The clip dict in what the pickle held: the dict itself, or the first of several."""
    if is_clip(obj):
        return obj
    clips = list(obj.values()) if isinstance(obj, Mapping) else list(obj) if isinstance(obj, list | tuple) else []
    if clips and all(is_clip(x) for x in clips):
        if len(clips) > 1:
            c.note(f"{where}: holds {len(clips)} clips; using the first (split the file to use the others)")
        return clips[0]
    held = f"a dict with keys {', '.join(map(str, list(obj)[:12]))}" if isinstance(obj, Mapping) else f"a {type(obj).__name__}"
    raise MotionFormatError(
        f"{where}: not a SHOW/TalkSHOW clip (it holds {held}); expected a dict with "
        "global_orient, body_pose_axis, jaw_pose, expression, transl, betas and hand poses"
    )


def from_clip(clip: Mapping, path: Path, fps: float | None = None,
              hand_basis: HandBasis | None = None) -> DyadMotion:
    """Build the motion from one clip dict."""
    where = str(path)
    root = c.per_frame(clip["global_orient"], "global_orient", where, 3)
    T = root.shape[0]
    body_key = c.first_present(clip, BODY_KEYS)
    poses = np.zeros((T, L.POSE_DIM))
    poses[:, L.pose_columns(L.GLOBAL)] = root
    poses[:, L.pose_columns(L.BODY)] = c.per_frame(clip[body_key], body_key, where, 3 * len(L.BODY), T)
    filled = []
    for key, joints in _FACE_PARTS:
        if key in clip:
            poses[:, L.pose_columns(joints)] = c.per_frame(clip[key], key, where, 3, T)
        else:
            filled.append(key)
    hands_at_rest = False
    for side, key, joints in _HANDS:
        if key not in clip:
            filled.append(key)
            continue
        values = c.numbers(clip[key], key, where)
        if values.ndim != 2 or values.shape[0] != T or not 0 < values.shape[1] <= HAND_DIM:
            raise MotionFormatError(f"{where}: '{key}' has shape {values.shape}; expected ({T}, 12) PCA coefficients")
        if hand_basis is not None:
            poses[:, L.pose_columns(joints)] = hand_basis.absolute(side, values)
        elif values.shape[1] == HAND_DIM:
            poses[:, L.pose_columns(joints)] = values
        else:
            hands_at_rest = True
    if hands_at_rest:
        c.note(f"{where}: hands are stored as PCA coefficients and no SMPL-X hand basis was given; "
               "hands are left at rest (give a SMPL-X model file to decode them)")
    expression = _expression(clip, where, T, filled)
    trans = c.per_frame(clip["transl"], "transl", where, 3, T) if "transl" in clip else np.zeros((T, 3))
    betas = c.shape_vector(clip["betas"], "betas", where) if "betas" in clip else np.zeros(10)
    filled += [k for k in ("transl", "betas") if k not in clip]
    if filled:
        c.note(f"{where}: no {', '.join(filled)} in the clip; filled with zeros")
    key = c.first_present(clip, FPS_KEYS)
    stored = None if key is None else c.frame_rate(clip[key], key, where)
    poses, trans = world.reorient(poses, trans, world.CAMERA_TO_Y_UP)
    return DyadMotion.single(c.choose_fps(stored, fps, where), poses, expression, trans, betas,
                             name=path.stem, source=f"show:{path.name}")


def _expression(clip: Mapping, where: str, T: int, filled: list[str]) -> np.ndarray:
    if "expression" not in clip:
        filled.append("expression")
        return np.zeros((T, 10))
    expr = c.numbers(clip["expression"], "expression", where)
    if expr.ndim != 2 or expr.shape[0] != T or expr.shape[1] not in L.EXPRESSION_SIZES:
        raise MotionFormatError(
            f"{where}: 'expression' has shape {expr.shape}; expected ({T}, E) with E in {L.EXPRESSION_SIZES}"
        )
    return expr
