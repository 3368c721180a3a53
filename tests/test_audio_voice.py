"""Voice normalisation: a talker's spectral envelope is moved onto the training voices'."""

from __future__ import annotations

import numpy as np
import pytest

from dyadbot.audio import AudioError, FeatureStats, extract_features
from dyadbot.audio.voice import PRIOR_FRAMES, VoiceNormaliser, _log_norm

SR = 16000


def _voice(f0: float, tilt: float, seconds: float = 2.0, seed: int = 0) -> np.ndarray:
    """A buzzy vowel with a spectral tilt: harmonics of f0 whose amplitude falls by `tilt`."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SR)) / SR
    y = sum(np.sin(2 * np.pi * k * f0 * t) * k ** -tilt for k in range(1, 30) if k * f0 < 7500)
    y = y / np.abs(y).max() * 0.3 + rng.normal(0, 1e-3, t.size)
    y[: SR // 4] = rng.normal(0, 1e-3, SR // 4)  # a quarter second of silence first
    return y.astype(np.float32)


@pytest.fixture(scope="module")
def stats():
    return FeatureStats.fit([extract_features(_voice(120 + 10 * k, 1.0, seed=k), SR)
                             for k in range(3)])


def test_fitted_statistics_hold_the_voiced_envelope_and_round_trip(stats):
    assert stats.voiced_mel is not None and stats.voiced_mel.shape == (80,)
    back = FeatureStats.from_dict(stats.to_dict())
    np.testing.assert_array_equal(back.voiced_mel, stats.voiced_mel)
    old = stats.to_dict()
    del old["voiced_mel"]  # statistics written before voice normalisation load as before
    assert FeatureStats.from_dict(old).voiced_mel is None
    with pytest.raises(ValueError, match="no voiced_mel"):
        VoiceNormaliser(FeatureStats.from_dict(old))
    bad = stats.to_dict()
    bad["voiced_mel"] = bad["voiced_mel"][:10]
    with pytest.raises(AudioError, match="one per mel band"):
        FeatureStats.from_dict(bad)


def _raw(stats, x):
    return x * stats.std + stats.mean


def test_a_brighter_voice_is_moved_onto_the_reference_envelope_but_not_louder(stats):
    feats = extract_features(_voice(130, 0.3, seconds=8.0), SR)  # far brighter than training
    x = stats.apply(feats)
    off = VoiceNormaliser(stats).push(x)
    a, b = next((a, b) for n, a, b in stats.layout if n == "mel")
    voiced = feats.voiced[:, 0] > 0.5
    before = feats.mel[voiced].mean(0)
    after = _raw(stats, x + off)[voiced, a:b].mean(0)
    ref = stats.voiced_mel - stats.voiced_mel.mean()
    gap = lambda m: np.abs((m - m.mean()) - ref).mean()  # noqa: E731
    assert gap(after) < 0.5 * gap(before)  # most of the envelope difference is gone
    d = (off * stats.std)[:, a:b]
    np.testing.assert_allclose(d.mean(axis=1), 0, atol=1e-6)  # the level is left alone
    # nothing moves before the first voiced frame; the offset grows as voiced frames are heard
    first = int(np.argmax(voiced))
    assert np.all(off[:first] == 0)
    size = np.abs(d).mean(axis=1)
    assert size[first + 5] < size[-1]
    n = voiced[: first + 5 + 1].sum()
    assert size[first + 5] < size[-1] * (n / (n + PRIOR_FRAMES)) * 3  # shrunk at first
    # the energy column is the energy of the moved spectrum
    e = next(a for n, a, _ in stats.layout if n == "energy")
    moved = _raw(stats, x + off)
    np.testing.assert_allclose(moved[:, e], _log_norm(moved[:, a:b]), atol=2e-3)
    # columns other than the spectrum's never move
    untouched = [a for n, a, b in stats.layout if n not in ("mel", "mfcc", "energy")
                 for a in range(a, b)]
    assert np.all(off[:, untouched] == 0)


def test_offsets_do_not_depend_on_how_the_input_is_chunked(stats):
    x = stats.apply(extract_features(_voice(150, 0.6, seconds=4.0, seed=4), SR))
    whole = VoiceNormaliser(stats).push(x)
    v, rng, parts, i = VoiceNormaliser(stats), np.random.default_rng(1), [], 0
    while i < len(x):
        j = min(len(x), i + int(rng.integers(0, 17)))
        parts.append(v.push(x[i:j]))
        i = j
    np.testing.assert_allclose(np.concatenate(parts), whole, atol=1e-5)


def test_the_training_voice_itself_is_barely_moved():
    own = extract_features(_voice(130, 1.0, seconds=4.0, seed=1), SR)
    stats = FeatureStats.fit([own])
    far = extract_features(_voice(130, 0.2, seconds=4.0, seed=1), SR)
    a, b = next((a, b) for n, a, b in stats.layout if n == "mel")

    def size(f):
        return np.abs(VoiceNormaliser(stats).push(stats.apply(f))[-1, a:b] * stats.std[a:b]).mean()
    assert size(own) < 0.1 * size(far)


def test_training_hears_each_voice_as_the_generator_does(stats):
    """`transformer.voice_normalise`: the trainer's speaker rows are the rows the generator
    feeds the transformer (pushed as they arrive from the recording's start), and only
    with the option on."""
    pytest.importorskip("torch")
    from dataclasses import replace
    from types import SimpleNamespace

    from dyadbot.errors import InputError
    from dyadbot.training.data import Segment
    from dyadbot.training.train_transformer import speaker_rows, tokenize

    feats = extract_features(_voice(200, 0.3, seconds=4.0, seed=7), SR)  # brighter than the reference
    clip, n = SimpleNamespace(features=(feats,)), feats.n_frames
    seg = Segment(0, 0, n // 2, n)
    plain = stats.apply(feats)
    norm = VoiceNormaliser(stats)
    heard = np.concatenate([c + norm.push(c) for c in np.array_split(plain, 7)])
    np.testing.assert_allclose(speaker_rows(clip, 0, seg, stats, voice=True), heard[n // 2:], atol=1e-6)
    np.testing.assert_array_equal(speaker_rows(clip, 0, seg, stats), plain[n // 2:])
    assert np.abs(heard[n // 2:] - plain[n // 2:]).max() > 0.1  # the brighter voice was moved
    with pytest.raises(InputError, match="voice_normalise needs feature statistics with the voiced_mel"):
        tokenize([], [], {}, replace(stats, voiced_mel=None), ["mel"], None, 10, 8, 4, voice=True)
