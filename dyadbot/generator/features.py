"""Both people's audio features for the model: extraction, normalisation, speaking flags."""

from __future__ import annotations

import dataclasses

import numpy as np

from dyadbot.audio import AudioFeatures, extract_features, text_frames
from dyadbot.generator.conversation import Conversation
from dyadbot.generator.errors import ConversationError
from dyadbot.generator.model import GeneratorModel
from dyadbot.generator.vad import VadSettings, VoiceActivity


def person_features(conv: Conversation, model: GeneratorModel) -> tuple[AudioFeatures, AudioFeatures]:
    """Raw features of A and B (a mono recording is analysed once; each keeps its own words)."""
    cfg = model.feature_config
    first = extract_features(conv.signals[0], conv.sr, conv.words[0], cfg)
    if not conv.shared:
        return first, extract_features(conv.signals[1], conv.sr, conv.words[1], cfg)
    text = text_frames(conv.words[1], first.n_frames, cfg.fps, None, cfg.text_dim)
    return first, dataclasses.replace(first, text=text.embedding, text_mask=text.mask)


def normalise(model: GeneratorModel, feats: tuple[AudioFeatures, AudioFeatures]) -> np.ndarray:
    """(2, T, D) features normalised with the model's statistics."""
    return np.stack([model.stats.apply(f) for f in feats])


def speaking_flags(conv: Conversation, feats: tuple[AudioFeatures, AudioFeatures],
                   vad: VadSettings | None = None) -> np.ndarray:
    """(2, T) who speaks when: the turns file, else voice activity per channel (mono without
    turns: A by voice activity, B never)."""
    given = conv.given_flags()
    if given is not None:
        flags = given
    else:
        energy = np.stack([f.energy[:, 0] for f in feats])
        voiced = np.stack([f.voiced[:, 0] for f in feats])
        if conv.shared:
            energy, voiced = energy[:1], voiced[:1]
        flags = VoiceActivity(energy.shape[0], vad).push(energy, voiced, final=True)
        if conv.shared:
            flags = np.concatenate([flags, np.zeros_like(flags)])
    if not flags.any():
        raise ConversationError(f"{conv.source}: no speech found ({_loudness(conv)}); give a "
                                "recording of the conversation, or a turns file (--turns)")
    return flags


QUIET_DBFS = -50.0  # below this RMS level a recording counts as silent or very quiet


def _loudness(conv: Conversation) -> str:
    """Why no speech was found: the recording is quiet, or it has sound but no voice in it."""
    rms = max(float(np.sqrt(np.vdot(s, s) / s.size)) if s.size else 0.0 for s in conv.signals)
    level = 20 * np.log10(rms) if rms > 0 else -np.inf
    if level < QUIET_DBFS:
        return "the recording is silent or very quiet"
    return (f"the recording has sound at {level:.0f} dBFS RMS but no voiced speech in it: noise, "
            "music or hum?")
