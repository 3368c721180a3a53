"""Convert HoCo-style two-person folders (one folder per conversation) to clips.

HoCo itself is not public; "HoCo-style" is the layout `dyadbot.corpus.iter_clips` already
calls HoCo-like (docs/corpus.md, "Loading"). Every sub-folder of a source is one unit, in
one of two forms:

- joint: `motion.npz` (DyadMotion, P = 2), `audio.wav` (one channel per person, any rate),
  `words.json` (one word list per person), optional `events.csv` — validated by
  `dyadbot.corpus.dataset.load_clip`;
- per person: `person0.<ext>` and `person1.<ext>` motion files (any format
  `dyadbot.importers.load_motion` reads), `person0.wav` and `person1.wav` (mono), and
  optionally word timings `person0.json|.TextGrid|.tsv` and the same for person 1.

Output: clips of at most --max-clip-seconds, names `hoco-<folder>-NNN`, 16 kHz audio, the
words and events that fall in each clip. Speaking flags are the motion's own when it has any
(a DyadMotion); otherwise they come from the words (merged over pauses < 0.5 s, backchannels
removed as for Seamless). Every frame is valid (the folder's author vouches for the motion).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from dyadbot.audio import Word, load_audio, read_words
from dyadbot.corpus.dataset import MAX_MISMATCH, load_clip
from dyadbot.corpus.events import KINDS, Event
from dyadbot.data import speaking
from dyadbot.data import summary as S
from dyadbot.data.assemble import ClipMeta, cut_clips
from dyadbot.data.errors import CorruptInput, IncompleteInput, MismatchedInput, SkipItem
from dyadbot.data.person import PersonTrack, fit_length, samples_for, to_pcm16
from dyadbot.data.run import Workers, finish, report, write_unit
from dyadbot.data.spec import FPS, SR, ConvertSpec
from dyadbot.data.writer import check_rules, prepare_output, read_ledger
from dyadbot.errors import InputError
from dyadbot.importers import MOTION_SUFFIXES, load_motion
from dyadbot.motion import DyadMotion

DATASET = "hoco"
WORD_SUFFIXES = (".json", ".TextGrid", ".tsv")

DECISIONS = {
    "layout": "joint (motion.npz P=2 + audio.wav one channel per person + words.json [+ events.csv]) "
              "or per person (person0/person1 motion + person0.wav/person1.wav [+ word files])",
    "speaking": "the motion's own flags when any is set; otherwise from the words, merged over "
                "pauses < 0.5 s, with backchannels (< 1 s, covered by the partner or fillers only) removed",
    "hands": "as given (dyadbot's importers take SMPL-X hand poses as absolute)",
    "validity": "every frame valid",
    "events": "events of known kinds shifted into the clip they fall in; others left out",
}


def discover(sources: tuple[Path, ...]) -> list[Path]:
    """Clip folders: every visible sub-folder of a source (or the source itself if it is one)."""
    found = []
    for src in sources:
        if (src / "motion.npz").is_file() or (src / "person0.wav").is_file():
            found.append(src)
        elif src.is_dir():
            found += sorted(p for p in src.iterdir() if p.is_dir() and not p.name.startswith("."))
    return found


def _first(folder: Path, stem: str, suffixes: tuple[str, ...]) -> Path | None:
    return next((folder / f"{stem}{s}" for s in suffixes if (folder / f"{stem}{s}").is_file()), None)


Parts = tuple[DyadMotion, list[np.ndarray], tuple[tuple[Word, ...], ...], tuple[Event, ...]]


def _joint(folder: Path) -> Parts:
    clip = load_clip(folder, sr=SR)
    if clip.motion.n_people != 2:
        raise MismatchedInput(f"{folder}: motion has {clip.motion.n_people} person(s); "
                              "HoCo-style folders hold two")
    audio = [clip.audio[p] for p in range(2)]
    return clip.motion, audio, clip.words, clip.events


def _per_person(folder: Path) -> Parts:
    people, audio, words = [], [], []
    for p in ("person0", "person1"):
        motion_file, wav = _first(folder, p, MOTION_SUFFIXES), folder / f"{p}.wav"
        if motion_file is None or not wav.is_file():
            raise IncompleteInput(f"{folder}: needs {p}.<motion file> and {p}.wav "
                                  "(or motion.npz + audio.wav)")
        m = load_motion(motion_file)
        if m.n_people != 1:
            raise MismatchedInput(f"{motion_file}: holds {m.n_people} people; a per-person file holds one")
        samples, _ = load_audio(wav, sr=SR)
        if abs(samples.shape[0] / SR - m.duration) > MAX_MISMATCH:
            raise MismatchedInput(f"{wav}: audio {samples.shape[0] / SR:.2f} s and motion {m.duration:.2f} s "
                                  f"differ by more than {MAX_MISMATCH:g} s")
        grid = _first(folder, p, WORD_SUFFIXES)
        people.append(m)
        audio.append(samples)
        words.append(tuple(read_words(grid)) if grid else ())
    T = min(m.n_frames for m in people)
    if abs(people[0].n_frames - people[1].n_frames) > MAX_MISMATCH * people[0].fps:
        raise MismatchedInput(f"{folder}: the two motions differ by more than {MAX_MISMATCH:g} s")
    E = max(m.expressions.shape[2] for m in people)  # e.g. 10 (AMASS) beside 100 (BEAT2): pad with zeros
    trimmed = [DyadMotion(m.fps, m.poses[:, :T], _pad(m.expressions[:, :T], E), m.trans[:, :T], m.betas,
                          m.speaking[:, :T], m.names, m.source) for m in people]
    return DyadMotion.stack(trimmed, f"hoco:{folder.name}"), audio, tuple(words), ()


def _pad(expressions: np.ndarray, size: int) -> np.ndarray:
    return np.pad(expressions, ((0, 0), (0, 0), (0, size - expressions.shape[2])))


def read_folder(folder: Path) -> tuple[list[PersonTrack], list[np.ndarray], tuple[Event, ...], int, tuple[str, ...]]:
    """(two tracks, speaking flags, events of known kinds, events left out, importer notes)."""
    read = _joint if (folder / "motion.npz").is_file() else _per_person
    try:
        with warnings.catch_warnings(record=True) as notes:
            warnings.simplefilter("always")
            motion, audio, words, events = read(folder)
    except SkipItem:
        raise
    except InputError as e:
        raise CorruptInput(str(e) if str(e).startswith(str(folder)) else f"{folder}: {e}") from None
    if abs(motion.fps - FPS) > 1e-6:
        raise MismatchedInput(f"{folder}: motion at {motion.fps:g} fps; the trainer reads {FPS:g} fps")
    T = motion.n_frames
    tracks = [PersonTrack(motion.names[p], motion.poses[p], motion.expressions[p], motion.betas[p],
                          np.ones(T, bool), to_pcm16(fit_length(audio[p], samples_for(T))), words[p])
              for p in range(2)]
    if motion.speaking.any():
        flags = [motion.speaking[p].copy() for p in range(2)]
    else:
        spans = [speaking.word_spans(w) for w in words]
        runs = [speaking.floor_runs(spans[p], spans[1 - p], words[p], speaking.WORD_MERGE_GAP_S) for p in range(2)]
        flags = [speaking.flags(r, T) for r in runs]
    known = tuple(e for e in events if e.kind in KINDS)
    return tracks, flags, known, len(events) - len(known), tuple(str(n.message) for n in notes)


def _convert(task: tuple[Path, ConvertSpec]) -> S.UnitResult:
    folder, spec = task
    key = folder.name
    done = read_ledger(spec.out, DATASET, key)
    if done is not None:
        return done
    try:
        tracks, flags, events, unknown, notes = read_folder(folder)
    except SkipItem as e:
        return S.UnitResult(key, drops=[S.Drop(e.reason, 0.0, str(e))])
    face = bool(np.any([t.expressions for t in tracks]))
    meta = ClipMeta(DATASET, f"hoco-{key}", ("dyad",), {"body": True, "hands": True, "face": face},
                    "as given", notes)
    clips, drops = cut_clips(tracks, flags, spec, meta, f"hoco:{key}", events)
    return write_unit(spec, DATASET, key, tracks[0].seconds, clips, drops, {"events_left_out": unknown})


def convert_hoco(spec: ConvertSpec) -> tuple[S.Summary, Path | None]:
    """Convert every HoCo-style folder under `spec.sources`; (summary, info JSON path or None)."""
    prepare_output(spec.out)
    check_rules(spec.out, DATASET, spec.rules())
    summary = S.Summary(DATASET, "folder")
    folders = [f for f in discover(spec.sources) if f.resolve() != spec.out.resolve()]
    with Workers(spec.jobs, spec.progress) as workers:
        for result in workers.map(_convert, [(f, spec) for f in folders], "hoco"):
            report(result)
            summary.add(result)
    return summary, finish(spec, summary, DECISIONS)
