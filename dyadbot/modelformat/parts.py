"""Motion parts and the generator's streams: which SMPL-X joints each one holds, as 6D features.

Parts (joint groups from `dyadbot.smplx_layout`, never index lists written here):
    body   upper-body joints (smplx_layout.UPPER_BODY), 6D each
    hands  both hands' finger joints (smplx_layout.HANDS), 6D each
    face   jaw (smplx_layout.JAW) as 6D, then the first E expression coefficients
A part's feature row is the joints' 6D rotations in layout order, then (face only) the
expression coefficients. E is the config's `n_expr` (10 or 100): motion with more
coefficients is cut, motion with fewer is zero-padded.

Streams are (role, part) pairs. Five are vector-quantised; the speaker's face is regressed
from audio. `TOKEN_ORDER` is the chain transformer's order of tokens within a window step.
This module is numpy only; the runtime uses it to turn decoded features back into poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import InputError
from dyadbot.modelformat.rotation6d import rotvec_to_sixd, sixd_to_rotvec

PART_JOINTS: dict[str, tuple[int, ...]] = {"body": L.UPPER_BODY, "hands": L.HANDS, "face": L.JAW}
PARTS = tuple(PART_JOINTS)
ROLES = ("speaker", "listener")
N_EXPR_CHOICES = (10, 100)


@dataclass(frozen=True)
class Stream:
    """One generated stream: a person in a role, and a part of their motion."""

    name: str
    role: str
    part: str


STREAMS: dict[str, Stream] = {
    s.name: s for s in (
        Stream("speaker_body", "speaker", "body"),
        Stream("speaker_hands", "speaker", "hands"),
        Stream("speaker_face", "speaker", "face"),
        Stream("listener_body", "listener", "body"),
        Stream("listener_hands", "listener", "hands"),
        Stream("listener_face", "listener", "face"),
    )
}
VQ_STREAMS = ("speaker_body", "speaker_hands", "listener_face", "listener_body", "listener_hands")
REGRESSED_STREAMS = ("speaker_face",)
TOKEN_ORDER = ("speaker_body", "speaker_hands", "listener_body", "listener_hands", "listener_face")


def stream(name: str) -> Stream:
    """A stream by name, with an error that lists the valid names."""
    try:
        return STREAMS[name]
    except KeyError:
        raise InputError(f"unknown stream {name!r}; choose one of {', '.join(STREAMS)}") from None


def part_dim(part: str, n_expr: int) -> int:
    """Width of a part's feature row."""
    _check(part, n_expr)
    return 6 * len(PART_JOINTS[part]) + (n_expr if part == "face" else 0)


def part_layout(part: str, n_expr: int) -> list[tuple[str, int, int]]:
    """(name, first column, end column) of each joint (and 'expression') in a feature row."""
    _check(part, n_expr)
    out = [(L.JOINT_NAMES[j], 6 * k, 6 * k + 6) for k, j in enumerate(PART_JOINTS[part])]
    if part == "face":
        start = 6 * len(PART_JOINTS[part])
        out.append(("expression", start, start + n_expr))
    return out


def part_features(poses: np.ndarray, expressions: np.ndarray | None, part: str,
                  n_expr: int) -> np.ndarray:
    """(T,165) axis-angle poses (+ (T,E) expressions) → (T, part_dim) float32 features."""
    _check(part, n_expr)
    poses = np.asarray(poses)
    joints = PART_JOINTS[part]
    rot = poses[:, L.pose_columns(joints)].reshape(poses.shape[0], len(joints), 3)
    feats = rotvec_to_sixd(rot).reshape(poses.shape[0], -1)
    if part == "face":
        expr = np.zeros((poses.shape[0], n_expr))
        if expressions is not None:
            e = np.asarray(expressions)[:, :n_expr]
            expr[:, : e.shape[1]] = e
        feats = np.concatenate([feats, expr], axis=1)
    return feats.astype(np.float32)


def write_part(poses: np.ndarray, expressions: np.ndarray, part: str,
               feats: np.ndarray) -> None:
    """Write a part's (T, part_dim) features into (T,165) poses and (T,E) expressions, in place.

    Only the part's joints (and, for the face, the expression columns both sides share)
    change; everything else is left as it is.
    """
    n_expr = feats.shape[1] - 6 * len(PART_JOINTS[part]) if part == "face" else N_EXPR_CHOICES[0]
    _check(part, n_expr)
    joints = PART_JOINTS[part]
    if feats.shape[1] != part_dim(part, n_expr):
        raise InputError(f"{part} features have {feats.shape[1]} columns; expected "
                         f"{part_dim(part, n_expr)}")
    sixd = feats[:, : 6 * len(joints)].reshape(feats.shape[0], len(joints), 6)
    poses[:, L.pose_columns(joints)] = sixd_to_rotvec(sixd).reshape(feats.shape[0], -1)
    if part == "face":
        k = min(n_expr, expressions.shape[1])
        expressions[:, :k] = feats[:, 6 * len(joints): 6 * len(joints) + k]


def _check(part: str, n_expr: int) -> None:
    if part not in PART_JOINTS:
        raise InputError(f"unknown motion part {part!r}; choose one of {', '.join(PARTS)}")
    if part == "face" and n_expr not in N_EXPR_CHOICES:
        raise InputError(f"n_expr is {n_expr}; use one of {N_EXPR_CHOICES}")
