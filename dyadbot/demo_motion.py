"""The bundled example: a short scripted two-person exchange, made in code (no data files).

Person A talks first with beat gestures while B listens, nods and smiles; then they swap.
It starts from the layout's rest posture (`smplx_layout.rest_pose`: medians measured on a
real BEAT2 talker), so the arms hang and bend the way a seated, talking person's do.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.motion import DyadMotion
from dyadbot.smplx_layout import rest_pose


def bump(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A raised-cosine pulse: 1 at `centre`, 0 beyond ±width/2."""
    x = np.clip((t - centre) / (width / 2), -1.0, 1.0)
    return 0.5 * (1 + np.cos(np.pi * x))


def _apply(poses: np.ndarray, joint: str, rotvec_t: np.ndarray) -> None:
    """Pre-multiply a joint's local rotation by a per-frame rotation (in its parent's frame)."""
    cols = L.pose_columns([L.joint_index(joint)])
    r = Rotation.from_rotvec(rotvec_t) * Rotation.from_rotvec(poses[:, cols])
    poses[:, cols] = r.as_rotvec()


def _about(axis: str, angle: np.ndarray) -> np.ndarray:
    out = np.zeros((angle.shape[0], 3))
    out[:, "xyz".index(axis)] = angle
    return out


def scripted_exchange(duration: float = 8.0, fps: float = 30.0) -> DyadMotion:
    """Two people, A then B speaking; gestures, nods, smiles and jaw motion on a fixed script."""
    t = np.arange(int(round(duration * fps))) / fps
    half = duration / 2
    poses = np.tile(rest_pose(), (2, t.size, 1))
    expr = np.zeros((2, t.size, 10))
    speaking = np.stack([t < half - 0.2, t >= half])

    for p, (start, end) in enumerate(((0.0, half - 0.2), (half, duration - 0.2))):
        talk = (t >= start) & (t < end)
        # jaw: syllables at ~4.5 Hz under a phrase envelope
        syll = np.clip(np.sin(2 * np.pi * 4.5 * (t - start)), 0, None)
        _apply(poses[p], "jaw", _about("x", 0.06 * syll * talk))
        beats = start + np.array([0.8, 1.8, 2.8]) * (half / 4)
        for k, b in enumerate(beats):
            g = bump(t, b, 0.7)
            if p == 0:  # A: right-hand beat gestures, raised forward
                _apply(poses[p], "right_shoulder", _about("x", -0.9 * g))
                _apply(poses[p], "right_elbow", _about("y", 0.5 * g))
            else:  # B: both arms open sideways
                _apply(poses[p], "left_shoulder", _about("z", 0.7 * g))
                _apply(poses[p], "right_shoulder", _about("z", -0.7 * g))
            _apply(poses[p], "neck", _about("x", 0.12 * bump(t, b + 0.05, 0.4)))
            if k == 1:
                _apply(poses[p], "head", _about("z", 0.2 * bump(t, b + 0.3, 1.0)))
        # the other person listens: nods after the speaker's phrases, smiles, a head tilt
        q = 1 - p
        for n in (start + 0.4 * half, start + 0.8 * half):
            _apply(poses[q], "neck", _about("x", 0.3 * bump(t, n, 0.6)))
        smile = bump(t, start + 0.55 * half, 0.6 * half)
        for k, w in L.EXPRESSION_CUES["smile"].items():
            expr[q, :, k] += 1.0 * w * smile
        _apply(poses[q], "head", _about("z", -0.15 * bump(t, start + 0.6 * half, 1.2)))
        _apply(poses[q], "head", _about("y", 0.15 * bump(t, start + 0.3 * half, 1.0)))

    return DyadMotion(fps, poses, expr, np.zeros((2, t.size, 3)), np.zeros((2, 10)), speaking,
                      ("A", "B"), source="dyadbot demo: scripted exchange")
