"""A stereo file whose two channels carry the same voice is read as one voice (like mono).

Speech is made by espeak-ng at test time (skipped when it is absent); the BEAT2 check reads
the real mono recording kept outside the project in ../shared/data/beat2_scott and skips when
it is absent. Figures and the threshold: docs/generator.md, "Inputs".
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from beat2_data import BEAT2_WAV
from scipy.signal import butter, sosfilt

from dyadbot.audio import resample
from dyadbot.cli.main import main
from dyadbot.generator import load_conversation
from dyadbot.generator.conversation import SAME_VOICE_MIN_R, channel_similarity

EXAMPLE = Path(__file__).resolve().parents[1] / "dyadbot" / "examples" / "conversation.wav"
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "dyadbot" / "models" / "default"
RATES = [16000, 22050, 44100, 48000]
TEXT_A = ("Well, I think the main thing about this project is that we wanted the robots to "
          "feel like they were really listening. When someone talks to you, you nod, you look "
          "at them, and you wait for your turn.")
TEXT_B = ("Right, and the hard part was always the timing. If the robot nods too early it looks "
          "fake, and if it waits too long it looks bored, so we measured it and tuned it.")


def _espeak(tmp: Path, voice: str, text: str) -> tuple[np.ndarray, int]:
    """One espeak-ng utterance as (samples, rate)."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        pytest.skip("espeak-ng is not installed: these tests need it to make speech")
    path = tmp / f"{voice.replace('+', '_')}.wav"
    subprocess.run([exe, "-v", voice, "-w", str(path), text], check=True, capture_output=True)
    data, rate = sf.read(path, dtype="float32")
    return data, rate


@pytest.fixture(scope="module")
def voices(tmp_path_factory) -> tuple[np.ndarray, np.ndarray, int]:
    """Two different espeak-ng voices (male en-us+m3, female en-gb+f2) at espeak's rate."""
    tmp = tmp_path_factory.mktemp("espeak")
    a, rate = _espeak(tmp, "en-us+m3", TEXT_A)
    b, rate_b = _espeak(tmp, "en-gb+f2", TEXT_B)
    assert rate == rate_b
    return a, b, rate


def _write(path: Path, left: np.ndarray, right: np.ndarray, rate: int) -> Path:
    n = min(left.size, right.size)
    sf.write(path, np.stack([left[:n], right[:n]]).T, rate, subtype="FLOAT")
    return path


def _delay(x: np.ndarray, k: int) -> np.ndarray:
    return np.concatenate([np.zeros(k, x.dtype), x[:x.size - k]])


def _low_pass(x: np.ndarray, rate: int, cutoff: float) -> np.ndarray:
    return sosfilt(butter(6, cutoff, fs=rate, output="sos"), x).astype(np.float32)


def _two_voice_turns(a: np.ndarray, b: np.ndarray, rate: int, bleed_db: float | None):
    """(left, right): A and B take six turns each with 0.3 s overlaps; with `bleed_db`, each
    channel also carries the other voice at that level (two microphones in one room)."""
    overlap = int(0.3 * rate)
    left, right = [], []
    for ca, cb in zip(np.array_split(a, 6), np.array_split(b, 6), strict=True):
        left += [ca, np.zeros(cb.size - overlap, np.float32)]
        right += [np.zeros(ca.size - overlap, np.float32), cb]
    left, right = np.concatenate(left), np.concatenate(right)
    n = max(left.size, right.size)
    left, right = np.pad(left, (0, n - left.size)), np.pad(right, (0, n - right.size))
    if bleed_db is not None:
        g = np.float32(10 ** (bleed_db / 20))
        left, right = left + g * right, right + g * left
    return left, right


def _assert_one_voice(conv, mono: np.ndarray, rate: int) -> None:
    """Read exactly like a mono file: one shared signal (close to `mono`), B listens, a note."""
    assert conv.shared and conv.signals[0] is conv.signals[1]
    assert conv.kind == "same-voice stereo, one speaker"
    assert conv.note is not None and "same voice" in conv.note and "A talks, B listens" in conv.note
    assert "--turns" in conv.note and len(conv.note.splitlines()) == 1
    ref = resample(mono, rate, conv.sr)
    n = min(ref.size, conv.signals[0].size)
    r = np.corrcoef(ref[:n], conv.signals[0][:n])[0, 1]
    assert r > 0.97, r  # the merged signal is the voice itself, not a comb-filtered mess


