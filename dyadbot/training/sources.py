"""Reading training clips: the thin layer between folders on disk and `Clip` objects.

`--data` may be
  - a corpus folder: one sub-folder per clip with motion.npz (DyadMotion) and optionally
    audio.wav (one channel per person) and words.json;
  - a folder of DyadMotion .npz files (e.g. BEAT2 converted by `dyadbot retarget`'s readers);
  - a single DyadMotion .npz file.
A clip that cannot be used is skipped with one warning, and the count is reported; no usable
clip at all is an `InputError`. Audio features are computed per person (channel p) and can
be cached in a folder, keyed by the clip, the file's size and time, and the FeatureConfig.
Everything else (windows, roles, statistics) works on `Clip` objects, so tests build clips
from `DyadMotion`s in memory.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot.audio import AudioError, AudioFeatures, FeatureConfig, extract_features, load_audio
from dyadbot.errors import InputError
from dyadbot.motion import DyadMotion

MOTION_FILE = "motion.npz"
AUDIO_FILE = "audio.wav"
WORDS_FILE = "words.json"
MAX_AUDIO_MISMATCH_S = 0.5


@dataclass(frozen=True)
class ClipSource:
    """Where one clip's files are."""

    name: str
    motion: Path
    audio: Path | None = None
    words: Path | None = None


@dataclass(frozen=True, eq=False)
class Clip:
    """One clip in memory: its motion and, when loaded, one AudioFeatures per person."""

    name: str
    motion: DyadMotion
    features: tuple[AudioFeatures, ...] | None = None
    source: ClipSource | None = field(default=None, repr=False)

    @property
    def n_frames(self) -> int:
        if self.features is None:
            return self.motion.n_frames
        return min(self.motion.n_frames, *(f.n_frames for f in self.features))


def find_sources(root: str | Path) -> list[ClipSource]:
    """The clips under `root`, sorted by name (see the module docstring for the layouts)."""
    root = Path(root)
    if root.is_file():
        if root.suffix.lower() != ".npz":
            raise InputError(f"--data {root}: give a corpus folder or a DyadMotion .npz file")
        return [ClipSource(root.stem, root)]
    if not root.is_dir():
        raise InputError(f"--data {root}: no such folder; give a corpus folder "
                         "(one sub-folder per clip with motion.npz) or a .npz file")
    out = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        if (sub / MOTION_FILE).is_file():
            audio, words = sub / AUDIO_FILE, sub / WORDS_FILE
            out.append(ClipSource(sub.name, sub / MOTION_FILE, audio if audio.is_file() else None,
                                  words if words.is_file() else None))
    out += [ClipSource(p.stem, p) for p in sorted(root.glob("*.npz"))]
    if not out:
        raise InputError(f"--data {root}: no clips found (expected sub-folders with "
                         f"{MOTION_FILE}, or .npz files)")
    return out


def load_clips(sources: Sequence[ClipSource], audio: bool = False,
               feature_config: FeatureConfig | None = None,
               cache_dir: Path | None = None) -> list[Clip]:
    """Load every usable clip; `audio=True` also computes per-person features (needs audio)."""
    clips, skipped = [], 0
    for src in sources:
        try:
            clips.append(load_clip(src, audio, feature_config, cache_dir))
        except InputError as e:
            warnings.warn(f"skipping clip {src.name}: {e}", stacklevel=2)
            skipped += 1
    if skipped:
        warnings.warn(f"{skipped} of {len(sources)} clip(s) skipped", stacklevel=2)
    if not clips:
        raise InputError(f"none of the {len(sources)} clip(s) could be used; see the notes above")
    return clips


def load_clip(src: ClipSource, audio: bool = False, feature_config: FeatureConfig | None = None,
              cache_dir: Path | None = None) -> Clip:
    """One clip; raises InputError (one line) when it cannot be used."""
    motion = DyadMotion.load(src.motion)
    if not audio:
        return Clip(src.name, motion, None, src)
    if src.audio is None:
        raise InputError(f"{src.motion.parent}: no {AUDIO_FILE} beside the motion; "
                         "this model trains on audio")
    cfg = feature_config or FeatureConfig()
    if abs(cfg.fps - motion.fps) > 1e-6:
        raise InputError(f"{src.motion}: motion is at {motion.fps:g} fps but features are at "
                         f"{cfg.fps:g} fps; resample the motion")
    feats = tuple(_cached_features(src, p, motion.n_people, cfg, cache_dir)
                  for p in range(motion.n_people))
    gap = abs(feats[0].n_frames - motion.n_frames) / motion.fps
    if gap > MAX_AUDIO_MISMATCH_S:
        raise InputError(f"{src.audio}: audio lasts {feats[0].n_frames / cfg.fps:.2f} s but the "
                         f"motion {motion.duration:.2f} s; they must match")
    return Clip(src.name, motion, feats, src)


def person_features(samples: np.ndarray, person: int, n_people: int, sr: int,
                    cfg: FeatureConfig, where: str) -> AudioFeatures:
    """Features of one person's channel of (C, N) samples (a mono file serves one person)."""
    if samples.shape[0] < n_people:
        raise InputError(f"{where}: has {samples.shape[0]} channel(s) for {n_people} people; "
                         "the audio needs one channel per person")
    y = samples[person]
    if not np.any(np.abs(y) > 1e-6):
        raise InputError(f"{where}: channel {person} is silent")
    try:
        return extract_features(y, sr, None, cfg)
    except AudioError as e:
        raise InputError(f"{where}: {e}") from None


def _cached_features(src: ClipSource, person: int, n_people: int, cfg: FeatureConfig,
                     cache_dir: Path | None) -> AudioFeatures:
    path = None
    if cache_dir is not None:
        st = src.audio.stat()
        key = json.dumps([str(src.audio.resolve()), st.st_size, st.st_mtime_ns, person,
                          cfg.to_dict()], sort_keys=True)
        digest = hashlib.sha1(key.encode()).hexdigest()[:16]
        path = Path(cache_dir) / f"{src.name}.p{person}.{digest}.npz"
        if path.is_file():
            with np.load(path) as z:
                return AudioFeatures(**{k: z[k] for k in z.files if k != "fps"},
                                     fps=float(z["fps"]))
    try:
        samples, sr = load_audio(src.audio, sr=cfg.sr, channel="all")
    except AudioError as e:
        raise InputError(str(e)) from None
    feats = person_features(samples, person, n_people, sr, cfg, str(src.audio))
    if path is not None:
        from dyadbot.atomic import atomic_output

        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, fps=np.float64(feats.fps),
                     **{k: getattr(feats, k) for k in AudioFeatures.__dataclass_fields__
                        if k != "fps"})
    return feats
