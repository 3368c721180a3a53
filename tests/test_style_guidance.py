"""Emotion editing with style guidance: codes drawn from own + g · (styled − own) logits, and
the style input moved own + a · (style − own) (docs/generator.md, "Emotion editing")."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from engine_helpers import whole_and_chunked

from dyadbot.cli.main import main
from dyadbot.generator import (
    GenerationSettings,
    SamplingSettings,
    Streamer,
    generate,
    load_conversation,
    load_model,
    style_vector,
)
from dyadbot.training.toy import SR, toy_motion


@pytest.fixture(scope="module")
def model(tiny_model):
    return load_model(tiny_model / "model")


@pytest.fixture(scope="module")
def wavs(tmp_path_factory):
    """A 10 s toy conversation, and another recording whose style the edit takes."""
    folder = tmp_path_factory.mktemp("guidance")
    _, conv = toy_motion(10.0, seed=11)
    _, other = toy_motion(5.0, seed=21)
    sf.write(folder / "conv.wav", conv.T, SR)
    sf.write(folder / "other.wav", (other[0] * 3).T, SR)
    return folder / "conv.wav", folder / "other.wav"


def _settings(seed=2, **kw) -> GenerationSettings:
    return GenerationSettings(SamplingSettings(1.0, 0, seed), **kw)


def test_guidance_zero_is_no_edit_and_other_guidances_edit(model, wavs):
    conv_wav, other_wav = wavs
    conv = load_conversation(conv_wav)
    style = style_vector(model, other_wav)
    plain = generate(model, conv, _settings())
    none = generate(model, conv, _settings(style=style, style_guidance=0.0))
    # own + 0 · (styled − own): the own branch is the plain path, draw for draw
    for a in ("poses", "expressions", "speaking"):
        np.testing.assert_array_equal(getattr(none, a), getattr(plain, a))
    alone = generate(model, conv, _settings(style=style, style_guidance=1.0))
    pushed = generate(model, conv, _settings(style=style, style_guidance=3.0))
    for edited in (alone, pushed):
        assert np.array_equal(edited.speaking, plain.speaking)  # timing stays the conversation's
        assert np.abs(edited.poses - plain.poses).max() > 1e-4
    assert np.abs(pushed.poses - alone.poses).max() > 1e-4


def test_style_strength_moves_the_style_input_away_from_the_conversations_own(model, wavs,
                                                                             monkeypatch):
    conv = load_conversation(wavs[0])
    style = style_vector(model, wavs[1])
    plain = generate(model, conv, _settings())
    none = generate(model, conv, _settings(style=style, style_strength=0.0))
    for a in ("poses", "expressions", "speaking"):  # own + 0 · (style − own): no edit
        np.testing.assert_array_equal(getattr(none, a), getattr(plain, a))
    graphs = model.manifest.transformer["graphs"]
    seen: dict[str, list[np.ndarray]] = {"own": [], "fed": []}
    run = model.run

    def spy(graph, feeds):
        out = run(graph, feeds)
        if graph == graphs["style"]:
            seen["own"].append(out[0])
        elif graph == graphs["audio"]:
            seen["fed"].append(feeds["style"])
        return out

    monkeypatch.setattr(model, "run", spy)
    generate(model, conv, _settings(style=style, style_guidance=1.0, style_strength=6.0))
    own, fed = seen["own"], seen["fed"]
    assert len(own) == len(fed) > 0  # one branch (guidance 1): the moved style alone
    for o, f in zip(own, fed, strict=True):
        np.testing.assert_allclose(f, o + 6.0 * (style[None, None] - o), rtol=1e-5, atol=1e-5)


def test_guidance_is_ignored_without_a_style(model, wavs):
    conv = load_conversation(wavs[0])
    a = generate(model, conv, _settings(style_guidance=5.0))
    b = generate(model, conv, _settings(style_guidance=1.0))
    np.testing.assert_array_equal(a.poses, b.poses)


def test_guided_steps_pushed_in_any_chunks_equal_offline(model, wavs):
    """The engine fed its features a few frames at a time gives the offline motion: both
    branches see the same conditioning whatever the chunking (role swaps and cache resets
    included: 10 s is several cache blocks)."""
    st = _settings(seed=4, style=style_vector(model, wavs[1]), style_guidance=3.0)
    whole, got = whole_and_chunked(model, wavs[0], st)
    assert got.shape == whole.shape and np.abs(got - whole).max() < 1e-5


def test_guidance_out_of_range_is_refused(model):
    with pytest.raises(ValueError, match="style guidance must be within 0–10, got 11"):
        Streamer(model, _settings(style=np.zeros(model.chain.style_dim, np.float32),
                                  style_guidance=11.0))


@pytest.mark.parametrize("extra, message", [
    (["--style-guidance", "2"], "--style-guidance needs --style-from WAV"),
    (["--style-from", "OTHER", "--style-guidance", "-1"], "--style-guidance must be within 0–10"),
    (["--style-strength", "2"], "--style-strength needs --style-from WAV"),
    (["--style-from", "OTHER", "--style-strength", "11"], "--style-strength must be within 0–10"),
])
def test_cli_refuses_a_bad_style_guidance(capsys, tmp_path, tiny_model, wavs, extra, message):
    out = tmp_path / "m.npz"
    argv = ["generate", str(wavs[0]), "-o", str(out), "--model", str(tiny_model / "model"),
            *[str(wavs[1]) if a == "OTHER" else a for a in extra]]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
