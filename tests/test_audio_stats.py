"""Normalisation statistics: fit, apply, JSON round trip, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dyadbot.audio import AudioError, FeatureConfig, FeatureStats, extract_features


@pytest.fixture(scope="module")
def clips():
    rng = np.random.default_rng(0)
    sr = 16000
    out = []
    for k, seconds in enumerate((1.0, 1.7, 0.6)):
        t = np.arange(int(seconds * sr)) / sr
        y = 0.3 * np.sin(2 * np.pi * (150 + 60 * k) * t) + rng.normal(0, 0.02 * (k + 1), t.size)
        out.append(extract_features(y.astype(np.float32), sr))
    return out


def test_fit_then_apply_standardises_continuous_columns(clips):
    stats = FeatureStats.fit(clips)
    pooled = np.concatenate([stats.apply(c) for c in clips])
    for name, a, b in stats.layout:
        block = pooled[:, a:b]
        if name in ("voiced", "text", "text_mask"):
            np.testing.assert_array_equal(block, np.concatenate([c.stack([name]) for c in clips]))
        else:
            np.testing.assert_allclose(block.mean(axis=0), 0, atol=1e-3)
            varying = stats.std[a:b] > 1e-3
            np.testing.assert_allclose(block.std(axis=0)[varying], 1, atol=1e-3)


def test_std_floor_for_constant_columns(clips):
    silent = extract_features(np.zeros(16000, np.float32), 16000)
    stats = FeatureStats.fit([silent], std_floor=0.01)
    a, b = dict((n, (a, b)) for n, a, b in stats.layout)["energy"]
    assert stats.std[a] == 0.01
    assert np.all(np.isfinite(stats.apply(clips[0])))


def test_json_round_trip_is_exact(tmp_path, clips):
    stats = FeatureStats.fit(clips, names=["mel", "energy", "log_f0", "voiced", "onset"])
    path = tmp_path / "stats.json"
    stats.save(path)
    loaded = FeatureStats.load(path)
    assert loaded.names == stats.names and loaded.layout == stats.layout
    np.testing.assert_array_equal(loaded.mean, stats.mean)
    np.testing.assert_array_equal(loaded.std, stats.std)
    np.testing.assert_array_equal(loaded.apply(clips[1]), stats.apply(clips[1]))
    manifest = {"features": stats.to_dict()}  # as stored inside a model's manifest.json
    again = FeatureStats.from_dict(json.loads(json.dumps(manifest))["features"])
    np.testing.assert_array_equal(again.mean, stats.mean)


def test_mismatches_and_bad_files_raise_one_line(tmp_path, clips):
    stats = FeatureStats.fit(clips)
    other = extract_features(np.zeros(8000, np.float32), 16000, config=FeatureConfig(n_mfcc=20))
    broken = stats.to_dict()
    broken["std"] = broken["std"][:-1]
    (tmp_path / "bad.json").write_text("{nope")
    (tmp_path / "list.json").write_text("[]")
    cases = [
        lambda: FeatureStats.fit([]),
        lambda: FeatureStats.fit([clips[0], other]),
        lambda: stats.apply(other),
        lambda: stats.apply(np.zeros((3, 5))),
        lambda: FeatureStats.from_dict(broken),
        lambda: FeatureStats.from_dict({"format": "something else"}),
        lambda: FeatureStats.load(tmp_path / "missing.json"),
        lambda: FeatureStats.load(tmp_path / "bad.json"),
        lambda: FeatureStats.load(tmp_path / "list.json"),
    ]
    for make in cases:
        with pytest.raises(AudioError) as info:
            make()
        assert "\n" not in str(info.value)
