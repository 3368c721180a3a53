"""Feeding the generator's engine: a whole conversation at once, or a few frames at a time."""

from __future__ import annotations

import numpy as np

from dyadbot.generator import Engine, GenerationSettings, GeneratorModel, load_conversation
from dyadbot.generator.features import normalise, person_features, speaking_flags


def whole_and_chunked(model: GeneratorModel, wav, settings: GenerationSettings,
                      seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(2, T, D) motion features of the conversation in `wav`, pushed whole and pushed in
    random chunks of 1–18 frames (features and flags together)."""
    conv = load_conversation(wav)
    feats = person_features(conv, model)
    flags, x = speaking_flags(conv, feats), normalise(model, feats)
    e = Engine(model, settings)
    whole = np.concatenate([w.features for w in e.push(x, flags) + e.finish()], axis=1)
    e, out, rng, i = Engine(model, settings), [], np.random.default_rng(seed), 0
    while i < x.shape[1]:
        j = min(x.shape[1], i + int(rng.integers(1, 19)))
        out += e.push(x[:, i:j], flags[:, i:j])
        i = j
    return whole, np.concatenate([w.features for w in out + e.finish()], axis=1)
