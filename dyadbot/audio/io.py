"""Load any common audio file as float32 samples at a chosen sample rate.

WAV, FLAC, OGG and MP3 are decoded by soundfile (libsndfile); anything else (m4a, aac, ...)
goes through librosa's audioread fallback, which needs ffmpeg on PATH. Resampling is soxr
(librosa's default "soxr_hq").
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from dyadbot import limits
from dyadbot.audio.errors import AudioError, AudioNote
from dyadbot.audio.wav_header import missing_bytes

Channel = int | Literal["mix", "all"] | None


def load_audio(path: str | os.PathLike, sr: int | None = 16000,
               channel: Channel = None) -> tuple[np.ndarray, int]:
    """Return `(samples, sr)`.

    `channel=None` or `"mix"` averages the channels to mono, shape (N,); an int picks one
    channel, shape (N,); `"all"` keeps every channel, shape (C, N). `sr=None` keeps the
    file's own rate. Raises `AudioError` (one line) for a missing, empty, corrupt or
    zero-length file, or one beyond the caps of `dyadbot.limits` (duration, sample rate,
    decoded size: checked from the header before decoding); an all-silent file is fine. A WAV
    cut short (its header promises more samples than it holds) is loaded with an `AudioNote`
    warning saying how much is missing.
    """
    p = Path(path)
    if sr is not None and (not isinstance(sr, int | np.integer) or sr <= 0):
        raise AudioError(f"sample rate {sr!r} is not a positive integer; use e.g. sr=16000")
    if not p.exists():
        raise AudioError(f"{p}: no such audio file; check the path")
    if not p.is_file():
        kind = "is a folder, not a file" if p.is_dir() else "is not a file (a device or a socket?)"
        raise AudioError(f"{p}: {kind}; give the path of an audio file")
    if p.stat().st_size == 0:
        raise AudioError(f"{p}: the file is empty (0 bytes); re-export the recording")
    limits.check_total_bytes(p.stat().st_size, "the file", str(p), AudioError)
    _check_declared(p)
    data, native_sr = _decode(p)
    if data.shape[1] == 0:
        raise AudioError(f"{p}: contains no samples (zero length); re-export the recording")
    _check_size(data.shape[1], data.shape[0], native_sr, str(p))
    if not np.all(np.isfinite(data)):
        raise AudioError(f"{p}: contains NaN or infinite samples; re-export the recording")
    data = _select_channel(data, channel, p)
    if sr is not None and sr != native_sr:
        data = resample(data, native_sr, int(sr))
        native_sr = int(sr)
    return np.ascontiguousarray(data, dtype=np.float32), int(native_sr)


def resample(samples: np.ndarray, orig_sr: int, target_sr: int) -> np.ndarray:
    """Resample along the last axis with soxr (high quality); float32 out."""
    if orig_sr == target_sr:
        return np.asarray(samples, dtype=np.float32)
    import librosa

    out = librosa.resample(np.asarray(samples, dtype=np.float32), orig_sr=orig_sr,
                           target_sr=target_sr, res_type="soxr_hq", axis=-1)
    return out.astype(np.float32, copy=False)


def _check_size(frames: int, channels: int, rate: float, where: str) -> None:
    limits.check_sample_rate(rate, where, AudioError)
    limits.check_duration(frames / rate, where, AudioError)
    limits.check_bytes(frames * channels * 4, f"{channels} channel(s) of {frames} samples", where, AudioError)


def _check_declared(p: Path) -> None:
    """Caps on what the header declares (before decoding), and a note on a cut-short WAV."""
    import soundfile as sf

    try:
        info = sf.info(str(p))
    except Exception:  # noqa: BLE001 - not for libsndfile: the ffmpeg fallback decides
        return
    if info.frames > 0 and info.samplerate > 0:
        _check_size(info.frames, info.channels, info.samplerate, str(p))
    missing = missing_bytes(p)
    if missing and info.frames > 0 and info.samplerate > 0:
        present = p.stat().st_size  # upper bound of the data bytes there: for the seconds only
        per_second = max(1.0, present / (info.frames / info.samplerate))
        warnings.warn(
            f"{p}: the WAV header promises {missing} more bytes of samples (about "
            f"{missing / per_second:.2f} s) than the file holds; the recording was cut short, so "
            f"only its first {info.frames / info.samplerate:.2f} s are used", AudioNote, stacklevel=3)


def _decode(p: Path) -> tuple[np.ndarray, int]:
    """Decode to (C, N) float32 and the native rate; soundfile first, then audioread."""
    import soundfile as sf

    try:
        data, native_sr = sf.read(str(p), dtype="float32", always_2d=True)
        return data.T, int(native_sr)
    except Exception as sf_err:  # libsndfile cannot read it: try the ffmpeg fallback
        first = _one_line(sf_err)
    try:
        import librosa

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data, native_sr = librosa.load(str(p), sr=None, mono=False)
    except Exception as fb_err:
        raise AudioError(
            f"{p}: cannot decode as audio ({first}; ffmpeg fallback: {_one_line(fb_err)}); "
            "check the file or convert it to WAV or FLAC") from None
    data = np.atleast_2d(np.asarray(data, dtype=np.float32))
    return data, int(native_sr)


def _select_channel(data: np.ndarray, channel: Channel, p: Path) -> np.ndarray:
    n_ch = data.shape[0]
    if channel is None or channel == "mix":
        return data.mean(axis=0) if n_ch > 1 else data[0]
    if channel == "all":
        return data
    if isinstance(channel, int | np.integer) and not isinstance(channel, bool):
        if not -n_ch <= channel < n_ch:
            raise AudioError(f"{p}: has {n_ch} channel(s); channel {channel} does not exist "
                             f"(use 0..{n_ch - 1}, 'mix' or 'all')")
        return data[channel]
    raise AudioError(f"channel {channel!r} is not valid; use an int, 'mix' or 'all'")


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text[:160]
