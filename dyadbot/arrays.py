"""Small helpers for validated, read-only numpy arrays in data contracts."""

from __future__ import annotations

import numpy as np

from dyadbot.errors import InputError


def frozen(a, dtype=None) -> np.ndarray:
    """A read-only copy of `a` (contract arrays never change under their owner's feet)."""
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def require_finite(name: str, a: np.ndarray, where: str, error: type[InputError]) -> None:
    """Raise `error` naming the first non-finite entry of `a`."""
    if a.size and not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise error(
            f"{where}: '{name}' holds NaN or infinite values (first at index {tuple(int(i) for i in bad)}); "
            "repair or re-export the file"
        )
