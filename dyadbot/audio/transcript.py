"""Word timings from a Praat TextGrid (word tier), a JSON word list or a TSV file.

- TextGrid: the interval tier named "words" or "word" (any case), else the first interval
  tier, or the one named by `tier`. Read by Praat itself (parselmouth): long, short and
  binary formats, UTF-8 or UTF-16.
- JSON: a list of {"word": str, "start": s, "end": s}, or an object with such a "words" list.
- TSV: one word per line, `start<TAB>end<TAB>word`, seconds; blank lines and lines starting
  with "#" are skipped, and so is a first line whose times are not numbers (a header).

Pause markers (empty labels, "sil", "sp", "spn", "<eps>", "<sil>") are dropped.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from dyadbot.audio.errors import TranscriptError

PAUSE_LABELS = frozenset({"", "sil", "sp", "spn", "<eps>", "<sil>"})


@dataclass(frozen=True)
class Word:
    """One spoken word and its time span in seconds (start < end)."""

    text: str
    start: float
    end: float


def read_words(path: str | os.PathLike, tier: str | None = None) -> list[Word]:
    """Read word timings, choosing the reader by extension (.TextGrid, .json, .tsv/.txt)."""
    p = Path(path)
    if not p.is_file():
        raise TranscriptError(f"{p}: no such transcript file; check the path")
    suffix = p.suffix.lower()
    if suffix == ".textgrid":
        words = read_textgrid(p, tier)
    elif suffix == ".json":
        words = read_json(p)
    elif suffix in (".tsv", ".txt", ".tab"):
        words = read_tsv(p)
    else:
        raise TranscriptError(f"{p}: unknown transcript type {p.suffix!r}; "
                              "use .TextGrid, .json or .tsv")
    return sorted(words, key=lambda w: (w.start, w.end))


def read_textgrid(path: Path, tier: str | None = None) -> list[Word]:
    """Intervals of the word tier (see the module docstring for which tier)."""
    import parselmouth
    from parselmouth.praat import call

    try:
        grid = parselmouth.read(str(path))
    except parselmouth.PraatError as err:
        raise TranscriptError(f"{path}: not a readable TextGrid ({_first_line(err)}); "
                              "save it from Praat or re-export it") from None
    if not isinstance(grid, parselmouth.TextGrid):
        raise TranscriptError(f"{path}: holds a Praat {type(grid).__name__}, not a TextGrid")
    n_tiers = call(grid, "Get number of tiers")
    tiers = [(i, call(grid, "Get tier name...", i)) for i in range(1, n_tiers + 1)
             if call(grid, "Is interval tier...", i)]
    chosen = _choose_tier(tiers, tier, path)
    words = []
    for k in range(1, call(grid, "Get number of intervals...", chosen) + 1):
        label = call(grid, "Get label of interval...", chosen, k)
        start = call(grid, "Get start time of interval...", chosen, k)
        end = call(grid, "Get end time of interval...", chosen, k)
        word = _make_word(label, start, end, path, f"interval {k}")
        if word is not None:
            words.append(word)
    return words


def read_json(path: Path) -> list[Word]:
    """A JSON list of {"word", "start", "end"} objects (or {"words": [...]})."""
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise TranscriptError(f"{path}: not valid JSON ({_first_line(err)}); expected a list "
                              'of {"word": ..., "start": ..., "end": ...}') from None
    if isinstance(data, dict) and isinstance(data.get("words"), list):
        data = data["words"]
    if not isinstance(data, list):
        raise TranscriptError(f"{path}: expected a JSON list of "
                              '{"word": ..., "start": ..., "end": ...} objects')
    words = []
    for i, item in enumerate(data):
        where = f"entry {i}"
        if not isinstance(item, dict) or not {"word", "start", "end"} <= item.keys():
            raise TranscriptError(f"{path}: {where} is not an object with keys "
                                  '"word", "start" and "end"')
        if not isinstance(item["word"], str):
            raise TranscriptError(f"{path}: {where}: \"word\" must be a string")
        word = _make_word(item["word"], item["start"], item["end"], path, where)
        if word is not None:
            words.append(word)
    return words


def read_tsv(path: Path) -> list[Word]:
    """Lines of `start<TAB>end<TAB>word`."""
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError:
        raise TranscriptError(f"{path}: not UTF-8 text; save the word list as UTF-8") from None
    words = []
    first = True
    for n, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.split("\t")
        if first and len(fields) >= 3 and not (_is_number(fields[0]) and _is_number(fields[1])):
            first = False
            continue  # header line
        first = False
        if len(fields) < 3:
            raise TranscriptError(f"{path}:{n}: expected start<TAB>end<TAB>word, "
                                  f"got {len(fields)} tab-separated field(s)")
        word = _make_word("\t".join(fields[2:]), fields[0], fields[1], path, f"line {n}")
        if word is not None:
            words.append(word)
    return words


def _choose_tier(tiers: list[tuple[int, str]], wanted: str | None, path: Path) -> int:
    if not tiers:
        raise TranscriptError(f"{path}: has no interval tier; add a word tier")
    names = [name for _, name in tiers]
    if wanted is not None:
        for i, name in tiers:
            if name == wanted:
                return i
        raise TranscriptError(f"{path}: no interval tier named {wanted!r} (tiers: {names})")
    for i, name in tiers:
        if name.strip().lower() in ("words", "word"):
            return i
    return tiers[0][0]


def _make_word(label: str, start, end, path: Path, where: str) -> Word | None:
    """Validated Word, or None for a pause marker."""
    text = " ".join(str(label).split())
    if text.lower() in PAUSE_LABELS:
        return None
    s, e = _seconds(start, path, where, "start"), _seconds(end, path, where, "end")
    if e <= s:
        raise TranscriptError(f"{path}: {where} ({text!r}): end {e:g} s is not after "
                              f"start {s:g} s; fix the times")
    return Word(text, s, e)


def _seconds(value, path: Path, where: str, name: str) -> float:
    try:
        if isinstance(value, bool):
            raise ValueError
        t = float(value)
    except (TypeError, ValueError):
        raise TranscriptError(f"{path}: {where}: {name} {value!r} is not a number of "
                              "seconds") from None
    if not math.isfinite(t) or t < 0:
        raise TranscriptError(f"{path}: {where}: {name} {t!r} must be a finite, "
                              "non-negative number of seconds")
    return t


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _first_line(err: BaseException) -> str:
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    return lines[0] if lines else type(err).__name__
