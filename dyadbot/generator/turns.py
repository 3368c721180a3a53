"""Speaker turns from a file: RTTM (the diarisation standard) or a CSV of start,end,speaker.

RTTM: `SPEAKER <file> <channel> <onset s> <duration s> <NA> <NA> <speaker> <NA> <NA>`;
other record types and `;;` comments are skipped. CSV: `start,end,speaker` in seconds, one
turn a line; a header line, blank lines and `#` comments are skipped. At most two speakers;
the first to speak is person A. Frame i belongs to a turn when start ≤ i/fps < end.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.generator.errors import ConversationError

TOLERANCE_S = 0.5  # a turn may end this far past the end of the audio (rounding, padding)


@dataclass(frozen=True)
class Turn:
    start: float
    end: float
    person: int


@dataclass(frozen=True)
class Turns:
    """Turns of at most two people, with the speakers' labels (person A first)."""

    turns: tuple[Turn, ...]
    names: tuple[str, ...]
    source: str = ""

    @property
    def end(self) -> float:
        return max(t.end for t in self.turns)

    def flags(self, n_frames: int, fps: float) -> np.ndarray:
        """(2, n_frames) bool: who speaks at each frame."""
        out = np.zeros((2, n_frames), bool)
        times = np.arange(n_frames) / fps
        for t in self.turns:
            out[t.person] |= (times >= t.start) & (times < t.end)
        return out

    def check_duration(self, duration: float, audio: str) -> None:
        if self.end > duration + TOLERANCE_S:
            raise ConversationError(
                f"{self.source}: turns run to {self.end:.2f} s but {audio} is {duration:.2f} s "
                "long; give the turns file that belongs to this recording")


def read_turns(path: str | os.PathLike) -> Turns:
    """Read an .rttm or .csv turns file (other extensions: sniffed from the first line)."""
    p = Path(path)
    if not p.is_file():
        raise ConversationError(f"{p}: no such turns file; check the --turns path")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (UnicodeDecodeError, OSError) as e:
        raise ConversationError(f"{p}: cannot read the turns file ({e}); save it as UTF-8 text") from None
    rows = _rttm(text, p) if _is_rttm(p, text) else _csv(text, p)
    if not rows:
        raise ConversationError(f"{p}: contains no turns; give one turn a line "
                                "(RTTM, or CSV start,end,speaker)")
    order: list[str] = []
    for _, _, who in sorted(rows):
        if who not in order:
            order.append(who)
    if len(order) > 2:
        raise ConversationError(f"{p}: has {len(order)} speakers ({', '.join(order[:5])}); "
                                "a conversation here has two people")
    turns = tuple(Turn(a, b, order.index(w)) for a, b, w in sorted(rows))
    return Turns(turns, tuple(order), str(p))


def _is_rttm(p: Path, text: str) -> bool:
    if p.suffix.lower() == ".rttm":
        return True
    if p.suffix.lower() == ".csv":
        return False
    first = next((ln for ln in text.splitlines() if ln.strip() and not ln.startswith(";;")), "")
    return first.split()[:1] == ["SPEAKER"]


def _turn(start: str, end: str, who: str, where: str) -> tuple[float, float, str]:
    try:
        a, b = float(start), float(end)
    except ValueError:
        raise ConversationError(f"{where}: start/end {start!r}, {end!r} are not numbers of "
                                "seconds") from None
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0 or b <= a:
        raise ConversationError(f"{where}: a turn needs 0 <= start < end, got {a:g}..{b:g}")
    if not who.strip():
        raise ConversationError(f"{where}: the speaker label is empty")
    return a, b, who.strip()


def _rttm(text: str, p: Path) -> list[tuple[float, float, str]]:
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        f = line.split()
        if not f or line.startswith(";;") or f[0] != "SPEAKER":
            continue
        if len(f) < 8:
            raise ConversationError(f"{p}:{n}: an RTTM SPEAKER line needs at least 8 fields "
                                    "(type file channel onset duration NA NA speaker)")
        try:
            onset, dur = float(f[3]), float(f[4])
        except ValueError:
            raise ConversationError(f"{p}:{n}: onset {f[3]!r} / duration {f[4]!r} are not "
                                    "numbers") from None
        rows.append(_turn(str(onset), str(onset + dur), f[7], f"{p}:{n}"))
    return rows


def _csv(text: str, p: Path) -> list[tuple[float, float, str]]:
    rows = []
    for n, rec in enumerate(csv.reader(io.StringIO(text)), 1):
        if not rec or not "".join(rec).strip() or rec[0].lstrip().startswith("#"):
            continue
        if len(rec) < 3:
            raise ConversationError(f"{p}:{n}: expected start,end,speaker, got {','.join(rec)!r}")
        if n == 1 and not _number(rec[0]):
            continue  # header
        rows.append(_turn(rec[0].strip(), rec[1].strip(), rec[2], f"{p}:{n}"))
    return rows


def _number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
