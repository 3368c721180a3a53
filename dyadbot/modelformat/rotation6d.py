"""The 6D rotation representation: the first two columns of the rotation matrix.

A rotation matrix R (…,3,3) becomes (…,6) = (R[:,0], R[:,1]) = (r00, r10, r20, r01, r11, r21);
the way back is Gram-Schmidt on those two columns plus their cross product, so any 6 numbers
map to a valid rotation. Numpy, for the runtime and the data pipeline (the trainers' losses
work on these features directly).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-8


def matrix_to_sixd(mat: np.ndarray) -> np.ndarray:
    """(…,3,3) rotation matrices → (…,6)."""
    mat = np.asarray(mat)
    return np.concatenate([mat[..., :, 0], mat[..., :, 1]], axis=-1)


def sixd_to_matrix(sixd: np.ndarray) -> np.ndarray:
    """(…,6) → (…,3,3) rotation matrices (Gram-Schmidt; never fails on degenerate input)."""
    sixd = np.asarray(sixd, dtype=np.float64)
    a, b = sixd[..., :3], sixd[..., 3:]
    x = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b - (x * b).sum(axis=-1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def rotvec_to_sixd(rotvec: np.ndarray) -> np.ndarray:
    """(…,3) axis-angles → (…,6)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    mats = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix()
    return matrix_to_sixd(mats).reshape(*rotvec.shape[:-1], 6)


def sixd_to_rotvec(sixd: np.ndarray) -> np.ndarray:
    """(…,6) → (…,3) axis-angles."""
    sixd = np.asarray(sixd, dtype=np.float64)
    mats = sixd_to_matrix(sixd.reshape(-1, 6))
    # Gram-Schmidt made them orthonormal and right-handed: scipy need not re-orthogonalise
    return Rotation.from_matrix(mats, assume_valid=True).as_rotvec().reshape(*sixd.shape[:-1], 3)
