"""Load a corpus folder (ours or a HoCo-like real-data folder) and BEAT2 clips, validated.

A clip that cannot be used (missing file, silent audio, mono audio for two people, audio and
motion lengths differing by more than 0.5 s, unreadable file) is skipped with one
`SkippedClip` warning line; after the folder, one `CorpusSkipSummary` warning gives the
count. Nothing here raises for a bad clip; only a missing folder is an `InputError`.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot.audio import Word, load_audio, read_words
from dyadbot.corpus.events import Event, read_events
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion

REQUIRED = ("motion.npz", "audio.wav", "words.json")  # events.csv is optional (real data)
MAX_MISMATCH = 0.5  # seconds between audio and motion length
SILENCE_PEAK = 1e-4  # a file whose every sample is below this (-80 dBFS) is silent
BEAT2_MAX_MISMATCH = 1.0  # BEAT2 wavs run on past the motion (0.57 s on 2_scott_0_1_1)


class SkippedClip(UserWarning):
    """One corpus clip was skipped; the message says which and why."""


class CorpusSkipSummary(UserWarning):
    """How many clips of a folder were skipped."""


@dataclass(frozen=True)
class CorpusClip:
    """One validated clip. For BEAT2, one person (the speaker) and no listener."""

    name: str
    folder: Path
    motion: DyadMotion
    audio: np.ndarray  # (P, N) float32, channel p is person p
    sr: int
    words: tuple[tuple[Word, ...], ...]  # per person
    events: tuple[Event, ...]  # empty when the folder has no events.csv
    roles: tuple[str, ...] = ("dyad",)  # ("dyad",) or ("speaker",) for single-role data

    @property
    def duration(self) -> float:
        return self.motion.duration

    @property
    def has_listener(self) -> bool:
        return self.motion.n_people == 2


@dataclass
class LoadReport:
    """Counts of one pass over a folder."""

    used: int = 0
    skipped: int = 0
    reasons: list[str] = field(default_factory=list)


class _Skip(Exception):
    pass


def _words(path: Path, n_people: int) -> tuple[tuple[Word, ...], ...]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise _Skip(f"words.json is not readable JSON ({type(e).__name__})") from None
    lists = data.get("words") if isinstance(data, dict) else data
    if not isinstance(lists, list) or len(lists) != n_people or not all(isinstance(w, list) for w in lists):
        raise _Skip(f'words.json must hold {{"words": [...]}} with one word list per person ({n_people})')
    out = []
    for p, items in enumerate(lists):
        words = []
        for i, it in enumerate(items):
            try:
                w = Word(str(it["word"]), float(it["start"]), float(it["end"]))
            except (TypeError, KeyError, ValueError):
                raise _Skip(f"words.json person {p} entry {i} needs word, start and end") from None
            if not (math.isfinite(w.start) and math.isfinite(w.end) and 0 <= w.start < w.end):
                raise _Skip(f"words.json person {p} entry {i} ({w.text!r}) has bad times")
            words.append(w)
        out.append(tuple(words))
    return tuple(out)


def _check_audio(audio: np.ndarray, sr: int, motion: DyadMotion, max_mismatch: float) -> None:
    if float(np.max(np.abs(audio))) < SILENCE_PEAK:
        raise _Skip("audio.wav is silent")
    if audio.shape[0] != motion.n_people:
        what = "mono" if audio.shape[0] == 1 else f"{audio.shape[0]}-channel"
        raise _Skip(f"audio.wav is {what}; it needs one channel per person ({motion.n_people}, stereo)")
    gap = abs(audio.shape[1] / sr - motion.duration)
    if gap > max_mismatch:
        raise _Skip(f"audio ({audio.shape[1] / sr:.2f} s) and motion ({motion.duration:.2f} s) "
                    f"differ by {gap:.2f} s (more than {max_mismatch:g} s)")


def load_clip(folder: str | Path, sr: int = 16000, max_mismatch: float = MAX_MISMATCH) -> CorpusClip:
    """One clip folder; raises InputError (one line) when it cannot be used."""
    try:
        return _load_clip(Path(folder), sr, max_mismatch)
    except _Skip as e:
        raise InputError(f"{folder}: {e}") from None


def _load_clip(folder: Path, sr: int, max_mismatch: float) -> CorpusClip:
    missing = [f for f in REQUIRED if not (folder / f).is_file()]
    if missing:
        raise _Skip(f"missing {', '.join(missing)}")
    try:
        motion = DyadMotion.load(folder / "motion.npz")
        audio, sr = load_audio(folder / "audio.wav", sr=sr, channel="all")
    except InputError as e:
        raise _Skip(str(e).replace(str(folder) + "/", "")) from None
    _check_audio(audio, sr, motion, max_mismatch)
    words = _words(folder / "words.json", motion.n_people)
    events: tuple[Event, ...] = ()
    if (folder / "events.csv").is_file():
        try:
            events = tuple(read_events(folder / "events.csv"))
        except (OSError, KeyError, ValueError, TypeError) as e:
            raise _Skip(f"events.csv is not readable ({type(e).__name__}: {e})") from None
    return CorpusClip(folder.name, folder, motion, audio, sr, words, events)


def _finish(where: Path, report: LoadReport, total: int) -> None:
    if report.skipped:
        warnings.warn(f"{where}: skipped {report.skipped} of {total} clip(s); used {report.used}",
                      CorpusSkipSummary, stacklevel=3)


def iter_clips(folder: str | Path, sr: int = 16000, max_mismatch: float = MAX_MISMATCH,
               report: LoadReport | None = None) -> Iterator[CorpusClip]:
    """Validated clips of a corpus folder: every sub-folder is one clip, in name order."""
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: no such corpus folder; give the folder written by `dyadbot corpus synth`")
    report = report if report is not None else LoadReport()
    subdirs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    for d in subdirs:
        try:
            clip = _load_clip(d, sr, max_mismatch)
        except _Skip as e:
            report.skipped += 1
            report.reasons.append(f"{d.name}: {e}")
            warnings.warn(f"{d}: skipped: {e}", SkippedClip, stacklevel=2)
            continue
        report.used += 1
        yield clip
    _finish(root, report, len(subdirs))


def iter_beat2(folder: str | Path, sr: int = 16000, report: LoadReport | None = None) -> Iterator[CorpusClip]:
    """BEAT2 clips (`<stem>.npz` + `<stem>.wav`, optional `<stem>.TextGrid`) as speaker-only data.

    The one person is the speaker throughout (speaking all True); there is no listener.
    Audio longer than the motion is cut to the motion's length (BEAT2 wavs run on).
    """
    from dyadbot.importers import beat2

    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: no such BEAT2 folder; give a folder of .npz + .wav pairs")
    report = report if report is not None else LoadReport()
    stems = sorted(p for p in root.glob("*.npz"))
    for npz in stems:
        try:
            wav = npz.with_suffix(".wav")
            if not wav.is_file():
                raise _Skip(f"missing {wav.name}")
            try:
                m = beat2.read(npz)
                audio, sr = load_audio(wav, sr=sr, channel="all")
            except InputError as e:
                raise _Skip(str(e)) from None
            _check_audio(audio, sr, m, BEAT2_MAX_MISMATCH)
            audio = audio[:, : int(round(m.duration * sr))]
            grid = next((p for p in (npz.with_suffix(".TextGrid"), npz.with_suffix(".json")) if p.is_file()), None)
            try:
                words = tuple(read_words(grid)) if grid else ()
            except InputError as e:
                raise _Skip(str(e)) from None
        except _Skip as e:
            report.skipped += 1
            report.reasons.append(f"{npz.name}: {e}")
            warnings.warn(f"{npz}: skipped: {e}", SkippedClip, stacklevel=2)
            continue
        motion = DyadMotion(m.fps, m.poses, m.expressions, m.trans, m.betas,
                            np.ones((1, m.n_frames), bool), m.names, m.source)
        report.used += 1
        yield CorpusClip(npz.stem, root, motion, audio, sr, (words,), (), ("speaker",))
    _finish(root, report, len(stems))
