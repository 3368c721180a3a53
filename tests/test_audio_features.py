"""Frame features: grid alignment, pitch, energy, onsets, loading and bad input.

All signals are synthesised here; the BEAT2 test reads the real clip kept outside the
project in ../shared/data/beat2_scott and skips when it is absent.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from dyadbot.audio import (
    FEATURE_NAMES,
    AudioError,
    FeatureConfig,
    extract_features,
    features_from_file,
    frame_count,
    load_audio,
)
from dyadbot.errors import InputError

BEAT2_WAV = (Path(__file__).resolve().parents[2] / "shared" / "data" / "beat2_scott"
             / "2_scott_0_1_1.wav")
SR = 16000


def tone(freq: float, seconds: float, amp: float = 0.5, sr: int = SR) -> np.ndarray:
    t = np.arange(int(round(seconds * sr))) / sr
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def expected_frames(n_samples: int, sr: int) -> int:
    return int((Decimal(n_samples) / Decimal(sr) * 30).quantize(Decimal(1), ROUND_HALF_UP))


# --- the 30 fps grid ---------------------------------------------------------------------

@pytest.mark.parametrize("sr", [8000, 16000, 22050, 44100, 48000])
@pytest.mark.parametrize("seconds", [0.05, 1.0, 2.345, 3.35, 7.0166])
def test_frame_count_is_round_duration_times_30(sr, seconds):
    n = int(round(seconds * sr))
    y = np.random.default_rng(0).normal(0, 0.1, n).astype(np.float32)
    feats = extract_features(y, sr)
    assert feats.n_frames == frame_count(n, sr) == expected_frames(n, sr)
    for name in FEATURE_NAMES:
        assert getattr(feats, name).shape[0] == feats.n_frames
    assert np.all(np.isfinite(feats.stack()))


def test_clips_shorter_than_half_a_frame_have_no_frames():
    for n, frames in [(1, 0), (266, 0), (267, 1), (1200, 2)]:
        feats = extract_features(np.full(n, 0.1, np.float32), SR)
        assert feats.n_frames == frames and feats.stack().shape == (frames, 354)


def test_frame_count_from_files_at_other_rates(tmp_path):
    for sr, seconds in [(44100, 1.51), (22050, 2.0), (8000, 0.99)]:
        n = int(round(seconds * sr))
        path = tmp_path / f"x{sr}.wav"
        sf.write(path, tone(300, seconds, sr=sr), sr)
        assert features_from_file(path).n_frames == expected_frames(n, sr)


def test_frame_i_is_centred_at_i_over_30():
    """A tone switched on at exactly 1.0 s: frame 30 straddles the step, 28 is silent, 32 loud."""
    y = np.concatenate([np.zeros(SR, np.float32), tone(440, 1.0)])
    e = extract_features(y, SR).energy[:, 0]
    quiet, loud = e[:27].max(), e[33:-3].min()
    assert quiet < -9 and loud > 0
    assert e[28] < quiet + 1 and e[32] > loud - 1
    # half the window's power lies on each side of the step: half the power, -ln 2
    assert abs(e[30] - (loud - np.log(2))) < 0.35


def test_stack_and_layout_agree():
    feats = extract_features(tone(200, 1.0), SR)
    x = feats.stack()
    cfg = FeatureConfig()
    assert x.shape == (30, sum(cfg.widths().values())) and x.dtype == np.float32
    for name, a, b in feats.layout():
        assert b - a == cfg.widths()[name]
        np.testing.assert_array_equal(x[:, a:b], getattr(feats, name).reshape(30, -1))
    sub = feats.stack(["energy", "voiced"])
    assert sub.shape == (30, 2) and feats.layout(["energy", "voiced"])[1] == ("voiced", 1, 2)
    with pytest.raises(AudioError):
        feats.stack(["pitch"])


# --- pitch ---------------------------------------------------------------------------------

@pytest.mark.parametrize("freq", [110.0, 220.0, 330.0])
def test_tone_gives_its_log_f0_and_voicing(freq):
    feats = extract_features(tone(freq, 1.5), SR)
    inner = slice(3, -3)
    assert feats.voiced[inner].min() == 1.0
    np.testing.assert_allclose(feats.log_f0[inner, 0], np.log(freq), atol=0.01)


def test_silence_is_unvoiced_and_voicing_follows_the_tone():
    silent = extract_features(np.zeros(SR, np.float32), SR)
    assert silent.voiced.max() == 0.0 and np.all(np.isfinite(silent.log_f0))
    y = np.concatenate([np.zeros(SR, np.float32), tone(220, 1.0), np.zeros(SR, np.float32)])
    v = extract_features(y, SR).voiced[:, 0]
    assert v[:28].max() == 0 and v[33:57].min() == 1 and v[63:].max() == 0


# --- energy --------------------------------------------------------------------------------

def test_energy_rises_monotonically_with_amplitude():
    amps = [0.003, 0.01, 0.03, 0.1, 0.3, 0.9]
    noise = np.random.default_rng(1).normal(0, 1, SR).astype(np.float32)
    noise /= np.abs(noise).max()
    means = [extract_features(a * noise, SR).energy[3:-3].mean() for a in amps]
    assert all(b > a for a, b in zip(means, means[1:], strict=False))
    # the mel spectrum is a power spectrum, so energy grows by 2 ln(a2 / a1) once the
    # signal is well above the 1e-5 floor added before the log
    np.testing.assert_allclose(np.diff(means[2:]), 2 * np.diff(np.log(amps[2:])), rtol=0.02)


def test_energy_follows_a_rising_envelope_within_a_clip():
    steps = [tone(300, 0.5, amp=a) for a in (0.05, 0.1, 0.2, 0.4, 0.8)]
    e = extract_features(np.concatenate(steps), SR).energy[:, 0]
    seg = [e[15 * k + 3:15 * k + 12].mean() for k in range(5)]
    assert all(b > a + 1 for a, b in zip(seg, seg[1:], strict=False))


# --- onsets --------------------------------------------------------------------------------

def test_onset_strength_peaks_within_one_frame_of_clicks():
    click_times = [0.5, 1.23, 2.0, 2.71, 3.456]
    y = np.random.default_rng(2).normal(0, 1e-3, 4 * SR).astype(np.float32)
    for t in click_times:
        i = int(round(t * SR))
        y[i:i + 16] += np.hanning(16).astype(np.float32) * 0.8
    onset = extract_features(y, SR).onset[:, 0]
    peaks = [i for i in range(1, onset.size - 1)
             if onset[i] >= onset[i - 1] and onset[i] > onset[i + 1]
             and onset[i] > 0.3 * onset.max()]
    assert len(peaks) == len(click_times)
    for t, p in zip(click_times, peaks, strict=True):
        assert abs(p - t * 30) <= 1.0, (t, p)


# --- speech and the real clip ----------------------------------------------------------------

def test_espeak_speech_is_partly_voiced(tmp_path):
    """Synthetic speech from espeak-ng (skipped when it is not installed)."""
    espeak = shutil.which("espeak-ng")
    if espeak is None:
        pytest.skip("espeak-ng not installed")
    wav = tmp_path / "speech.wav"
    subprocess.run([espeak, "-w", str(wav), "Hello there, how are you today?"], check=True)
    feats = features_from_file(wav)
    voiced = feats.voiced[:, 0] > 0
    assert 0.2 < voiced.mean() < 0.9
    f0 = np.exp(feats.log_f0[voiced, 0])
    assert 60 < np.median(f0) < 300


@pytest.mark.beat2
def test_beat2_features_are_finite_with_plausible_voicing():
    """Reads the real BEAT2 clip in ../shared/data/beat2_scott; skips when it is absent."""
    if not BEAT2_WAV.is_file():
        pytest.skip(f"real BEAT2 clip not found at {BEAT2_WAV}")
    feats = features_from_file(BEAT2_WAV)
    info = sf.info(BEAT2_WAV)
    assert feats.n_frames == expected_frames(info.frames, info.samplerate)
    assert np.all(np.isfinite(feats.stack()))
    voiced = float(feats.voiced.mean())
    print(f"BEAT2 2_scott_0_1_1: {feats.n_frames} frames, voiced fraction {voiced:.3f}")
    assert 0.3 < voiced < 0.9
    f0 = np.exp(feats.log_f0[feats.voiced[:, 0] > 0, 0])
    assert 70 < np.median(f0) < 250  # an adult male speaker


# --- loading ---------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["wav", "flac", "ogg", "mp3"])
def test_load_common_formats_resampled(tmp_path, fmt):
    path = tmp_path / f"a.{fmt}"
    sf.write(path, tone(440, 1.0, sr=44100), 44100)
    y, sr = load_audio(path)
    assert sr == 16000 and y.dtype == np.float32 and y.ndim == 1
    assert abs(y.size - 16000) < 1200  # mp3 adds codec padding
    spec = np.abs(np.fft.rfft(y[2000:14000]))
    assert abs(np.argmax(spec) * 16000 / 12000 - 440) < 3


def test_load_through_ffmpeg_fallback(tmp_path):
    """An .m4a (AAC) file, which libsndfile cannot read (skipped without ffmpeg)."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        pytest.skip("ffmpeg not installed")
    wav, m4a = tmp_path / "a.wav", tmp_path / "a.m4a"
    sf.write(wav, tone(440, 1.0), SR)
    subprocess.run([ffmpeg, "-loglevel", "error", "-i", str(wav), str(m4a)], check=True)
    y, sr = load_audio(m4a, sr=8000)
    assert sr == 8000 and abs(y.size - 8000) < 1000