def _assert_two_voices(conv) -> None:
    assert not conv.shared and conv.kind == "stereo" and conv.note is None


# --- one voice in both channels ------------------------------------------------------------

@pytest.mark.parametrize("rate", RATES)
def test_mono_speech_saved_as_stereo_is_one_voice(tmp_path, voices, rate):
    a, _, native = voices
    mono = resample(a, native, rate)
    conv = load_conversation(_write(tmp_path / "dup.wav", mono, mono, rate))
    _assert_one_voice(conv, mono, rate)
    assert "correlation 1.000" in conv.note
    np.testing.assert_allclose(conv.signals[0], resample(mono, rate, 16000), atol=1e-6)
    assert conv.sr == 16000 and conv.n_frames == round(mono.size / rate * 30)


@pytest.mark.parametrize("case", ["-6 dB", "-12 dB", "inverted", "delay 3 @48k",
                                  "delay 40 @48k", "delay 2 @16k", "low-pass 4 kHz",
                                  "gain+delay+low-pass", "noise 20 dB"])
def test_processed_copies_are_still_one_voice(tmp_path, voices, case):
    a, _, native = voices
    rate = 16000 if "@16k" in case else 48000
    m = resample(a, native, rate)
    noise = np.random.default_rng(0).normal(0, np.sqrt(np.mean(m ** 2) / 100), (2, m.size))
    right = {"-6 dB": 0.5 * m, "-12 dB": 0.25 * m, "inverted": -m, "delay 3 @48k": _delay(m, 3),
             "delay 40 @48k": _delay(m, 40), "delay 2 @16k": _delay(m, 2),
             "low-pass 4 kHz": _low_pass(m, rate, 4000),
             "gain+delay+low-pass": 0.5 * _delay(_low_pass(m, rate, 4000), 3),
             "noise 20 dB": m + noise[1].astype(np.float32)}[case]
    left = m + noise[0].astype(np.float32) if case == "noise 20 dB" else m
    conv = load_conversation(_write(tmp_path / "copy.wav", left, right, rate))
    _assert_one_voice(conv, m, rate)


def test_same_voice_with_turns_reads_like_mono_with_turns(tmp_path, voices):
    a, _, rate = voices
    wav = _write(tmp_path / "dup.wav", a, 0.8 * a, rate)
    turns = tmp_path / "turns.csv"
    turns.write_text("start,end,speaker\n0.0,2.0,ann\n2.2,4.0,bob\n")
    conv = load_conversation(wav, turns=turns)
    assert conv.shared and conv.kind == "same-voice stereo + turns"
    assert conv.names == ("ann", "bob") and "turns file" in conv.note
    flags = conv.given_flags()
    assert flags[0].any() and flags[1].any()


def test_the_opt_out_keeps_the_channels_apart(tmp_path, voices):
    a, _, rate = voices
    conv = load_conversation(_write(tmp_path / "dup.wav", a, a, rate), merge_same_voice=False)
    _assert_two_voices(conv)


def test_mono_input_is_unchanged(tmp_path, voices):
    a, _, rate = voices
    path = tmp_path / "mono.wav"
    sf.write(path, a, rate)
    conv = load_conversation(path)
    assert conv.shared and conv.kind == "mono, one speaker" and conv.note is None


# --- two voices ----------------------------------------------------------------------------

def test_the_bundled_two_voice_conversation_is_not_merged():
    conv = load_conversation(EXAMPLE)
    _assert_two_voices(conv)
    r, _ = channel_similarity(*conv.signals, conv.sr)
    assert abs(r) < 0.05, r  # measured 0.002


