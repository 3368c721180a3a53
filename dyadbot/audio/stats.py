"""Per-column normalisation statistics, fitted on a training set and stored with the model."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.atomic import atomic_output
from dyadbot.audio.errors import AudioError
from dyadbot.audio.features import FEATURE_NAMES, AudioFeatures

# Left as they are: 0/1 flags, and unit-length word vectors that are zero outside words.
UNSCALED = frozenset({"voiced", "text_mask", "text"})
FORMAT = "dyadbot.feature_stats/1"


@dataclass(frozen=True)
class FeatureStats:
    """mean and std per column of `AudioFeatures.stack(names)`; apply() gives (x - mean) / std."""

    names: tuple[str, ...]
    layout: tuple[tuple[str, int, int], ...]
    mean: np.ndarray  # (D,) float64
    std: np.ndarray  # (D,) float64, >= the floor used when fitting
    # (n_mels,) mean log-mel of the voiced frames: the training voices' envelope, the
    # reference of voice normalisation (dyadbot.audio.voice); None in statistics fitted
    # before it existed, or without mel and voicing columns
    voiced_mel: np.ndarray | None = None

    @classmethod
    def fit(cls, features: Sequence[AudioFeatures], names: Sequence[str] = FEATURE_NAMES,
            std_floor: float = 1e-3) -> FeatureStats:
        """Pool every frame of every clip; flag and text columns get mean 0, std 1."""
        if not features:
            raise AudioError("cannot fit feature statistics on an empty list of clips")
        layout = tuple(features[0].layout(names))
        for f in features[1:]:
            if tuple(f.layout(names)) != layout:
                raise AudioError("clips have different feature widths; extract them all "
                                 "with the same FeatureConfig")
        width = layout[-1][2] if layout else 0
        total = np.zeros(width)
        total_sq = np.zeros(width)
        count = 0
        voiced_total, voiced_count = np.zeros(features[0].mel.shape[1]), 0
        for f in features:
            x = f.stack(names).astype(np.float64)
            total += x.sum(axis=0)
            total_sq += (x * x).sum(axis=0)
            count += x.shape[0]
            v = f.voiced[:, 0] > 0.5
            voiced_total += f.mel[v].astype(np.float64).sum(axis=0)
            voiced_count += int(v.sum())
        if count == 0:
            raise AudioError("cannot fit feature statistics: the clips have no frames")
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean * mean, 0.0))
        std = np.maximum(std, std_floor)
        for name, a, b in layout:
            if name in UNSCALED:
                mean[a:b], std[a:b] = 0.0, 1.0
        has = {n for n, _, _ in layout} >= {"mel", "voiced"} and voiced_count > 0
        return cls(tuple(names), layout, mean, std,
                   voiced_total / voiced_count if has else None)

    def apply(self, features: AudioFeatures | np.ndarray) -> np.ndarray:
        """Normalised (T, D) float32; takes AudioFeatures or an already stacked matrix."""
        x = features.stack(self.names) if isinstance(features, AudioFeatures) else features
        if isinstance(features, AudioFeatures) and tuple(features.layout(self.names)) != self.layout:
            raise AudioError("features do not match the statistics' column layout "
                             f"{self._layout_text()}; extract them with the model's FeatureConfig")
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != self.mean.size:
            raise AudioError(f"expected a (T, {self.mean.size}) feature matrix, got {x.shape}")
        return ((x - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict:
        """JSON-ready dict, e.g. for a model's manifest.json."""
        d = {"format": FORMAT, "names": list(self.names),
             "layout": [[n, a, b] for n, a, b in self.layout],
             "mean": [float(v) for v in self.mean], "std": [float(v) for v in self.std]}
        if self.voiced_mel is not None:
            d["voiced_mel"] = [float(v) for v in self.voiced_mel]
        return d

    @classmethod
    def from_dict(cls, data: dict, where: str = "feature stats") -> FeatureStats:
        """Inverse of `to_dict`, checked."""
        try:
            if data.get("format") != FORMAT:
                raise ValueError(f"format is {data.get('format')!r}, expected {FORMAT!r}")
            names = tuple(str(n) for n in data["names"])
            layout = tuple((str(n), int(a), int(b)) for n, a, b in data["layout"])
            mean = np.asarray(data["mean"], dtype=np.float64)
            std = np.asarray(data["std"], dtype=np.float64)
            width = layout[-1][2] if layout else 0
            if tuple(n for n, _, _ in layout) != names or mean.shape != (width,) \
                    or std.shape != (width,):
                raise ValueError("names, layout, mean and std do not agree")
            if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)):
                raise ValueError("mean/std must be finite and std > 0")
            voiced_mel = data.get("voiced_mel")
            if voiced_mel is not None:
                voiced_mel = np.asarray(voiced_mel, dtype=np.float64)
                bands = dict((n, b - a) for n, a, b in layout).get("mel")
                if voiced_mel.shape != (bands,) or not np.all(np.isfinite(voiced_mel)):
                    raise ValueError(f"voiced_mel must be {bands} finite numbers, one per mel band")
        except (AttributeError, KeyError, TypeError, ValueError) as err:
            raise AudioError(f"{where}: not valid feature statistics ({err}); "
                             "refit them with FeatureStats.fit") from None
        return cls(names, layout, mean, std, voiced_mel)

    def save(self, path: str | os.PathLike) -> None:
        """Write as JSON (atomically)."""
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: str | os.PathLike) -> FeatureStats:
        """Read a file written by `save`."""
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise AudioError(f"{p}: no such feature-statistics file; check the path") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise AudioError(f"{p}: not valid JSON ({err})") from None
        if not isinstance(data, dict):
            raise AudioError(f"{p}: expected a JSON object of feature statistics")
        return cls.from_dict(data, where=str(p))

    def _layout_text(self) -> str:
        return ", ".join(f"{n}[{b - a}]" for n, a, b in self.layout)
