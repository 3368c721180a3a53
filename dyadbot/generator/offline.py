"""Offline generation: a whole conversation → DyadMotion of both people."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dyadbot.audio import extract_features, load_audio
from dyadbot.blas_threads import capped
from dyadbot.generator.assemble import to_motion
from dyadbot.generator.conversation import Conversation, read_checked
from dyadbot.generator.engine import Engine, GenerationSettings, MotionWindow
from dyadbot.generator.features import normalise, person_features, speaking_flags
from dyadbot.generator.model import GeneratorModel
from dyadbot.generator.vad import VadSettings
from dyadbot.motion import DyadMotion


def style_vector(model: GeneratorModel, audio: str | os.PathLike) -> np.ndarray:
    """The clip-level style of a recording (its channel mix): the mean of the style
    encoder's sliding-window vectors. Passed as `GenerationSettings.style`, it moves the motion
    towards that style while the conversation's audio still drives the content and timing
    (emotion editing; `GenerationSettings.style_strength` and `style_guidance` say how far)."""
    read_checked(Path(audio))  # the same checks as a conversation file
    y, sr = load_audio(audio, sr=None)
    x = model.stats.apply(extract_features(y, sr, None, model.feature_config))
    mel = x[:, model.mel_columns]
    mel = np.concatenate([mel, np.repeat(mel[-1:], (-len(mel)) % model.window, axis=0)])
    style = model.run(model.manifest.transformer["graphs"]["style"], {"mel": mel[None]})[0]
    return style[0].mean(axis=0).astype(np.float32)


def generate(model: GeneratorModel, conv: Conversation,
             settings: GenerationSettings | None = None,
             progress: Callable[[int, int], None] | None = None,
             vad: VadSettings | None = None) -> DyadMotion:
    """Both people's motion for the whole conversation; `progress(step, steps)` is called
    after every window step."""
    settings = settings or GenerationSettings()
    with capped(model.threads):
        feats = person_features(conv, model)
        flags = speaking_flags(conv, feats, vad)
        x = normalise(model, feats)
        steps = -(-x.shape[1] // model.window)
        engine = Engine(model, settings,
                        progress=(lambda s: progress(s, steps)) if progress else None)
        windows = engine.push(x, flags) + engine.finish()
        return motion_of(windows, engine, conv, model, settings)


def motion_of(windows: list[MotionWindow], engine: Engine, conv: Conversation,
              model: GeneratorModel, settings: GenerationSettings) -> DyadMotion:
    feats = np.concatenate([w.features for w in windows], axis=1)
    speaking = np.concatenate([w.speaking for w in windows], axis=1)
    s = settings.sampling
    extra = (f", style from another clip, strength {settings.style_strength:g}, guidance "
             f"{settings.style_guidance:g}"
             if settings.style is not None else "")
    source = (f"dyadbot generate {conv.source} ({conv.kind}; model {model.description}; "
              f"seed {s.seed}, temperature {s.temperature:g}, top-k {s.top_k}{extra})")
    return to_motion(feats, speaking, engine.spans, conv.names, model.fps, source)


def with_style(settings: GenerationSettings, style: np.ndarray | None) -> GenerationSettings:
    return settings if style is None else dataclasses.replace(settings, style=style)
