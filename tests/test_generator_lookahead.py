"""A model whose steps are answered before their audio ends (negative look-ahead, for live
use): generation offline, streamed and live, and the latency it saves. The model is the
tiny fixture's tokenizers and face regressor with a transformer trained for a few steps at
audio_lookahead = -2."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from engine_helpers import whole_and_chunked
from live_helpers import SR, conversation

from dyadbot.generator import (
    GenerationSettings,
    SamplingSettings,
    load_model,
)
from dyadbot.live.generator import LiveGenerator


@pytest.fixture(scope="module")
def models(tiny_model, tmp_path_factory):
    torch = pytest.importorskip("torch")
    from dyadbot.modelformat.parts import TOKEN_ORDER
    from dyadbot.training.config import load_config
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.loop import LoopSettings
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_transformer import run

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("early")
    cfg = load_config("tiny", ["transformer.optim.steps=10", "transformer.block_size=40",
                               "transformer.audio_lookahead=-2", "log_every=10",
                               "val_every=30", "ckpt_every=30"])
    runs = [tiny_model / s for s in TOKEN_ORDER]
    run(cfg, toy_clips(3, 6.0, seed=5, audio=True), root / "transformer",
        LoopSettings.of(cfg, progress=False), vq_paths={s: tiny_model / s for s in TOKEN_ORDER})
    export_model_dir([*runs, tiny_model / "face", root / "transformer"], root / "model")
    return load_model(tiny_model / "model"), load_model(root / "model")


def test_a_lookahead_below_minus_one_step_is_refused():
    from dyadbot.training.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="at most one step before"):
        load_config("tiny", ["transformer.audio_lookahead=-5"])


def test_streamed_equals_offline(models, tmp_path):
    _, early = models
    assert early.chain.lookahead_frames == -2
    sf.write(tmp_path / "two.wav", conversation(4.0, [(0, 0.2, 1.8), (1, 2.1, 3.8)]).T, SR)
    whole, got = whole_and_chunked(early, tmp_path / "two.wav", GenerationSettings(SamplingSettings(seed=2)))
    assert got.shape == whole.shape and np.abs(got - whole).max() < 1e-5


def test_live_answers_two_frames_sooner_and_gives_every_frame(models):
    late, early = models
    audio = conversation(3.0, [(0, 0.2, 2.8)])
    budgets = []
    for model in (late, early):
        g = LiveGenerator(model, GenerationSettings(SamplingSettings(seed=0)), sr=SR)
        wins = []
        for k in range(0, audio.shape[1], 160):
            wins += g.push(audio[:, k:k + 160])[0]
        wins += g.finish()
        frames = np.concatenate([w.features for w in wins], axis=1)
        # every frame of the 3 s; an early model has also answered the frames its last step
        # spans past the end of the audio (made before the audio was known to end)
        early_by = max(0, -model.chain.lookahead_frames)
        assert 90 <= frames.shape[1] <= 90 + early_by and np.all(np.isfinite(frames))
        budgets.append((g.budget.playout_s, g.needed(3)))
    (late_s, late_n), (early_s, early_n) = budgets
    shift = late.chain.lookahead_frames - early.chain.lookahead_frames  # 4 - (-2) frames
    assert early_s == pytest.approx(late_s - shift / 30)
    assert late_n - early_n == pytest.approx(shift * SR / 30, abs=1)


def test_the_shipped_live_model_answers_early_with_the_default_models_tokenizers():
    """`dyadbot live` defaults to dyadbot/models/live (decision 24): its playout structure is
    6 frames (200 ms) shorter than the offline default's, and it decodes the same codes
    into the same motion (one set of tokenizers, face regressor and feature statistics)."""
    from pathlib import Path

    from dyadbot.cli.live_commands import DEFAULT_MODEL

    root = Path(__file__).resolve().parents[1] / "dyadbot" / "models"
    assert root / "live" == DEFAULT_MODEL
    offline, live = load_model(root / "default"), load_model(root / "live")
    assert live.chain.lookahead_frames == -2 and offline.chain.lookahead_frames == 4
    budgets = [LiveGenerator(m, GenerationSettings(), sr=SR).budget.playout_s for m in (offline, live)]
    assert budgets[0] - budgets[1] == pytest.approx(6 / 30)
    for name in ("streams", "codebook_sizes", "face", "feature_normalisation"):
        assert getattr(live.manifest, name) == getattr(offline.manifest, name), name
