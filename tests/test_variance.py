"""Variance restoration (dyadbot.generator.variance, `dyadbot variance`): generated motion
gets the spread the calibration measured, per role, and nothing else changes."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from dyadbot.cli.main import main
from dyadbot.errors import InputError
from dyadbot.generator import Engine, GenerationSettings, generate, load_conversation, load_model
from dyadbot.generator.features import normalise, person_features, speaking_flags
from dyadbot.generator.variance import MIN_FRAMES, VarianceMeter, from_manifest

SPANS = {"body": (0, 3), "hands": (3, 5), "face": (5, 6)}


def _section(gain_s: float, gain_l: float, centre: float = 0.0) -> dict:
    streams = {}
    for role, g in (("speaker", gain_s), ("listener", gain_l)):
        for part, (a, b) in (("body", (0, 3)), ("hands", (3, 5))):
            streams[f"{role}_{part}"] = {"centre": [centre] * (b - a), "gain": [g] * (b - a)}
    return {"streams": streams}


def test_each_role_gets_its_own_gain_and_the_face_none():
    v = from_manifest(_section(2.0, 3.0, centre=0.5), SPANS, 6)
    x = np.ones((2, 4, 6), np.float32)
    speaker = np.array([0, 0, 1, 1])  # A speaks, then B
    y = v.apply(x, speaker)
    # deviation 0.5 from the centre: ×2 while speaking, ×3 while listening
    assert np.allclose(y[0, :2, :5], 1.5) and np.allclose(y[0, 2:, :5], 2.0)
    assert np.allclose(y[1, :2, :5], 2.0) and np.allclose(y[1, 2:, :5], 1.5)
    assert np.array_equal(y[:, :, 5], x[:, :, 5])  # jaw and expressions untouched
    assert np.array_equal(x, np.ones((2, 4, 6), np.float32))  # the input is not modified


def test_a_section_that_does_not_fit_the_model_is_refused():
    assert from_manifest(None, SPANS, 6) is None
    bad = _section(2.0, 2.0)
    bad["streams"]["speaker_body"]["gain"] = [2.0, 2.0]  # 2 values for 3 columns
    with pytest.raises(InputError, match="speaker_body"):
        from_manifest(bad, SPANS, 6)
    bad = _section(2.0, 2.0)
    bad["streams"]["listener_hands"]["gain"] = [0.0, 1.0]
    with pytest.raises(InputError, match="non-positive"):
        from_manifest(bad, SPANS, 6)


def test_gains_restore_a_known_shrinkage_within_the_cap():
    rng = np.random.default_rng(0)
    n = 2 * MIN_FRAMES
    real = rng.normal(size=(2, n, 5))
    gen = real.copy()
    gen[:, :, 0] *= 0.5  # shrunk to half: gain 2
    gen[:, :, 1] *= 0.1  # shrunk to a tenth: gain 10, capped at 4
    gen[:, :, 2] *= 2.0  # moves more than real: never damped (gain 1)
    meter = VarianceMeter({"body": (0, 3), "hands": (3, 5)})
    meter.add(gen, real, np.repeat([0, 1], n // 2))
    s = meter.section(4.0, "test", 1)
    for role in ("speaker", "listener"):
        g = s["streams"][f"{role}_body"]["gain"]
        assert g[0] == pytest.approx(2.0, rel=0.02) and g[1] == 4.0 and g[2] == 1.0
        assert s["streams"][f"{role}_hands"]["gain"] == pytest.approx([1.0, 1.0], abs=1e-6)
        assert s["report"][f"{role}_body"]["capped_columns"] == 1
    short = VarianceMeter({"body": (0, 3), "hands": (3, 5)})
    short.add(gen[:, :50], real[:, :50], np.zeros(50, int))
    with pytest.raises(InputError, match="at least"):
        short.section(4.0, "test", 1)


@pytest.fixture(scope="module")
def calib_corpus(tmp_path_factory):
    """Two 10 s clips of the synthetic corpus (espeak-ng), a seed no model here trained on."""
    out = tmp_path_factory.mktemp("calib") / "corpus"
    assert main(["corpus", "synth", "--hours", str(20 / 3600), "--clip-seconds", "10",
                 "--seed", "7", "-o", str(out), "--quiet"]) == 0
    return out


def test_variance_command_stores_gains_and_generation_uses_them(capsys, tmp_path, tiny_model,
                                                                 calib_corpus):
    model_dir = tmp_path / "model"
    shutil.copytree(tiny_model / "model", model_dir)
    wav = next(calib_corpus.glob("clip_*")) / "audio.wav"
    conv = load_conversation(wav)
    before = generate(load_model(model_dir), conv)

    assert main(["variance", str(model_dir), "--data", str(calib_corpus), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "speaker_body" in out and "wrote the variance gains" in out
    section = json.loads((model_dir / "manifest.json").read_text())["variance"]
    assert section["clips"] == 2 and set(section["streams"]) == {
        "speaker_body", "speaker_hands", "listener_body", "listener_hands"}

    model = load_model(model_dir)
    assert model.variance is not None
    after = generate(model, conv)
    off = generate(model, conv, GenerationSettings(variance=False))
    assert off.poses.tobytes() == before.poses.tobytes()  # switched off: as before
    assert after.poses.tobytes() != before.poses.tobytes()
    assert np.array_equal(after.expressions, before.expressions)  # the face is not touched
    # windowed input gives the whole-input motion with the gains on too
    feats = person_features(conv, model)
    x, flags = normalise(model, feats), speaking_flags(conv, feats)
    engine = Engine(model)
    ref = np.concatenate([w.features for w in engine.push(x, flags) + engine.finish()], axis=1)
    engine, out, n = Engine(model), [], x.shape[1]
    for a in range(0, n, 13):
        out += engine.push(x[:, a:a + 13], flags[:, a:a + 13])
    got = np.concatenate([w.features for w in out + engine.finish()], axis=1)
    # (graphs run on other window sizes round differently: the engine's own tolerance, 1e-5,
    # times the largest gain)
    assert got.shape == ref.shape and np.abs(got - ref).max() < 4e-5

    assert main(["variance", str(model_dir), "--remove"]) == 0
    assert "variance" not in json.loads((model_dir / "manifest.json").read_text())


def test_variance_command_bad_input_is_one_line(capsys, tmp_path, tiny_model):
    model_dir = tmp_path / "model"
    shutil.copytree(tiny_model / "model", model_dir)
    manifest = (model_dir / "manifest.json").read_bytes()
    for argv, msg in ((["--data", str(tmp_path / "nowhere")], "no such corpus folder"),
                      ([], "--data"), (["--data", str(tmp_path), "--cap", "0.5"], "--cap")):
        assert main(["variance", str(model_dir), *argv]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1
    assert (model_dir / "manifest.json").read_bytes() == manifest  # nothing half-written
    assert main(["variance", str(tmp_path / "no_model"), "--remove"]) == 2
