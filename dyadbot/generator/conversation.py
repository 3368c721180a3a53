"""Conversation input: whose voice is where, checked before any work starts.

Accepted: one stereo file (person A = left channel, B = right), two mono files (A, B), or
one mono file — with a turns file (both people's turns in the one channel) or without (one
person talks, the other listens). A stereo file whose two channels carry the same voice (a
mono recording saved as stereo) is read as that mono recording, with a `note` saying so.
Word-timed transcripts per person are optional. Every
problem is one `ConversationError` line: a missing, empty or undecodable file, a rate
outside 16–48 kHz, more than two channels, audio shorter than `MIN_SECONDS`, all-zero audio,
two files of different lengths, a turns file or transcript that runs past the audio.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.audio import Word, load_audio, read_words, resample
from dyadbot.audio.framing import frame_count
from dyadbot.errors import InputError
from dyadbot.generator.errors import ConversationError
from dyadbot.generator.turns import TOLERANCE_S, Turns, read_turns

MIN_RATE, MAX_RATE = 16000, 48000
MIN_SECONDS = 1.0
LENGTH_TOLERANCE_S = 0.1
# Same voice in both channels: |Pearson r| of the samples, best lag within ±1 ms. Measured
# (docs/generator.md, Inputs): ≥ 0.949 for one voice duplicated (gain, delay, low-pass, noise,
# mp3), ≤ 0.20 for two voices with −20 dB bleed (0.80 at −6 dB); 0.9 lies between.
SAME_VOICE_MIN_R = 0.9
SAME_VOICE_MAX_LAG_S = 0.001


@dataclass(frozen=True)
class Conversation:
    """Both people's signals (the same array for a mono recording) at `sr`, and what is known."""

    signals: tuple[np.ndarray, np.ndarray]
    sr: int
    n_frames: int
    names: tuple[str, str]
    kind: str  # "stereo", "two files", "mono + turns", "mono, one speaker", or
    # "same-voice stereo + turns" / "same-voice stereo, one speaker" (read as mono)
    turns: Turns | None = None
    words: tuple[list[Word] | None, list[Word] | None] = (None, None)
    source: str = ""
    fps: float = 30.0
    note: str | None = None  # one line for the user about how the input was read

    @property
    def duration(self) -> float:
        return self.signals[0].size / self.sr

    @property
    def shared(self) -> bool:
        """One recording for both people (mono input)."""
        return self.signals[0] is self.signals[1]

    def given_flags(self) -> np.ndarray | None:
        """(2, T) speaking flags from the turns file, when there is one."""
        return None if self.turns is None else self.turns.flags(self.n_frames, self.fps)


def load_conversation(audio: str | os.PathLike | Sequence[str | os.PathLike],
                      turns: str | os.PathLike | None = None,
                      words: tuple[str | os.PathLike | None, str | os.PathLike | None] = (None, None),
                      sr: int = 16000, fps: float = 30.0,
                      merge_same_voice: bool = True) -> Conversation:
    """Read and check a conversation (see the module docstring for what is accepted);
    `merge_same_voice=False` keeps a stereo file's channels as A and B even when they match."""
    paths = [Path(audio)] if isinstance(audio, str | os.PathLike) else [Path(a) for a in audio]
    if not 1 <= len(paths) <= 2:
        raise ConversationError("give one stereo or mono file, or two mono files (A, B)")
    decoded = [read_checked(p) for p in paths]
    source = " + ".join(str(p) for p in paths)
    note = None
    if len(paths) == 2:
        for p, (data, _) in zip(paths, decoded, strict=True):
            if data.shape[0] != 1:
                raise ConversationError(f"{p}: has {data.shape[0]} channels; with two files give "
                                        "one mono file per person")
        (a, ra), (b, rb) = decoded
        if abs(a.shape[1] / ra - b.shape[1] / rb) > LENGTH_TOLERANCE_S:
            raise ConversationError(
                f"{paths[0]} is {a.shape[1] / ra:.2f} s and {paths[1]} {b.shape[1] / rb:.2f} s "
                "long; the two people's recordings must cover the same time")
        sigs = [resample(a[0], ra, sr), resample(b[0], rb, sr)]
        n = min(s.size for s in sigs)
        signals = (sigs[0][:n], sigs[1][:n])
        kind, names = "two files", (paths[0].stem, paths[1].stem)
        if names[0] == names[1]:
            names = ("A", "B")
    else:
        data, rate = decoded[0]
        if data.shape[0] == 2:
            signals = (resample(data[0], rate, sr), resample(data[1], rate, sr))
            kind, names = "stereo", ("A", "B")
            r, lag = channel_similarity(*signals, sr) if merge_same_voice else (0.0, 0)
            if abs(r) >= SAME_VOICE_MIN_R:
                mono = merge_channels(*signals, r, lag)
                signals = (mono, mono)
                kind = "same-voice stereo + turns" if turns else "same-voice stereo, one speaker"
                note = same_voice_note(paths[0], r, lag / sr, turns is not None)
        else:
            mono = resample(data[0], rate, sr)
            signals = (mono, mono)
            kind, names = ("mono + turns" if turns else "mono, one speaker"), ("A", "B")
    if not any(np.any(s != 0) for s in signals):
        raise ConversationError(f"{source}: is silent (every sample is zero); give a recording "
                                "of the conversation")
    duration = signals[0].size / sr
    table = None
    if turns is not None:
        table = read_turns(turns)
        table.check_duration(duration, source)
        if len(table.names) == 2:
            names = table.names
        elif len(table.names) == 1:
            names = (table.names[0], "B" if table.names[0] != "B" else "A")
    word_lists = tuple(_words(w, duration) for w in words)
    return Conversation(signals, sr, frame_count(signals[0].size, sr, fps), names, kind, table,
                        word_lists, source, fps, note)


