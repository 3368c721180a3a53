"""Which columns of the normalised feature matrix a graph reads (torch-free)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dyadbot.audio import FeatureStats
from dyadbot.generator.errors import ModelDirError


def feature_columns(stats: FeatureStats, names: Sequence[str], where: str) -> np.ndarray:
    """Column indices of `names` (in that order) in `stats.apply(...)`'s output."""
    spans = {n: (a, b) for n, a, b in stats.layout}
    missing = [n for n in names if n not in spans]
    if missing:
        raise ModelDirError(f"{where}: the feature normalisation has no {', '.join(missing)} "
                            "columns; re-export the model")
    if not names:
        return np.zeros(0, np.int64)
    return np.concatenate([np.arange(*spans[n]) for n in names]).astype(np.int64)
