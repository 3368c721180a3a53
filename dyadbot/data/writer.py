"""Write clips in the training layout, keep the ledger that makes runs resumable, write the info JSON.

A clip folder (docs/corpus.md, "Loading"; `dyadbot.corpus.iter_clips` reads it):

    <name>/motion.npz   DyadMotion (P = 1 or 2), fps 30, saved with DyadMotion.save
    <name>/audio.wav    16 kHz, 16-bit PCM, channel p = person p
    <name>/words.json   {"names": [...], "words": [[{word, start, end}, ...], ...]}
    <name>/clip.json    where it came from: dataset, roles, streams present, hand convention
    <name>/events.csv   only when the source has annotated events (HoCo-style folders)

The folder is filled beside its final name and renamed into place (`dyadbot.atomic.atomic_dir`),
so a clip folder either is complete or does not exist. The ledger, `OUT/.dyadbot-data/<dataset>/
done/<unit>.json`, is written after a unit's last clip: a unit with a ledger entry whose clips
all exist is not converted again.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot.atomic import atomic_dir, atomic_output
from dyadbot.audio import Word
from dyadbot.corpus.events import Event, events_csv
from dyadbot.data.spec import SR
from dyadbot.data.summary import UnitResult
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion

FORMAT = "dyadbot-data"
VERSION = 1
CLIP_FILES = ("motion.npz", "audio.wav", "words.json", "clip.json")
STATE = ".dyadbot-data"  # hidden: the corpus loader never takes it for a clip


@dataclass(frozen=True, eq=False)
class DataClip:
    """One clip ready to write."""

    name: str
    motion: DyadMotion
    audio: np.ndarray  # (P, N) int16 at 16 kHz
    words: tuple[tuple[Word, ...], ...]  # per person, clip time
    info: dict  # clip.json
    events: tuple[Event, ...] = ()  # annotated events in clip time (events.csv when any)


def state_dir(out: Path, dataset: str, *parts: str) -> Path:
    return out.joinpath(STATE, dataset, *parts)


def prepare_output(out: Path) -> None:
    """Create the output folder and remove half-filled clip folders a killed run left behind."""
    if out.exists() and not out.is_dir():
        raise InputError(f"-o {out}: is a file, not a folder; give a folder for the clips")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"-o {out}: cannot create it ({e.strerror or e}); choose a writable folder") from None
    for stale in out.glob(".*.partial"):
        shutil.rmtree(stale, ignore_errors=True)


def check_rules(out: Path, dataset: str, rules: dict) -> None:
    """Remember the rules an output folder is written with; refuse to resume it with others
    (clips already there would silently follow the old ones)."""
    path = state_dir(out, dataset, "rules.json")
    stored = None
    if path.is_file():
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stored = None
    if stored is not None and stored != rules:
        changed = ", ".join(f"{k} {stored.get(k)!r} -> {v!r}" for k, v in rules.items() if stored.get(k) != v)
        raise InputError(f"-o {out}: was written by an earlier `dyadbot data {dataset}` run with other "
                         f"settings ({changed}); use a new output folder or the same settings")
    if stored is None:
        write_json(path, rules)


def is_complete(folder: Path) -> bool:
    return all((folder / f).is_file() for f in CLIP_FILES)


def _json_bytes(data: object) -> str:
    return json.dumps(data, indent=1, sort_keys=False, ensure_ascii=False) + "\n"


def write_json(path: Path, data: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp:
        tmp.write_text(_json_bytes(data), encoding="utf-8")


def write_clip(out: Path, clip: DataClip) -> bool:
    """Write one clip folder; False (and nothing written) when it is already complete."""
    import soundfile as sf

    target = out / clip.name
    if is_complete(target):
        return False
    with atomic_dir(target) as tmp:
        sf.write(str(tmp / "audio.wav"), clip.audio.T, SR, subtype="PCM_16", format="WAV")
        words = [[{"word": w.text, "start": round(w.start, 4), "end": round(w.end, 4)} for w in ws]
                 for ws in clip.words]
        (tmp / "words.json").write_text(_json_bytes({"names": list(clip.motion.names), "words": words}),
                                        encoding="utf-8")
        (tmp / "clip.json").write_text(_json_bytes(clip.info), encoding="utf-8")
        if clip.events:
            (tmp / "events.csv").write_text(events_csv(list(clip.events)), encoding="utf-8")
        clip.motion.save(tmp / "motion.npz")
    return True


def ledger_name(key: str) -> str:
    """A file name for a unit key (readable, and unique even when the key has odd characters)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", key)[:120]
    return f"{safe}-{hashlib.sha1(key.encode()).hexdigest()[:8]}.json" if safe != key else f"{key}.json"


def ledger_path(out: Path, dataset: str, key: str) -> Path:
    return state_dir(out, dataset, "done", ledger_name(key))


def read_ledger(out: Path, dataset: str, key: str) -> UnitResult | None:
    """The unit's result from an earlier run, if that run finished it and its clips are all there."""
    path = ledger_path(out, dataset, key)
    if not path.is_file():
        return None
    try:
        result = UnitResult.from_json(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError):
        return None  # a damaged entry: convert the unit again
    if result.key != key or not all(is_complete(out / c.name) for c in result.clips):
        return None
    result.done_before = True
    result.already = len(result.clips)
    return result


def read_all_ledgers(out: Path, dataset: str) -> list[UnitResult]:
    """Every finished unit of the output folder whose clips are all there, by key."""
    results = []
    for path in sorted(state_dir(out, dataset, "done").glob("*.json")):
        try:
            key = json.loads(path.read_text(encoding="utf-8"))["key"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        found = read_ledger(out, dataset, str(key))
        if found is not None:
            found.done_before, found.already = False, 0
            results.append(found)
    return sorted(results, key=lambda r: r.key)


def write_ledger(out: Path, dataset: str, result: UnitResult) -> None:
    write_json(ledger_path(out, dataset, result.key), result.to_json())


def info_path(out: Path, dataset: str) -> Path:
    return out / f"data-{dataset}.json"
