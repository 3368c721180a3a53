"""The shared loop: bit-for-bit resume, face training, run folders, configs and the CLI."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dyadbot.cli.main import main  # noqa: E402
from dyadbot.errors import InputError  # noqa: E402
from dyadbot.training import checkpoint as ck  # noqa: E402
from dyadbot.training.config import ConfigError, load_config  # noqa: E402
from dyadbot.training.curves import read_curve  # noqa: E402
from dyadbot.training.loop import LoopSettings, train  # noqa: E402
from dyadbot.training.toy import toy_clips, write_toy_corpus  # noqa: E402
from dyadbot.training.train_face import face_task  # noqa: E402
from dyadbot.training.train_vqvae import vqvae_task  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def clips():
    return toy_clips(4, 6.0, seed=20, audio=True)


def _state(model) -> dict:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def _token_task(cfg):
    """The tiny chain transformer (dropout on) on random token clips."""
    from dyadbot.training.train_transformer import TokenClip, chain_config, token_task

    mcfg = chain_config(cfg, feature_dim=6, n_identities=2, codebook_size=8, n_mels=5)
    rng = np.random.default_rng(0)
    data = [TokenClip(rng.integers(0, 8, (12, 5)), rng.normal(size=(48, 6)).astype(np.float32),
                      rng.normal(size=(48, 5)).astype(np.float32), 1, 2) for _ in range(3)]
    return token_task(mcfg, cfg.transformer.optim, data, data[:1])


@pytest.mark.parametrize("kind", ["vqvae", "face", "transformer"])
def test_resume_continues_bit_for_bit(kind, clips, tmp_path):
    cfg = load_config("tiny", ["ckpt_every=20", "log_every=5", "val_every=10",
                               "vq.optim.steps=40", "face.optim.steps=40", "vq.dead_after=3",
                               "transformer.optim.steps=40"])

    def task():
        if kind == "transformer":
            return _token_task(cfg)
        return vqvae_task(cfg, clips, "listener_hands") if kind == "vqvae" else face_task(cfg, clips)

    settings = LoopSettings.of(cfg, progress=False)
    straight = train(task(), tmp_path / "a", settings)
    # a second run that stopped at step 20: its checkpoint, then --resume
    (tmp_path / "b" / "checkpoints").mkdir(parents=True)
    shutil.copy(tmp_path / "a" / "checkpoints" / "step_0000020.pt", tmp_path / "b" / "checkpoints")
    resumed = train(task(), tmp_path / "b", settings, resume=True)
    a, b = _state(straight.model), _state(resumed.model)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    if kind == "vqvae":
        assert int(b["quantizer.total_resets"]) > 0  # RNG-driven resets happened and matched
    c = ck.load(tmp_path / "b")
    assert c.step == 40 and c.optimizer and c.scheduler and c.rng
    assert [r["step"] for r in read_curve(tmp_path / "b" / "train.csv")] == [25, 30, 35, 40]


def test_resumed_run_after_a_real_stop(clips, tmp_path):
    """Train 20 steps as a complete run, then --resume with a longer horizon."""
    cfg = load_config("tiny", ["vq.optim.steps=20", "ckpt_every=10"])
    settings = LoopSettings.of(cfg, progress=False)
    train(vqvae_task(cfg, clips, "speaker_body"), tmp_path, settings)
    with pytest.raises(InputError, match="--resume"):
        train(vqvae_task(cfg, clips, "speaker_body"), tmp_path, settings)
    cfg2 = load_config("tiny", ["vq.optim.steps=30", "ckpt_every=10"])
    out = train(vqvae_task(cfg2, clips, "speaker_body"), tmp_path, settings, resume=True)
    assert out.step == 30 and ck.load(tmp_path).step == 30
    assert len(ck.all_checkpoints(tmp_path)) <= cfg.keep_checkpoints


def test_face_regressor_learns_jaw_from_audio(clips, tmp_path):
    cfg = load_config("tiny", ["face.optim.steps=300", "val_every=150", "ckpt_every=300"])
    res = train(face_task(cfg, clips), tmp_path, LoopSettings.of(cfg, progress=False))
    rows = read_curve(tmp_path / "train.csv")
    assert np.mean([r["loss"] for r in rows[-3:]]) < 0.8 * np.mean([r["loss"] for r in rows[:3]])
    assert res.val["val_rec_l1"] < 0.9 * res.val["val_mean_face_l1"], res.val
    meta = ck.load(tmp_path).meta
    assert meta["identities"] and meta["feature_stats"]["format"].startswith("dyadbot.feature_stats")


def test_config_files_and_errors(tmp_path):
    good = tmp_path / "c.toml"
    good.write_text('preset = "tiny"\nablation = "split"\n[vq.optim]\nsteps = 7\n')
    cfg = load_config(good, ["seed=3"])
    assert (cfg.preset, cfg.ablation, cfg.vq.optim.steps, cfg.seed) == ("tiny", "split", 7, 3)
    j = tmp_path / "c.json"
    j.write_text('{"transformer": {"n_layers": 3}}')
    assert load_config(j).transformer.n_layers == 3
    p = load_config("paper")
    assert (p.transformer.n_layers, p.transformer.n_heads, p.transformer.block_size,
            p.vq.codebook_size) == (9, 16, 376, 2048)
    for text, match in [("[vq]\nwindwo = 4\n", "unknown key 'vq.windwo'"),
                        ("[vq]\nwindow = 3\n", "power of two"),
                        ('ablation = "nope"\n', "no-chain"),
                        ("[transformer]\nn_heads = 7\n", "divisible"),
                        ("[vq.optim]\nlr = 'fast'\n", "must be float"),
                        ("vq = 3\n", "table"),
                        ("[vq\n", "not valid TOML")]:
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=match) as e:
            load_config(bad)
        assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="no such config file; give a preset"):
        load_config("huge")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return write_toy_corpus(tmp_path_factory.mktemp("corpus"), n=3, seconds=6.0, seed=30)


def test_cli_bad_config_is_one_line_exit_2(corpus, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vq]\ncodebook_size = -1\n")
    rc = main(["train", "vqvae", "--stream", "speaker_body", "--config", str(bad),
               "--data", str(corpus), "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert "codebook_size" in err and not (tmp_path / "run").exists()
    rc = main(["train", "face", "--config", "tiny", "--set", "face.kernel=4", "--data",
               str(corpus), "-o", str(tmp_path / "run")])
    assert rc == 2 and "face.kernel" in capsys.readouterr().err


def test_cli_train_vqvae_and_face(corpus, tmp_path, capsys):
    rc = main(["train", "vqvae", "--stream", "listener_body", "--config", "tiny", "--data",
               str(corpus), "-o", str(tmp_path / "vq"), "--steps", "12", "--no-progress"])
    assert rc == 0 and ck.load(tmp_path / "vq").step == 12
    rc = main(["train", "vqvae", "--stream", "listener_body", "--config", "tiny", "--data",
               str(corpus), "-o", str(tmp_path / "vq"), "--steps", "12", "--no-progress"])
    assert rc == 2 and "--resume" in capsys.readouterr().err
    rc = main(["train", "face", "--config", "tiny", "--data", str(corpus), "-o",
               str(tmp_path / "face"), "--steps", "12", "--no-progress",
               "--feature-cache", str(tmp_path / "cache")])
    assert rc == 0 and ck.load(tmp_path / "face").kind == "face"
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 6  # 3 clips × 2 people
    assert (tmp_path / "face" / "loss.png").is_file() and (tmp_path / "face" / "meta.json").is_file()


def test_cli_without_torch_says_what_to_install(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "torch" else real(name, *a))
    rc = main(["train", "face", "--data", str(tmp_path), "-o", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'dyadbot[train]'" in err and err.count("\n") == 1


def _break_clips(corpus, root):
    """A copy of `corpus` plus one clip each that is missing a file, silent, mono, too short
    or unreadable."""
    import soundfile as sf

    shutil.copytree(corpus, root)
    good = root / "clip000"
    for name in ("x_missing", "x_silent", "x_mono", "x_short", "x_junk"):
        shutil.copytree(good, root / name)
    y, sr = sf.read(good / "audio.wav")
    (root / "x_missing" / "audio.wav").unlink()
    sf.write(root / "x_silent" / "audio.wav", np.zeros_like(y), sr)
    sf.write(root / "x_mono" / "audio.wav", y[:, 0], sr)
    sf.write(root / "x_short" / "audio.wav", y[: len(y) - sr], sr)
    (root / "x_junk" / "motion.npz").write_bytes(b"junk")
    return {"x_missing": "missing audio.wav", "x_silent": "silent", "x_mono": "mono",
            "x_short": "differ by", "x_junk": "motion.npz"}


@pytest.mark.parametrize("model", ["vqvae", "face"])
def test_cli_skips_each_bad_clip_with_one_note_and_a_count(model, corpus, tmp_path, capsys):
    reasons = _break_clips(corpus, tmp_path / "c")
    extra = ["--stream", "speaker_body"] if model == "vqvae" else []
    rc = main(["train", model, *extra, "--config", "tiny", "--data", str(tmp_path / "c"),
               "-o", str(tmp_path / "run"), "--steps", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0, err
    notes = [line for line in err.splitlines() if line.startswith("note: ")]
    for name, why in reasons.items():
        assert sum(name in n and why in n for n in notes) == 1, (name, notes)
    assert sum("skipped 5 of 8 clip(s); used 3" in n for n in notes) == 1, notes
    assert len(notes) == 6 and "Traceback" not in err
    assert ck.load(tmp_path / "run").meta["data"]["clips"] == 3


def test_no_usable_clip_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "c" / "empty").mkdir(parents=True)
    rc = main(["train", "face", "--config", "tiny", "--data", str(tmp_path / "c"),
               "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2 and err.splitlines()[-1].startswith("error: ") and "none of the 1" in err
    assert not (tmp_path / "run").exists()


@pytest.mark.beat2
def test_cli_trains_speaker_streams_on_beat2(beat2_npz, tmp_path, capsys):
    rc = main(["train", "vqvae", "--stream", "all", "--config", "tiny", "--data",
               str(beat2_npz.parent), "-o", str(tmp_path / "vq"), "--steps", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "speaker-only data" in err
    assert sorted(p.name for p in (tmp_path / "vq").iterdir()) == ["speaker_body", "speaker_hands"]
    assert ck.load(tmp_path / "vq" / "speaker_body").meta["data"]["dyadic_clips"] == 0
