"""Training windows from clips: roles, train/validation split, normalisation, torch datasets.

Audio features are normalised with one `FeatureStats` fitted on the training segments
(`fit_feature_stats`); a model picks its input columns with `content_columns`.

Roles: a window of one person's motion is a *speaker* window when that person speaks in at
least half of its frames, otherwise a *listener* window. A clip's `ClipMarker` (clip.json)
narrows that: a speaker-only clip never gives listener windows (every one of its windows is
a speaker window for the speaker VQ-VAEs, `stream_windows`), and a part marked absent gives
no windows to its streams. Split: clips are held out whole when
`val_fraction × clips >= 1`; with fewer clips the last `val_fraction` of every clip is.
Windows start every `hop` frames and never cross the split. Datasets return dicts of tensors
and are deterministic per index (all randomness lives in the training step, under the
loop's seeded generators), which keeps resumed runs bit-for-bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from dyadbot.audio import FEATURE_NAMES, AudioFeatures, FeatureStats
from dyadbot.errors import InputError
from dyadbot.modelformat.parts import PARTS, part_features, stream
from dyadbot.training.sources import Clip

UNKNOWN_IDENTITY = 0


@dataclass(frozen=True)
class Segment:
    """Frames [start, end) of one person of one clip."""

    clip: int
    person: int
    start: int
    end: int


@dataclass(frozen=True)
class Split:
    train: tuple[Segment, ...]
    val: tuple[Segment, ...]
    val_clips: tuple[str, ...]  # names of clips held out whole (empty for a time split)


def split_clips(clips: Sequence[Clip], val_fraction: float, seed: int) -> Split:
    """Deterministic train/validation segments, one per clip and person."""
    n = len(clips)
    rng = np.random.default_rng(seed)
    train, val = [], []
    n_val = int(np.floor(val_fraction * n))
    if n_val >= 1 and n - n_val >= 1:
        held = set(rng.permutation(n)[:n_val].tolist())
        for c, clip in enumerate(clips):
            for p in range(clip.motion.n_people):
                (val if c in held else train).append(Segment(c, p, 0, clip.n_frames))
        return Split(tuple(train), tuple(val), tuple(sorted(clips[c].name for c in held)))
    for c, clip in enumerate(clips):
        cut = clip.n_frames - int(round(val_fraction * clip.n_frames))
        for p in range(clip.motion.n_people):
            train.append(Segment(c, p, 0, cut))
            if cut < clip.n_frames:
                val.append(Segment(c, p, cut, clip.n_frames))
    return Split(tuple(train), tuple(val), ())


def role_windows(clips: Sequence[Clip], segments: Sequence[Segment], role: str | None,
                 seq_len: int, hop: int, part: str | None = None) -> list[tuple[int, int]]:
    """(segment index, start frame) of every window whose person is in `role` (None: any).

    A speaker-only clip gives no listener windows; with `part`, a clip whose marker says
    that part carries no real data gives none at all.
    """
    out = []
    for s, seg in enumerate(segments):
        marker = clips[seg.clip].marker
        if (role == "listener" and marker.speaker_only) or (part is not None
                                                            and part not in marker.parts):
            continue
        speaking = clips[seg.clip].motion.speaking[seg.person]
        for start in range(seg.start, seg.end - seq_len + 1, hop):
            if role is not None:
                frac = float(speaking[start:start + seq_len].mean())
                if (frac >= 0.5) != (role == "speaker"):
                    continue
            out.append((s, start))
    return out


@dataclass(frozen=True)
class MotionStats:
    """Per-column mean and std of a part's features, fitted on training windows."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, arrays: Sequence[np.ndarray], floor: float = 1e-3) -> MotionStats:
        x = np.concatenate([np.asarray(a, np.float64) for a in arrays])
        return cls(x.mean(axis=0).astype(np.float32),
                   np.maximum(x.std(axis=0), floor).astype(np.float32))

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> MotionStats:
        return cls(np.asarray(d["mean"], np.float32), np.asarray(d["std"], np.float32))


class IdentityTable:
    """Person names → embedding ids; id 0 is the unknown identity."""

    def __init__(self, names: Sequence[str]):
        self.names = tuple(sorted(set(names)))
        self._ids = {n: i + 1 for i, n in enumerate(self.names)}

    def __len__(self) -> int:
        return len(self.names) + 1

    def id(self, name: str) -> int:
        return self._ids.get(name, UNKNOWN_IDENTITY)

    @classmethod
    def of(cls, clips: Sequence[Clip]) -> IdentityTable:
        return cls([n for c in clips for n in c.motion.names])


