"""Face L2 and LVD on the jaw and expression coefficients (no FLAME mesh ships, so no vertices).

With f(t) = [jaw axis-angle (3, rad), first 10 expression coefficients] (`features.face_vector`):

    L2  = mean over frames t of ‖f_gen(t) − f_gt(t)‖₂
    LVD = mean over frames t of ‖(f_gen(t) − f_gen(t−1)) − (f_gt(t) − f_gt(t−1))‖₂

The paper computes both on FLAME mesh vertices / lip landmarks; on coefficients the numbers
are in other units and not comparable with its tables, only between our rows.
"""

from __future__ import annotations

import numpy as np


def _mask(mask, n: int) -> np.ndarray:
    return np.ones(n, bool) if mask is None else np.asarray(mask, bool)


def face_errors(gen: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame L2 (frames in `mask`) and per-frame velocity differences (frames t with t and
    t−1 in `mask`), to be pooled over clips."""
    gen, gt = np.asarray(gen, float), np.asarray(gt, float)
    if gen.shape != gt.shape:
        raise ValueError(f"face vectors differ in shape: {gen.shape} vs {gt.shape}")
    m = _mask(mask, len(gt))
    l2 = np.linalg.norm(gen - gt, axis=1)[m]
    dv = np.linalg.norm(np.diff(gen, axis=0) - np.diff(gt, axis=0), axis=1)
    return l2, dv[m[1:] & m[:-1]]


def face_l2(gen: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    l2, _ = face_errors(gen, gt, mask)
    return float(l2.mean()) if l2.size else float("nan")


def face_lvd(gen: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    _, dv = face_errors(gen, gt, mask)
    return float(dv.mean()) if dv.size else float("nan")
