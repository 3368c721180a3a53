"""Training clips from `--data`, read through the corpus loader, with per-person audio features.

`--data` may be
  - a corpus folder (ours or HoCo-like): one sub-folder per clip with motion.npz, audio.wav
    (one channel per person) and words.json, read by `dyadbot.corpus.iter_clips`;
  - a BEAT2 folder: `<stem>.npz` + `<stem>.wav` pairs, read by `dyadbot.corpus.iter_beat2`
    as speaker-only clips (one person, speaking throughout);
  - a folder of motion `.npz` files without audio, or one such file (any format
    `dyadbot.importers.load_motion` reads): motion only, enough for the VQ-VAEs.
A clip that cannot be used (missing, unreadable, silent, mono for two people, audio and
motion lengths apart, wrong frame rate, a malformed clip.json) is skipped with one
`SkippedClip` warning; after
the folder one `CorpusSkipSummary` warning gives the count. No usable clip is an
`InputError`. Audio features are computed per person (channel p, that person's words) and
can be cached in a folder, keyed by the files' size and time and the FeatureConfig.
Every clip carries a `ClipMarker` (`dyadbot.corpus.marker`): what its clip.json says about roles and
parts (`dyadbot data` writes one), speaker-only for BEAT2 folders, `PLAIN` otherwise.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot.audio import AudioError, AudioFeatures, FeatureConfig, extract_features
from dyadbot.corpus import (
    CorpusClip,
    CorpusSkipSummary,
    LoadReport,
    SkippedClip,
    iter_beat2,
    iter_clips,
)
from dyadbot.corpus.marker import (
    PLAIN,
    ClipMarker,
    ClipMarkerError,
    marker_for_roles,
    read_marker,
)
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion


@dataclass(frozen=True)
class ClipSource:
    """The files one clip came from (the feature cache keys on them)."""

    name: str
    files: tuple[Path, ...] = ()


@dataclass(frozen=True, eq=False)
class Clip:
    """One clip in memory: its motion, when loaded one AudioFeatures per person, and its
    marker (which roles and parts it may train)."""

    name: str
    motion: DyadMotion
    features: tuple[AudioFeatures, ...] | None = None
    source: ClipSource | None = field(default=None, repr=False)
    marker: ClipMarker = PLAIN

    @property
    def n_frames(self) -> int:
        if self.features is None:
            return self.motion.n_frames
        return min(self.motion.n_frames, *(f.n_frames for f in self.features))


@dataclass
class _Tally:
    total: int = 0
    skipped: int = 0


def data_kind(root: Path) -> str:
    """'corpus', 'beat2' or 'motion' for a `--data` path (see the module docstring)."""
    if root.is_file():
        if root.suffix.lower() != ".npz":
            raise InputError(f"--data {root}: give a corpus folder, a BEAT2 folder or a motion .npz file")
        return "motion"
    if not root.is_dir():
        raise InputError(f"--data {root}: no such folder; give a corpus folder (one sub-folder "
                         "per clip, as `dyadbot corpus synth` writes), a BEAT2 folder or a .npz file")
    npz = sorted(root.glob("*.npz"))
    if npz:
        return "beat2" if any(p.with_suffix(".wav").is_file() for p in npz) else "motion"
    if any(p.is_dir() and not p.name.startswith(".") for p in root.iterdir()):
        return "corpus"
    raise InputError(f"--data {root}: no clips found (expected clip sub-folders with motion.npz "
                     "and audio.wav, or .npz files)")


def read_clips(data: str | Path, audio: bool = False, feature_config: FeatureConfig | None = None,
               cache_dir: Path | None = None, notes: bool = True) -> list[Clip]:
    """Every usable clip of `data`; `audio=True` also computes per-person features.

    `notes=False` silences the skip warnings (the other ranks of a torchrun job).
    """
    root = Path(data)
    kind = data_kind(root)
    cfg = feature_config or FeatureConfig()
    tally = _Tally()
    clips: list[Clip] = []
    with warnings.catch_warnings():
        warnings.simplefilter("always" if notes else "ignore", SkippedClip)  # one per clip
        warnings.filterwarnings("ignore", category=CorpusSkipSummary)  # ours comes below
        if kind == "motion":
            if audio:
                raise InputError(f"--data {root}: this model trains on audio, but these are motion "
                                 "files only; give a corpus folder or BEAT2 .npz + .wav pairs")
            clips = list(_motion_clips(root, tally))
        else:
            report = LoadReport()
            load = iter_clips if kind == "corpus" else iter_beat2
            for cc in load(root, sr=cfg.sr, report=report):
                clip = _with_features(cc, kind, audio, cfg, cache_dir)
                if clip is None:
                    tally.skipped += 1
                else:
                    clips.append(clip)
            tally.total, tally.skipped = report.used + report.skipped, tally.skipped + report.skipped
    if tally.skipped and notes:
        warnings.warn(f"{root}: skipped {tally.skipped} of {tally.total} clip(s); used "
                      f"{len(clips)}", CorpusSkipSummary, stacklevel=2)
    if not clips:
        raise InputError(f"--data {root}: none of the {tally.total} clip(s) could be used; "
                         "see the notes above")
    return clips


def _skip(where: Path | str, why: str) -> None:
    warnings.warn(f"{where}: skipped: {why}", SkippedClip, stacklevel=3)


def _motion_clips(root: Path, tally: _Tally) -> Iterator[Clip]:
    from dyadbot.importers import load_motion

    for path in [root] if root.is_file() else sorted(root.glob("*.npz")):
        tally.total += 1
        try:
            motion = load_motion(path)
        except InputError as e:
            tally.skipped += 1
            _skip(path, str(e).replace(f"{path}: ", ""))
            continue
        yield Clip(path.stem, motion, None, ClipSource(path.stem, (path,)))


def _with_features(cc: CorpusClip, kind: str, audio: bool, cfg: FeatureConfig,
                   cache_dir: Path | None) -> Clip | None:
    """The training Clip of a loaded corpus clip (features when `audio`); None if unusable."""
    where = cc.folder if kind == "corpus" else cc.folder / f"{cc.name}.npz"
    files = ((cc.folder / "audio.wav", cc.folder / "words.json") if kind == "corpus"
             else (cc.folder / f"{cc.name}.wav",))
    src = ClipSource(cc.name, files)
    if abs(cc.motion.fps - cfg.fps) > 1e-6:
        _skip(where, f"motion is at {cc.motion.fps:g} fps but features are at {cfg.fps:g} fps; "
                     "resample the motion")
        return None
    try:
        marker = (read_marker(cc.folder, cc.motion.n_people) if kind == "corpus"
                  else marker_for_roles(cc.roles))
    except ClipMarkerError as e:
        _skip(where, str(e))
        return None
    if not audio:
        return Clip(cc.name, cc.motion, None, src, marker)
    try:
        feats = tuple(_features(cc, src, p, cfg, cache_dir) for p in range(cc.motion.n_people))
    except AudioError as e:
        _skip(where, f"audio features failed ({e})")
        return None
    return Clip(cc.name, cc.motion, feats, src, marker)


def _features(cc: CorpusClip, src: ClipSource, person: int, cfg: FeatureConfig,
              cache_dir: Path | None) -> AudioFeatures:
    words = cc.words[person] if person < len(cc.words) else ()
    path = _cache_path(src, person, cfg, cache_dir) if cache_dir is not None else None
    if path is not None and path.is_file():
        with np.load(path) as z:
            return AudioFeatures(**{k: z[k] for k in z.files if k != "fps"}, fps=float(z["fps"]))
    feats = extract_features(cc.audio[person], cc.sr, words or None, cfg)
    if path is not None:
        from dyadbot.atomic import atomic_output

        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, fps=np.float64(feats.fps),
                     **{k: getattr(feats, k) for k in AudioFeatures.__dataclass_fields__ if k != "fps"})
    return feats


def _cache_path(src: ClipSource, person: int, cfg: FeatureConfig, cache_dir: Path) -> Path:
    stats = [[str(f.resolve()), f.stat().st_size, f.stat().st_mtime_ns] for f in src.files
             if f.is_file()]
    key = json.dumps([stats, person, cfg.to_dict()], sort_keys=True)
    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    return Path(cache_dir) / f"{src.name}.p{person}.{digest}.npz"