def segment_part(clips: Sequence[Clip], seg: Segment, part: str, n_expr: int) -> np.ndarray:
    """(end - start, part_dim) features of one segment's frames."""
    m = clips[seg.clip].motion
    sl = slice(seg.start, seg.end)
    return part_features(m.poses[seg.person, sl], m.expressions[seg.person, sl], part, n_expr)


def data_description(clips: Sequence[Clip], source: str = "") -> dict:
    """What a model was trained on, for its checkpoint and the model manifest.

    Marked clips are counted only when there are any, so a corpus without clip.json is
    described exactly as before markers were read.
    """
    seconds = sum(c.n_frames / c.motion.fps for c in clips)
    out = {"source": source, "clips": len(clips), "hours": round(seconds / 3600, 4),
           "people": len({n for c in clips for n in c.motion.names}),
           "dyadic_clips": sum(c.motion.n_people == 2 for c in clips)}
    speaker_only = sum(c.marker.speaker_only for c in clips)
    if speaker_only:
        out["speaker_only_clips"] = speaker_only
    for part in PARTS:
        missing = sum(part not in c.marker.parts for c in clips)
        if missing:
            out[f"clips_without_{part}"] = missing
    return out


def segment_features(feats: AudioFeatures, start: int, end: int) -> AudioFeatures:
    """Frames [start, end) of one person's audio features."""
    return AudioFeatures(**{k: getattr(feats, k)[start:end] for k in FEATURE_NAMES}, fps=feats.fps)


def fit_feature_stats(clips: Sequence[Clip], segments: Sequence[Segment]) -> FeatureStats:
    """FeatureStats over every feature of the training segments (shared by every model)."""
    feats = [segment_features(clips[s.clip].features[s.person], s.start, s.end) for s in segments]
    return FeatureStats.fit(feats, FEATURE_NAMES)


def content_columns(stats: FeatureStats, names: Sequence[str]) -> np.ndarray:
    """Columns of the normalised full feature matrix that hold `names`, in that order."""
    where = {n: (a, b) for n, a, b in stats.layout}
    return np.concatenate([np.arange(*where[n]) for n in names])


class WindowDataset(Dataset):
    """Fixed-length windows cut from per-segment arrays: item = {field: (seq_len, D) tensor}.

    `fields` maps a name to one float32 array per segment (all (frames, D_field), aligned
    with the segment's frames); `ids` optionally gives each segment an integer (identity).
    """

    def __init__(self, fields: dict[str, list[np.ndarray]], windows: list[tuple[int, int]],
                 seq_len: int, offsets: Sequence[int], ids: Sequence[int] | None = None):
        if not windows:
            raise InputError(f"no training windows of {seq_len} frames: the clips are too short "
                             "or no person is in the needed role; add data or lower seq_len")
        self.fields = {k: [torch.from_numpy(np.ascontiguousarray(a, np.float32)) for a in v]
                       for k, v in fields.items()}
        self.windows = windows
        self.seq_len = seq_len
        self.offsets = list(offsets)
        self.ids = list(ids) if ids is not None else None

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        s, start = self.windows[i]
        a = start - self.offsets[s]
        item = {k: v[s][a:a + self.seq_len] for k, v in self.fields.items()}
        if self.ids is not None:
            item["identity"] = torch.tensor(self.ids[s], dtype=torch.long)
        return item


def stream_windows(clips: Sequence[Clip], segments: Sequence[Segment], stream_name: str,
                   n_expr: int, seq_len: int, hop: int) -> tuple[list[np.ndarray], list[tuple[int, int]]]:
    """A stream's per-segment feature arrays and its role windows.

    A speaker-only clip gives every window to the speaker streams (its person has no other
    role) and none to the listener streams; a clip without real data for the stream's part
    gives none.
    """
    st = stream(stream_name)
    windows = []
    for i, seg in enumerate(segments):
        role = None if st.role == "speaker" and clips[seg.clip].marker.speaker_only else st.role
        windows += [(i, a) for _, a in role_windows(clips, [seg], role, seq_len, hop, st.part)]
    used = sorted({s for s, _ in windows})
    arrays = [segment_part(clips, seg, st.part, n_expr) if i in used else
              np.zeros((0, 0), np.float32) for i, seg in enumerate(segments)]
    return arrays, windows

