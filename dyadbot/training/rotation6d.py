"""The 6D rotation representation: the first two columns of the rotation matrix.

A rotation matrix R (…,3,3) becomes (…,6) = (R[:,0], R[:,1]) = (r00, r10, r20, r01, r11, r21);
the way back is Gram-Schmidt on those two columns plus their cross product, so any 6 numbers
map to a valid rotation. Numpy functions (used at run time) and torch functions (training)
compute the same thing; the torch ones import torch only when called.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-8


# --- numpy -------------------------------------------------------------------------------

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


# --- torch -------------------------------------------------------------------------------

def matrix_to_sixd_torch(mat):
    """torch (…,3,3) → (…,6)."""
    import torch

    return torch.cat([mat[..., :, 0], mat[..., :, 1]], dim=-1)


def sixd_to_matrix_torch(sixd):
    """torch (…,6) → (…,3,3), differentiable Gram-Schmidt."""
    import torch

    a, b = sixd[..., :3], sixd[..., 3:]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b = b - (x * b).sum(dim=-1, keepdim=True) * x
    y = b / b.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    z = torch.linalg.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def rotvec_to_matrix_torch(rotvec):
    """torch (…,3) axis-angles → (…,3,3) by Rodrigues' formula (safe at zero angle)."""
    import torch

    angle = rotvec.norm(dim=-1, keepdim=True)
    axis = rotvec / angle.clamp_min(_EPS)
    kx, ky, kz = axis.unbind(-1)
    zero = torch.zeros_like(kx)
    k = torch.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], dim=-1)
    k = k.reshape(*rotvec.shape[:-1], 3, 3)
    s, c = torch.sin(angle)[..., None], torch.cos(angle)[..., None]
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + s * k + (1 - c) * (k @ k)


def rotvec_to_sixd_torch(rotvec):
    """torch (…,3) → (…,6)."""
    return matrix_to_sixd_torch(rotvec_to_matrix_torch(rotvec))
