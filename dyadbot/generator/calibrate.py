"""`dyadbot variance`: measure a model's variance gains on clips with known motion.

    section = calibrate(model, "calib_corpus", cap=4.0)   # → manifest "variance" section

Generates both people from each clip's own audio (the model's default settings, variance
restoration off) and compares the spread of every body and hand feature column with the
clip's real motion, per role (`dyadbot.generator.variance`). Use clips the model was not
trained on (a corpus of another seed); calibrating on the evaluation set would flatter it.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dyadbot.corpus.dataset import LoadReport, iter_clips
from dyadbot.errors import InputError
from dyadbot.generator.conversation import load_conversation
from dyadbot.generator.engine import Engine, GenerationSettings
from dyadbot.generator.features import normalise, person_features, speaking_flags
from dyadbot.generator.model import GeneratorModel, part_spans
from dyadbot.generator.variance import DEFAULT_CAP, VarianceMeter
from dyadbot.modelformat.parts import part_features


def calibrate(model: GeneratorModel, data: str | os.PathLike, cap: float = DEFAULT_CAP,
              max_clips: int | None = None, settings: GenerationSettings | None = None,
              progress: Callable[[str], None] | None = None) -> dict:
    """The manifest `variance` section measured on the two-person clips of `data`."""
    root = Path(data)
    report = LoadReport()
    clips = [c for c in iter_clips(root, report=report) if c.has_listener]
    if not clips:
        why = f" ({report.reasons[0]})" if report.reasons else ""
        raise InputError(f"--data {root}: no two-person clip folder (motion.npz + audio.wav + "
                         f"words.json){why}; give a corpus made by `dyadbot corpus synth`")
    clips = clips[:max_clips] if max_clips else clips
    settings = dataclasses.replace(settings or GenerationSettings(), variance=False)
    spans = {k: v for k, v in part_spans(model.stream_dims).items() if k in ("body", "hands")}
    end = spans["hands"][1]
    meter = VarianceMeter(spans)
    for clip in clips:
        conv = load_conversation(clip.folder / "audio.wav")
        feats = person_features(conv, model)
        engine = Engine(model, settings)
        windows = engine.push(normalise(model, feats), speaking_flags(conv, feats))
        windows += engine.finish()
        gen = np.concatenate([w.features for w in windows], axis=1)[:, :, :end]
        speaker = np.concatenate([w.speaker for w in windows])
        real = np.stack([np.concatenate(
            [part_features(clip.motion.poses[p], None, part, model.n_expr) for part in spans],
            axis=1) for p in range(2)])
        meter.add(gen, real, speaker)
        if progress:
            progress(clip.name)
    s = settings.sampling
    source = (f"{len(clips)} clip(s) of {_corpus_name(root)} (sampling seed {s.seed}, "
              f"temperature {s.temperature:g}, top-k {s.top_k})")
    return meter.section(cap, source, len(clips))


def _corpus_name(root: Path) -> str:
    """'synthetic corpus seed S (H h)' from corpus.json, else the folder's name."""
    try:
        info = json.loads((root / "corpus.json").read_text(encoding="utf-8"))
        return f"the synthetic corpus of seed {int(info['seed'])} ({float(info['hours']):g} h)"
    except (OSError, ValueError, KeyError, TypeError):
        return f"folder {root.name}"
