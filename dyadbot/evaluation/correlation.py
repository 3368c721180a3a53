"""Concordance (CCC) and time-lagged cross-correlation (TLCC).

CCC (Lin 1989) of two series x, y:  2·cov(x, y) / (var x + var y + (mean x − mean y)²);
1 = identical, 0 = unrelated (or one of them constant), −1 = mirrored. `ccc_columns`
averages it over the columns whose reference varies.

TLCC: the Pearson correlation of x(t) with y(t + lag) for each lag, pooled over many
(clip, person) pieces by accumulating sums (`LagCorrelation`), so a long clip counts more.
The speaker–listener TLCC correlates the speaker's motion energy with the listener's, lag > 0
meaning the listener follows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EPS = 1e-12


def ccc(x: np.ndarray, y: np.ndarray) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 2 or x.size != y.size:
        return float("nan")
    mx, my = x.mean(), y.mean()
    vx, vy = x.var(), y.var()
    cov = np.mean((x - mx) * (y - my))
    den = vx + vy + (mx - my) ** 2
    return float(2 * cov / den) if den > EPS else float("nan")


def ccc_columns(gen: np.ndarray, ref: np.ndarray, min_std: float = 1e-6) -> float:
    """Mean CCC over the columns of (T, D) arrays where the reference's std exceeds min_std."""
    gen, ref = np.asarray(gen, float), np.asarray(ref, float)
    if gen.shape != ref.shape or gen.ndim != 2 or len(ref) < 2:
        return float("nan")
    cols = np.flatnonzero(ref.std(axis=0) > min_std)
    if cols.size == 0:
        return float("nan")
    return float(np.mean([ccc(gen[:, c], ref[:, c]) for c in cols]))


def zscore(x: np.ndarray) -> np.ndarray | None:
    """x standardised, or None when it is (nearly) constant."""
    x = np.asarray(x, float)
    s = x.std()
    return None if s < 1e-6 else (x - x.mean()) / s


@dataclass
class LagCorrelation:
    """Pearson r(x(t), y(t+lag)) for lags −max_lag..max_lag frames, pooled over pieces."""

    max_lag: int
    sums: np.ndarray = field(init=False)  # (n_lags, 6): n, Σx, Σy, Σxx, Σyy, Σxy

    def __post_init__(self) -> None:
        self.sums = np.zeros((2 * self.max_lag + 1, 6))

    @property
    def lags(self) -> np.ndarray:
        return np.arange(-self.max_lag, self.max_lag + 1)

    def add(self, x: np.ndarray, y: np.ndarray, valid: np.ndarray | None = None) -> None:
        """x, y: (T,) series of one piece; valid: (T,) frames t whose x(t) counts."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        T = x.size
        v = np.ones(T, bool) if valid is None else np.asarray(valid, bool)
        for i, lag in enumerate(self.lags):
            t = np.flatnonzero(v)
            t = t[(t + lag >= 0) & (t + lag < T)]
            if t.size == 0:
                continue
            a, b = x[t], y[t + lag]
            self.sums[i] += (t.size, a.sum(), b.sum(), a @ a, b @ b, a @ b)

    def curve(self) -> np.ndarray:
        n, sx, sy, sxx, syy, sxy = self.sums.T
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = sxy / n - (sx / n) * (sy / n)
            vx = sxx / n - (sx / n) ** 2
            vy = syy / n - (sy / n) ** 2
            r = cov / np.sqrt(vx * vy)
        r[(n < 3) | (vx <= EPS) | (vy <= EPS)] = np.nan
        return r

    def peak(self) -> tuple[float, int]:
        """(largest r, its lag in frames); (NaN, 0) when nothing was added."""
        r = self.curve()
        if not np.isfinite(r).any():
            return float("nan"), 0
        i = int(np.nanargmax(r))
        return float(r[i]), int(self.lags[i])
