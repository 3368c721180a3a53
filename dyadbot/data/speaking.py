"""Speaking flags ("holds the floor", as the corpus means it) from voice activity and words.

- Voice runs (VAD segments, or word spans) closer than `merge_gap` are merged into one run.
- Two-person data: a merged run shorter than `BACKCHANNEL_S` is a backchannel, not the floor,
  when the partner's merged voice covers all of it, or when every word said in it is a filler
  ("mm-hm", "yeah", ...). Backchannels do not count as speaking (docs/corpus.md).
- Frame t (time t / 30 s) speaks when it lies in a floor run.
"""

from __future__ import annotations

import re

import numpy as np

from dyadbot.audio import Word
from dyadbot.data.spec import FPS

VAD_MERGE_GAP_S = 0.3  # VAD pauses shorter than this stay inside one run
WORD_MERGE_GAP_S = 0.5  # pauses between aligned words shorter than this stay inside one run
BACKCHANNEL_S = 1.0  # a run shorter than this can be a backchannel
FILLERS = frozenset({"mm", "mmm", "mm-hm", "mhm", "mm-hmm", "uh-huh", "hm", "hmm", "yeah", "yes",
                     "yep", "okay", "ok", "right", "uh", "um", "oh", "ah"})


def merge(spans: np.ndarray, gap: float) -> np.ndarray:
    """(K, 2) start/end seconds, sorted and merged where apart by less than `gap`."""
    spans = np.asarray(spans, np.float64).reshape(-1, 2)
    spans = spans[spans[:, 1] > spans[:, 0]]
    if not len(spans):
        return spans
    spans = spans[np.lexsort((spans[:, 1], spans[:, 0]))]
    out = [list(spans[0])]
    for a, b in spans[1:]:
        if a - out[-1][1] < gap:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.array(out)


def word_spans(words: tuple[Word, ...]) -> np.ndarray:
    return np.array([[w.start, w.end] for w in words], np.float64).reshape(-1, 2)


def _covered(run: np.ndarray, others: np.ndarray) -> bool:
    return bool(np.any((others[:, 0] <= run[0]) & (others[:, 1] >= run[1]))) if len(others) else False


def _only_fillers(run: np.ndarray, words: tuple[Word, ...]) -> bool:
    said = [re.sub(r"[^\w'-]", "", w.text.lower()) for w in words if w.start < run[1] and w.end > run[0]]
    return bool(said) and all(s in FILLERS for s in said)


def floor_runs(own: np.ndarray, partner: np.ndarray | None, words: tuple[Word, ...],
               merge_gap: float) -> np.ndarray:
    """The merged runs in which a person holds the floor (backchannels removed when there is a
    partner to backchannel to)."""
    runs = merge(own, merge_gap)
    if partner is None:
        return runs
    theirs = merge(partner, merge_gap)
    keep = [r for r in runs
            if r[1] - r[0] >= BACKCHANNEL_S or not (_covered(r, theirs) or _only_fillers(r, words))]
    return np.array(keep, np.float64).reshape(-1, 2)


def flags(runs: np.ndarray, n_frames: int) -> np.ndarray:
    """(n_frames,) bool: frames whose time lies in one of `runs`."""
    t = np.arange(n_frames) / FPS
    out = np.zeros(n_frames, bool)
    for a, b in np.asarray(runs).reshape(-1, 2):
        out |= (t >= a) & (t < b)
    return out