def test_channels(tmp_path):
    left, right = tone(200, 0.5), tone(300, 0.5, amp=0.25)
    path = tmp_path / "st.wav"
    sf.write(path, np.stack([left, right], axis=1), SR, subtype="FLOAT")
    both, _ = load_audio(path, channel="all")
    assert both.shape == (2, left.size)
    np.testing.assert_allclose(load_audio(path, channel=1)[0], right, atol=1e-6)
    np.testing.assert_allclose(load_audio(path)[0], (left + right) / 2, atol=1e-6)
    with pytest.raises(AudioError, match="channel 2 does not exist"):
        load_audio(path, channel=2)
    with pytest.raises(AudioError, match="per channel"):
        features_from_file(path, channel="all")


def test_silent_file_is_fine(tmp_path):
    path = tmp_path / "silent.wav"
    sf.write(path, np.zeros(8000, np.float32), SR)
    feats = features_from_file(path)
    assert feats.n_frames == 15 and feats.voiced.max() == 0 and np.isfinite(feats.stack()).all()


def _bad_inputs(tmp: Path):
    (tmp / "empty.wav").write_bytes(b"")
    (tmp / "junk.wav").write_bytes(np.random.default_rng(3).bytes(5000))
    (tmp / "text.mp3").write_text("this is not audio\n")
    sf.write(tmp / "zero.wav", np.zeros(0, np.float32), SR)
    nan = np.zeros(1000, np.float32)
    nan[10] = np.nan
    sf.write(tmp / "nan.wav", nan, SR, subtype="FLOAT")
    return {
        "missing": (tmp / "nope.wav", "no such audio file"),
        "folder": (tmp, "not a file"),
        "empty": (tmp / "empty.wav", "empty"),
        "corrupt": (tmp / "junk.wav", "cannot decode"),
        "not audio": (tmp / "text.mp3", "cannot decode"),
        "zero length": (tmp / "zero.wav", "no samples"),
        "nan": (tmp / "nan.wav", "NaN"),
    }


