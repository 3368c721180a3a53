"""The whole training pipeline through the real CLI: corpus → VQ-VAEs → face → transformer → model dir."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")

from dyadbot.cli.main import main  # noqa: E402
from dyadbot.modelformat.manifest import Manifest  # noqa: E402
from dyadbot.modelformat.parts import TOKEN_ORDER, VQ_STREAMS  # noqa: E402

torch.set_num_threads(1)

SECTIONS = ("format", "format_version", "fps", "window", "n_expr", "token_layout",
            "codebook_sizes", "streams", "graphs", "feature_config", "feature_normalisation",
            "training", "face", "transformer")


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")
def test_corpus_to_model_dir_through_the_cli(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    steps = ["--steps", "30", "--no-progress"]
    cache = ["--feature-cache", "runs/features"]
    commands = [
        ["corpus", "synth", "--hours", "0.01", "--clip-seconds", "10", "--seed", "0", "-o",
         "corpus", "-q"],
        ["train", "vqvae", "--stream", "all", "--config", "tiny", "--data", "corpus", "-o",
         "runs/vq", *steps],
        ["train", "face", "--config", "tiny", "--data", "corpus", "-o", "runs/face", *steps, *cache],
        ["train", "transformer", "--config", "tiny", "--data", "corpus", "--vq", "runs/vq", "-o",
         "runs/transformer", *steps, *cache],
        ["export", "runs/vq", "runs/face", "runs/transformer", "-o", "model"],
    ]
    for args in commands:
        rc = main(args)
        assert rc == 0, (args, capsys.readouterr().err[-2000:])
    out = capsys.readouterr().out
    assert "transformer: step 30" in out and "wrote model/manifest.json" in out

    raw = json.loads((tmp_path / "model" / "manifest.json").read_text())
    assert [k for k in SECTIONS if k not in raw] == []
    m = Manifest.load(tmp_path / "model")  # also checks every graph file exists
    assert m.fps == 30.0 and m.window == 4
    assert m.token_layout["order"] == list(TOKEN_ORDER)
    assert set(m.codebook_sizes) == set(VQ_STREAMS)
    assert m.transformer["codebook_sizes"] == {s: m.codebook_sizes[s] for s in TOKEN_ORDER}
    stats = m.feature_normalisation
    assert stats["format"].startswith("dyadbot.feature_stats") and len(stats["mean"]) == len(stats["std"])
    assert m.feature_config["fps"] == 30.0
    names = {*(f"vq_{s}_{p}" for s in VQ_STREAMS for p in ("encoder", "decoder")),
             "face_regressor", "style_encoder", "audio_encoder", "transformer_step"}
    assert set(m.graphs) == names
    for name, g in m.graphs.items():
        assert g["parity_max_abs"] <= 1e-4, name
        sess = ort.InferenceSession(str(tmp_path / "model" / g["file"]),
                                    providers=["CPUExecutionProvider"])
        assert {i.name for i in sess.get_inputs()} == set(g["inputs"]), name
    train = m.training
    assert set(train["checkpoints"]) == {*(f"vqvae:{s}" for s in VQ_STREAMS), "face:speaker_face",
                                         "transformer"}
    for name, data in train["data"].items():
        assert data["source"] == "corpus" and data["clips"] == 4 and data["hours"] > 0, name
    assert np.isfinite(train["metrics"]["transformer"]["val_loss"])
    assert "val_rec_l1" in train["metrics"]["vqvae:speaker_body"]


def test_export_refuses_vq_runs_the_transformer_was_not_trained_on(tiny_model, tmp_path):
    """The session's tiny model (conftest: VQ-VAEs and a transformer trained on their codes)
    with its speaker_hands VQ-VAE swapped for one trained on the same clips with another
    seed, or left out."""
    from dyadbot.errors import InputError
    from dyadbot.training.config import load_config
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_vqvae import vqvae_task

    runs = {s: tiny_model / s for s in TOKEN_ORDER}
    other = load_config("tiny", ["vq.optim.steps=2", "seed=1"])
    train(vqvae_task(other, toy_clips(3, 6.0, seed=5, audio=True), "speaker_hands"), tmp_path / "other",
          LoopSettings.of(other, progress=False))
    swapped = [*(runs[s] for s in TOKEN_ORDER if s != "speaker_hands"), tmp_path / "other"]
    with pytest.raises(InputError, match="trained on the codes of the speaker_hands"):
        export_model_dir([*swapped, tiny_model / "transformer"], tmp_path / "model")
    with pytest.raises(InputError, match="needs the speaker_hands VQ-VAE"):
        export_model_dir([*swapped[:-1], tiny_model / "transformer"], tmp_path / "model")
    assert not (tmp_path / "model").exists()
