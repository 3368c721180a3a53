"""Conversation input: whose voice is where, checked before any work starts.

Accepted: one stereo file (person A = left channel, B = right), two mono files (A, B), or
one mono file — with a turns file (both people's turns in the one channel) or without (one
person talks, the other listens). Word-timed transcripts per person are optional. Every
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


@dataclass(frozen=True)
class Conversation:
    """Both people's signals (the same array for a mono recording) at `sr`, and what is known."""

    signals: tuple[np.ndarray, np.ndarray]
    sr: int
    n_frames: int
    names: tuple[str, str]
    kind: str  # "stereo", "two files", "mono + turns" or "mono, one speaker"
    turns: Turns | None = None
    words: tuple[list[Word] | None, list[Word] | None] = (None, None)
    source: str = ""
    fps: float = 30.0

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
                      sr: int = 16000, fps: float = 30.0) -> Conversation:
    """Read and check a conversation (see the module docstring for what is accepted)."""
    paths = [Path(audio)] if isinstance(audio, str | os.PathLike) else [Path(a) for a in audio]
    if not 1 <= len(paths) <= 2:
        raise ConversationError("give one stereo or mono file, or two mono files (A, B)")
    decoded = [read_checked(p) for p in paths]
    source = " + ".join(str(p) for p in paths)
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
                        word_lists, source, fps)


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