def test_each_bad_audio_file_raises_one_line(tmp_path):
    for case, (path, text) in _bad_inputs(tmp_path).items():
        with pytest.raises(AudioError) as info:
            load_audio(path)
        msg = str(info.value)
        assert isinstance(info.value, InputError), case
        assert text in msg and "\n" not in msg and str(path) in msg, (case, msg)


def test_bad_arrays_and_arguments_raise_one_line():
    cases = [
        lambda: extract_features(np.zeros(0, np.float32), SR),
        lambda: extract_features(np.zeros((2, 100), np.float32), SR),
        lambda: extract_features(np.full(100, np.inf, np.float32), SR),
        lambda: load_audio(__file__, sr=0),
        lambda: FeatureConfig(n_mfcc=200),
        lambda: FeatureConfig(fmax=9000.0),
        lambda: FeatureConfig(text_dim=100),
        lambda: FeatureConfig.from_dict({"sr": 16000, "hop": 3}),
    ]
    for make in cases:
        with pytest.raises(AudioError) as info:
            make()
        assert "\n" not in str(info.value)


def test_config_round_trip():
    cfg = FeatureConfig(n_mfcc=20, text_dim=64)
    assert FeatureConfig.from_dict(cfg.to_dict()) == cfg


def test_audio_package_never_imports_torch():
    code = ("import sys, numpy as np; import dyadbot.audio as a; "
            "a.extract_features(np.zeros(1600, np.float32), 16000); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