def channel_similarity(a: np.ndarray, b: np.ndarray, sr: int) -> tuple[float, int]:
    """(signed Pearson r, lag in samples) of two equal-length channels at the lag within
    ±`SAME_VOICE_MAX_LAG_S` where |r| is largest; DC removed. r pairs a[i] with b[i + lag].
    Gain, polarity and a small delay between channels leave |r| near 1 (same voice); two
    people's voices, even with −20 dB of each in the other's microphone, stay far below."""
    a = a.astype(np.float32) - np.float32(a.mean(dtype=np.float64))
    b = b.astype(np.float32) - np.float32(b.mean(dtype=np.float64))
    n = min(a.size, b.size)
    span = int(round(SAME_VOICE_MAX_LAG_S * sr))
    span = span if n > 4 * span else 0
    x = a[span:n - span]
    xx = float(np.dot(x, x))
    energy = np.concatenate([[0.0], np.cumsum(np.square(b[:n], dtype=np.float64))])
    best, best_lag = 0.0, 0
    for lag in range(-span, span + 1):
        lo, hi = span + lag, n - span + lag
        den = np.sqrt(xx * (energy[hi] - energy[lo]))
        r = float(np.dot(x, b[lo:hi])) / den if den > 0 else 0.0
        if abs(r) > abs(best):
            best, best_lag = r, lag
    return float(np.clip(best, -1.0, 1.0)), best_lag


def merge_channels(a: np.ndarray, b: np.ndarray, r: float, lag: int) -> np.ndarray:
    """The mean of the two channels, `b` first aligned to `a` (lag, polarity) so that a
    delayed or inverted copy adds up instead of cancelling."""
    b = -b if r < 0 else b
    if lag:
        shifted = np.zeros_like(b)
        if lag > 0:
            shifted[:b.size - lag] = b[lag:]
        else:
            shifted[-lag:] = b[:b.size + lag]
        b = shifted
    return (0.5 * (a + b)).astype(np.float32)


def same_voice_note(path: Path, r: float, lag_s: float, has_turns: bool) -> str:
    """The one line telling the user that a stereo file was read as one voice."""
    how = f"correlation {abs(r):.3f}"
    if r < 0:
        how += ", one channel inverted"
    if lag_s:
        how += f", {abs(lag_s) * 1000:.2f} ms apart"
    if has_turns:
        return (f"{path}: both channels carry the same voice ({how}); reading it as one "
                "recording of both people, who speaks when from the turns file.")
    return (f"{path}: both channels carry the same voice ({how}); reading it as one speaker "
            "(A talks, B listens). Give a turns file (--turns) if two people share the "
            "recording.")


def read_checked(p: Path) -> tuple[np.ndarray, int]:
    """(C, N) samples at the file's own rate, refusing what the generator cannot use."""
    try:
        data, rate = load_audio(p, sr=None, channel="all")
    except InputError as e:
        raise ConversationError(str(e)) from None
    if not MIN_RATE <= rate <= MAX_RATE:
        raise ConversationError(
            f"{p}: sample rate is {rate} Hz; use {MIN_RATE}–{MAX_RATE} Hz audio (resample it, "
            f"e.g. `ffmpeg -i {p.name} -ar 16000 out.wav`)")
    if data.shape[0] > 2:
        raise ConversationError(f"{p}: has {data.shape[0]} channels; give stereo (one person per "
                                "channel), mono, or two mono files")
    seconds = data.shape[1] / rate
    if seconds < MIN_SECONDS:
        raise ConversationError(f"{p}: is only {seconds:.2f} s long; give at least "
                                f"{MIN_SECONDS:g} s of conversation")
    return data, rate


def _words(path, duration: float) -> list[Word] | None:
    if path is None:
        return None
    words = read_words(path)
    late = [w for w in words if w.end > duration + TOLERANCE_S]
    if late:
        raise ConversationError(f"{path}: words run to {late[-1].end:.2f} s but the audio is "
                                f"{duration:.2f} s long; give the transcript of this recording")
    return list(words)
