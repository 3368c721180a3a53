"""Test helpers for models trained in a test: a toy conversation file, and the onnxruntime
chain run beside its torch reference on the same conditioning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import soundfile as sf


def toy_conversation_wav(folder: Path, seconds: float, seed: int) -> Path:
    """A toy two-person conversation (`dyadbot.training.toy`) written as folder/conv.wav."""
    from dyadbot.training.toy import toy_motion

    _, audio = toy_motion(seconds, seed=seed)
    path = folder / "conv.wav"
    sf.write(path, audio.T, 16000)
    return path


def greedy_runtime_and_reference(model, run_dir: Path, wav: Path):
    """One cache block of `wav`'s conditioning (person A speaking) drawn greedily by the
    onnxruntime chain of `model` and by the torch reference in `run_dir`.

    Returns (runtime codes, reference codes, reference's stepped logits, reference's
    full-pass logits of its own codes, the reference model)."""
    import torch

    from dyadbot.generator import SamplingSettings, load_conversation
    from dyadbot.generator.chain import ChainSampler
    from dyadbot.generator.features import normalise, person_features
    from dyadbot.training.sampling import SamplingConfig, run_schedule
    from dyadbot.training.train_transformer import load_transformer

    ref, _ = load_transformer(run_dir)
    x = normalise(model, person_features(load_conversation(wav), model))
    steps = model.chain.block_steps
    feats = x[:1, : 4 * steps]
    style = model.run("style_encoder", {"mel": feats[:, :, model.mel_columns]})[0]
    cond = model.run("audio_encoder", {"features": feats[:, :, model.cond_columns],
                                        "style": style, "speaker_id": np.zeros(1, np.int64),
                                        "listener_id": np.zeros(1, np.int64)})[0]
    want, stepped = run_schedule(ref, torch.from_numpy(cond), cfg=SamplingConfig(temperature=0))
    sampler = ChainSampler(model, SamplingSettings(0.0, 0, 0), overlap=2)
    got = np.stack([sampler.step(cond[0, t]) for t in range(steps)])
    with torch.no_grad():
        full = ref.logits(want, torch.from_numpy(cond))
    return got, want, stepped, full, ref
