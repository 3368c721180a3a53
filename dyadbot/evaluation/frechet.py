"""Fréchet distance between two sets of feature vectors, each taken as a Gaussian.

    FD = |μ₁ − μ₂|² + tr(Σ₁ + Σ₂ − 2 (Σ₁ Σ₂)^½)

(Heusel et al. 2017 for images, Yoon et al. 2020 for gestures). The matrix square root is
`scipy.linalg.sqrtm`; its tiny imaginary part (rounding) is dropped, and when the product is
singular a small ridge (1e-6 × I) is added to both covariances first.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg

RIDGE = 1e-6


@dataclass(frozen=True)
class Gaussian:
    mean: np.ndarray
    cov: np.ndarray
    n: int

    @classmethod
    def fit(cls, x: np.ndarray) -> Gaussian:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 2:
            raise ValueError(f"need at least 2 feature vectors (N, D), got shape {x.shape}")
        return cls(x.mean(axis=0), np.cov(x, rowvar=False).reshape(x.shape[1], x.shape[1]), x.shape[0])


def frechet(a: Gaussian, b: Gaussian) -> float:
    """Fréchet distance between two Gaussians (≥ 0)."""
    diff = a.mean - b.mean
    covmean = _sqrtm(a.cov @ b.cov)
    if not np.isfinite(covmean).all():
        eye = np.eye(a.cov.shape[0]) * RIDGE
        covmean = _sqrtm((a.cov + eye) @ (b.cov + eye))
    covmean = np.real(covmean)
    fd = diff @ diff + np.trace(a.cov) + np.trace(b.cov) - 2.0 * np.trace(covmean)
    return float(max(fd, 0.0))


def _sqrtm(m: np.ndarray) -> np.ndarray:
    # singular products (a constant set, e.g. the mean-pose baseline) are expected: no warnings
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return linalg.sqrtm(m)


def frechet_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Fréchet distance between the Gaussians fitted to two (N, D) sets; NaN when either
    set has fewer than 2 vectors."""
    if len(x) < 2 or len(y) < 2:
        return float("nan")
    return frechet(Gaussian.fit(x), Gaussian.fit(y))
