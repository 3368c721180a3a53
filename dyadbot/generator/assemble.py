"""Generated part features (6D joints, expressions) → SMPL-X poses and a DyadMotion."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dyadbot.modelformat.parts import write_part
from dyadbot.motion import DyadMotion
from dyadbot.smplx_layout import rest_pose


def to_poses(features: np.ndarray, spans: dict[str, tuple[int, int]]
             ) -> tuple[np.ndarray, np.ndarray]:
    """(n, width) part features of one person → (n, 165) poses and (n, E) expressions.

    Joints no part covers (pelvis, legs, eyes) keep the seated rest pose."""
    n = features.shape[0]
    poses = np.tile(rest_pose(), (n, 1))
    a, b = spans["face"]
    expr = np.zeros((n, b - a - 6))
    for part, (a, b) in spans.items():
        write_part(poses, expr, part, np.asarray(features[:, a:b], np.float64))
    return poses, expr


def to_motion(features: np.ndarray, speaking: np.ndarray, spans: dict[str, tuple[int, int]],
              names: Sequence[str], fps: float, source: str) -> DyadMotion:
    """(2, T, width) features + (2, T) speaking flags → DyadMotion of both people."""
    poses, expr = zip(*(to_poses(features[p], spans) for p in range(2)), strict=True)
    t = features.shape[1]
    return DyadMotion(fps, np.stack(poses), np.stack(expr), np.zeros((2, t, 3)),
                      np.zeros((2, 10)), speaking, tuple(names), source)
