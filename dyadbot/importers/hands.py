"""SMPL-X hand bases: turn PCA hand coefficients, or poses relative to the mean hand, into
absolute axis-angles. A basis comes only from a SMPL-X model file the user already has;
dyadbot never needs one, and without it hands are left at rest or taken as they are.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.errors import MotionFormatError

HAND_DIM = 3 * len(L.LEFT_HAND)  # 45 axis-angle values per hand
_MODEL_KEYS = ("hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr")


@dataclass(frozen=True)
class HandBasis:
    """Per hand: PCA components (K, 45) and the mean hand pose (45,)."""

    left_components: np.ndarray
    right_components: np.ndarray
    left_mean: np.ndarray
    right_mean: np.ndarray

    @classmethod
    def from_smplx_model(cls, path: str | Path) -> HandBasis:
        """Read the hand basis of a SMPL-X model .npz (e.g. SMPLX_NEUTRAL.npz), without pickles."""
        p = Path(path)
        if not p.is_file():
            raise MotionFormatError(f"{p}: SMPL-X model file not found; check the path")
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in _MODEL_KEYS if k not in z.files]
                if missing:
                    raise MotionFormatError(f"{p}: not a SMPL-X model file (no {', '.join(missing)})")
                arrays = [np.asarray(z[k], dtype=np.float64) for k in _MODEL_KEYS]
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise MotionFormatError(f"{p}: not a readable SMPL-X model .npz ({type(e).__name__}: {e})") from None
        lc, rc, lm, rm = arrays
        for name, comps, mean in (("left", lc, lm), ("right", rc, rm)):
            if comps.ndim != 2 or comps.shape[1] != HAND_DIM or mean.shape != (HAND_DIM,):
                raise MotionFormatError(f"{p}: the {name} hand basis has the wrong shape {comps.shape}")
        return cls(lc, rc, lm, rm)

    def absolute(self, side: str, values: np.ndarray) -> np.ndarray:
        """(T, 45) absolute hand axis-angles from (T, K) PCA coefficients or (T, 45) offsets
        from the mean hand (what SMPL-X calls flat_hand_mean=False)."""
        comps, mean = ((self.left_components, self.left_mean) if side == "left"
                       else (self.right_components, self.right_mean))
        k = values.shape[1]
        if k == HAND_DIM:
            return values + mean
        if k > comps.shape[0]:
            raise MotionFormatError(f"{k} hand PCA components given but the model has only {comps.shape[0]}")
        return values @ comps[:k] + mean
