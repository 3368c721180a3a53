"""Running a conversion: units over worker processes in a fixed order, per-item skip lines,
the clips and ledger entry of each unit, and the info JSON at the end.

`--jobs N` uses N spawned processes and `imap` (results come back in task order), and every
task depends only on its own input, so the files written are the same for every N.
"""

from __future__ import annotations

import multiprocessing
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from dyadbot.data.spec import ConvertSpec
from dyadbot.data.summary import ClipEntry, Drop, Summary, UnitResult
from dyadbot.data.writer import (
    FORMAT,
    VERSION,
    DataClip,
    info_path,
    read_all_ledgers,
    write_clip,
    write_json,
    write_ledger,
)
from dyadbot.errors import InputError


class SkippedItem(UserWarning):
    """One input item (file, member, participant, interaction) was skipped; the line says why."""


class Workers:
    """`jobs` spawned worker processes, started at the first parallel map and shared by every
    map of one run (starting a process that imports numpy, scipy and librosa takes seconds)."""

    def __init__(self, jobs: int, progress: bool) -> None:
        self.jobs, self.progress = jobs, progress
        self._pool = None

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is None:
            return
        if exc[0] is None:
            self._pool.close()  # let the workers finish and exit
        else:
            self._pool.terminate()  # an error or Ctrl-C: stop them now (writes are atomic)
        self._pool.join()

    def map(self, func: Callable, tasks: Sequence, desc: str) -> Iterator:
        """`func(task)` for every task, in task order."""
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="unit", desc=desc, disable=not self.progress, leave=False)
        try:
            if self.jobs == 1 or len(tasks) <= 1:
                for task in tasks:
                    yield func(task)
                    bar.update()
                return
            if self._pool is None:
                self._pool = multiprocessing.get_context("spawn").Pool(self.jobs)
            for result in self._pool.imap(func, tasks, chunksize=1):
                yield result
                bar.update()
        finally:
            bar.close()


def report_drop(drop: Drop) -> Drop:
    """One warning line for a skipped item (the CLI prints it as a `note:` line)."""
    if drop.message:
        warnings.warn(drop.message, SkippedItem, stacklevel=2)
    return drop


def report(result: UnitResult) -> None:
    """One warning line per skipped item of a unit."""
    for d in result.drops:
        report_drop(d)


def write_unit(spec: ConvertSpec, dataset: str, key: str, seconds: float, clips: list[DataClip],
               drops: list[Drop], figures: dict | None = None) -> UnitResult:
    """Write a unit's clips (those already complete are left alone), then its ledger entry."""
    result = UnitResult(key, seconds, drops=drops, figures=dict(figures or {}))
    for clip in clips:
        if write_clip(spec.out, clip):
            result.written += 1
        else:
            result.already += 1
        result.clips.append(ClipEntry(clip.name, clip.motion.duration, clip.motion.names))
    write_ledger(spec.out, dataset, result)
    return result


def nothing_usable(spec: ConvertSpec, summary: Summary) -> InputError:
    """The error of a run that kept no clip at all (exit code 2 on the command line)."""
    return InputError(f"{summary.dataset}: nothing usable in {', '.join(map(str, spec.sources))} "
                      f"({len(summary.units)} {summary.unit_name}(s) looked at; see the notes above)")


def finish(spec: ConvertSpec, summary: Summary, decisions: dict) -> Path | None:
    """Write OUT/data-<dataset>.json (None, and nothing written, when no clip is usable).

    `run` sums up this run's sources (skipped items included); `folder` and `clips` cover every
    unit in the output folder's ledger, so runs over different sources add up."""
    if not summary.clips:
        return None
    folder = Summary(summary.dataset, summary.unit_name, read_all_ledgers(spec.out, summary.dataset))
    info = {"format": FORMAT, "version": VERSION, "dataset": summary.dataset,
            "sources": [str(s) for s in spec.sources], "rules": spec.rules(), "decisions": decisions,
            "run": summary.to_json(), "folder": folder.to_json(),
            "clips": [{**c.to_json(), "unit": u.key} for u in folder.units for c in u.clips]}
    path = info_path(spec.out, summary.dataset)
    write_json(path, info)
    return path