@pytest.mark.parametrize("rate", [22050, 48000])
@pytest.mark.parametrize("bleed_db", [None, -20.0])
def test_two_espeak_voices_are_not_merged(tmp_path, voices, rate, bleed_db):
    a, b, native = voices
    left, right = _two_voice_turns(a, b, native, bleed_db)
    left, right = resample(left, native, rate), resample(right, native, rate)
    conv = load_conversation(_write(tmp_path / "two.wav", left, right, rate))
    _assert_two_voices(conv)
    r, _ = channel_similarity(*conv.signals, conv.sr)
    assert abs(r) < (0.3 if bleed_db else 0.05), r  # measured 0.20 with −20 dB bleed, 0.001 without


def test_the_threshold_separates_the_measured_cases(voices):
    """Strong (−6 dB) bleed is the closest two-voice case, a 2 kHz low-pass the farthest copy."""
    a, b, rate = voices
    heavy = channel_similarity(*_two_voice_turns(a, b, rate, -6.0), rate)[0]
    m = resample(a, rate, 16000)
    dull = channel_similarity(m, _low_pass(m, 16000, 2000), 16000)[0]
    assert heavy < SAME_VOICE_MIN_R < dull, (heavy, dull)  # measured 0.80 < 0.9 < 0.95


# --- the real BEAT2 recording --------------------------------------------------------------

@pytest.mark.beat2
def test_beat2_mono_as_stereo_is_one_voice_and_with_another_voice_is_two(tmp_path, voices):
    """Reads the real BEAT2 clip in ../shared/data/beat2_scott; skips when it is absent."""
    if not BEAT2_WAV.is_file():
        pytest.skip(f"real BEAT2 clip not found at {BEAT2_WAV}")
    speech, rate = sf.read(BEAT2_WAV, dtype="float32")
    assert speech.ndim == 1
    speech = speech[: 20 * rate]
    for name, right in [("dup", speech), ("gain", 0.3 * speech), ("delay", _delay(speech, 5)),
                        ("low-pass", _low_pass(speech, rate, 2000))]:
        conv = load_conversation(_write(tmp_path / f"{name}.wav", speech, right, rate))
        _assert_one_voice(conv, speech, rate)
    _, f2, native = voices
    other = np.tile(resample(f2, native, rate), 3)[: speech.size]
    left, right = speech + 0.1 * other, other + 0.1 * speech  # −20 dB bleed, both talk throughout
    _assert_two_voices(load_conversation(_write(tmp_path / "mix.wav", left, right, rate)))


# --- the CLI -------------------------------------------------------------------------------

@pytest.mark.skipif(not (DEFAULT_MODEL / "manifest.json").is_file(), reason="no default model")
def test_generate_prints_the_note_and_b_listens(capsys, tmp_path, voices):
    a, _, rate = voices
    wav = _write(tmp_path / "talk.wav", a[: 4 * rate], 0.7 * a[: 4 * rate], rate)
    out = tmp_path / "m.npz"
    assert main(["generate", str(wav), "-o", str(out), "--quiet"]) == 0
    stdout, stderr = capsys.readouterr()
    notes = [line for line in stderr.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "same voice" in notes[0] and "A talks, B listens" in notes[0]
    assert "same-voice stereo, one speaker" in stdout and "B speaks 0%" in stdout
    assert main(["generate", str(wav), "-o", str(out), "--quiet", "--stereo-as-two"]) == 0
    stdout, stderr = capsys.readouterr()
    assert "same voice" not in stderr and "(stereo)" in stdout


def test_live_file_source_plays_a_same_voice_file_as_one_voice(tmp_path, voices):
    """`dyadbot live --input-file` reads files like `dyadbot generate`: one voice saved as
    stereo is one channel (A talks, B listens) with a note; two voices stay two channels."""
    from dyadbot.live.file_source import FileSource

    a, b, rate = voices
    with pytest.warns(UserWarning, match="same voice"):
        src = FileSource(_write(tmp_path / "dup.wav", a, 0.5 * a, rate))
    assert src.channels == 1
    kept = FileSource(_write(tmp_path / "dup2.wav", a, a, rate), merge_same_voice=False)
    assert kept.channels == 2
    two = FileSource(_write(tmp_path / "two.wav", a, b, rate))
    assert two.channels == 2
