"""Cut clips from one or two `PersonTrack`s of one unit, applying the validity rule (`gaps`).

Both people must be valid in a frame for it to be kept; kept pieces shorter than the minimum
are dropped, longer ones split (at quiet frames where possible). Each clip gets the motion,
the audio slice (one channel per person), the words that fall in it (shifted to clip time,
cut at the clip's edges) and its clip.json. Every lost second is accounted for by a `Drop`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dyadbot.audio import Word
from dyadbot.corpus.dataset import SILENCE_PEAK
from dyadbot.corpus.events import Event
from dyadbot.data import gaps
from dyadbot.data import summary as S
from dyadbot.data.person import PersonTrack, samples_for
from dyadbot.data.spec import FPS, ConvertSpec
from dyadbot.data.writer import FORMAT, VERSION, DataClip
from dyadbot.motion import DyadMotion


@dataclass(frozen=True)
class ClipMeta:
    """What every clip of a unit says about itself (clip.json), besides its own times."""

    dataset: str
    prefix: str  # clip names are f"{prefix}-{index:03d}"
    roles: tuple[str, ...]  # ("dyad",) or ("speaker",): a speaker-only clip has no listener
    streams: dict  # which of body / hands / face carry real data
    hands: str  # hand-pose convention of the written poses
    notes: tuple[str, ...] = ()
    extra: tuple[tuple[str, object], ...] = ()  # unit facts for clip.json (label, split, ...)


def _clip_words(words: tuple[Word, ...], a: float, b: float) -> tuple[Word, ...]:
    """Words that overlap [a, b) seconds, in clip time and cut at its edges."""
    out = []
    for w in words:
        s, e = round(max(w.start, a) - a, 4), round(min(w.end, b) - a, 4)
        if e > s:  # after rounding, as words.json stores them
            out.append(Word(w.text, s, e))
    return tuple(out)


def _clip(people: list[PersonTrack], speaking: list[np.ndarray], a: int, b: int, index: int,
          meta: ClipMeta, source: str, events: tuple[Event, ...]) -> DataClip:
    sa, sb = samples_for(a), samples_for(b)
    motion = DyadMotion(FPS, np.stack([p.poses[a:b] for p in people]),
                        np.stack([p.expressions[a:b] for p in people]), np.zeros((len(people), b - a, 3)),
                        np.stack([p.betas for p in people]), np.stack([s[a:b] for s in speaking]),
                        tuple(p.name for p in people),
                        f"{source} {a / FPS:.3f}-{b / FPS:.3f} s")
    audio = np.stack([p.audio[sa:sb] for p in people])
    words = tuple(_clip_words(p.words, a / FPS, b / FPS) for p in people)
    name = f"{meta.prefix}-{index:03d}"
    info = {"format": f"{FORMAT}-clip", "version": VERSION, "dataset": meta.dataset, "name": name,
            "roles": list(meta.roles), "speaker_only": meta.roles == ("speaker",),
            "people": [p.name for p in people], "start_frame": a, "start_seconds": round(a / FPS, 4),
            "seconds": round((b - a) / FPS, 4), "streams": meta.streams, "hands": meta.hands,
            **dict(meta.extra), "notes": list(meta.notes)}
    t0, t1 = a / FPS, b / FPS
    shifted = tuple(replace(e, time=round(e.time - t0, 4)) for e in events if t0 <= e.time < t1)
    return DataClip(name, motion, audio, words, info, shifted)


def cut_clips(people: list[PersonTrack], speaking: list[np.ndarray], spec: ConvertSpec,
              meta: ClipMeta, source: str,
              events: tuple[Event, ...] = ()) -> tuple[list[DataClip], list[S.Drop]]:
    """Clips of people of equal length, and the seconds lost (invalid, too short, silent).
    `events` (unit time) go to the clip they fall in, shifted to clip time."""
    T = people[0].n_frames
    valid = np.logical_and.reduce([p.valid for p in people])
    quiet = ~np.logical_or.reduce(speaking)
    drops = []
    invalid = int(T - valid.sum())
    if invalid:
        drops.append(S.Drop(S.INVALID, invalid / FPS))
    clips = []
    for a, b in gaps.runs(valid):
        if b - a < spec.min_frames:
            drops.append(S.Drop(S.TOO_SHORT, (b - a) / FPS))
            continue
        for ca, cb in gaps.split_piece(a, b, spec.max_clip_frames, spec.min_frames, quiet):
            clip = _clip(people, speaking, ca, cb, len(clips), meta, source, events)
            if float(np.max(np.abs(clip.audio))) / 32767.0 < SILENCE_PEAK:
                drops.append(S.Drop(S.SILENT, (cb - ca) / FPS))
                continue
            clips.append(clip)
    return clips, drops
