"""DyadMotion: SMPL-X motion of one or two people, the format every motion source produces.

Arrays (P people, T frames):
    fps          float in 1..1000 (caps: `dyadbot.limits`)
    poses        (P, T, 165) axis-angle, joints in `dyadbot.smplx_layout` order
    expressions  (P, T, E)   E in {10, 50, 100}
    trans        (P, T, 3)   metres
    betas        (P, B)
    speaking     (P, T)      bool
    names        (P,)        str
    source       str         where the motion came from
Stored as `.npz` (read with allow_pickle=False, written atomically).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyadbot import limits
from dyadbot import smplx_layout as L
from dyadbot.arrays import frozen, require_finite
from dyadbot.errors import MotionFormatError
from dyadbot.npz import read_npz, write_npz

FORMAT_KEYS = ("fps", "poses", "expressions", "trans", "betas", "speaking", "names", "source")


@dataclass(frozen=True, eq=False)
class DyadMotion:
    fps: float
    poses: np.ndarray
    expressions: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    speaking: np.ndarray
    names: tuple[str, ...]
    source: str = ""

    def __post_init__(self) -> None:
        where = self.source or "motion"
        fps = limits.check_fps(self.fps, where, MotionFormatError)
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[2] != L.POSE_DIM or poses.shape[0] not in (1, 2):
            raise MotionFormatError(
                f"{where}: 'poses' has shape {poses.shape}; expected (P, T, {L.POSE_DIM}) with P = 1 or 2"
            )
        P, T, _ = poses.shape
        if T < 2:
            raise MotionFormatError(f"{where}: motion has {T} frame(s); at least 2 are needed")
        limits.check_length(T, fps, where, MotionFormatError)
        expr = np.asarray(self.expressions, dtype=np.float64)
        if expr.ndim != 3 or expr.shape[:2] != (P, T) or expr.shape[2] not in L.EXPRESSION_SIZES:
            raise MotionFormatError(
                f"{where}: 'expressions' has shape {expr.shape}; expected ({P}, {T}, E) with E in {L.EXPRESSION_SIZES}"
            )
        trans = np.asarray(self.trans, dtype=np.float64)
        if trans.shape != (P, T, 3):
            raise MotionFormatError(f"{where}: 'trans' has shape {trans.shape}; expected ({P}, {T}, 3)")
        betas = np.asarray(self.betas, dtype=np.float64)
        if betas.ndim != 2 or betas.shape[0] != P:
            raise MotionFormatError(f"{where}: 'betas' has shape {betas.shape}; expected ({P}, B)")
        speaking = np.asarray(self.speaking)
        if speaking.shape != (P, T):
            raise MotionFormatError(f"{where}: 'speaking' has shape {speaking.shape}; expected ({P}, {T})")
        names = tuple(str(n) for n in np.asarray(self.names).reshape(-1))
        if len(names) != P:
            raise MotionFormatError(f"{where}: {len(names)} name(s) for {P} people; give one name per person")
        for key, arr in (("poses", poses), ("expressions", expr), ("trans", trans), ("betas", betas)):
            require_finite(key, arr, where, MotionFormatError)
        set_ = object.__setattr__
        set_(self, "fps", fps)
        set_(self, "poses", frozen(poses))
        set_(self, "expressions", frozen(expr))
        set_(self, "trans", frozen(trans))
        set_(self, "betas", frozen(betas))
        set_(self, "speaking", frozen(speaking, dtype=bool))
        set_(self, "names", names)
        set_(self, "source", str(self.source))

    # --- shape ---------------------------------------------------------------------------
    @property
    def n_people(self) -> int:
        return self.poses.shape[0]

    @property
    def n_frames(self) -> int:
        return self.poses.shape[1]

    @property
    def duration(self) -> float:
        """Seconds covered by the frames (T / fps)."""
        return self.n_frames / self.fps

    def person(self, i: int) -> DyadMotion:
        """The motion of person `i` alone (P = 1)."""
        if not 0 <= i < self.n_people:
            raise MotionFormatError(f"{self.source or 'motion'}: no person {i + 1}; it has {self.n_people}")
        s = slice(i, i + 1)
        return DyadMotion(self.fps, self.poses[s], self.expressions[s], self.trans[s],
                          self.betas[s], self.speaking[s], self.names[s], self.source)

    @classmethod
    def single(cls, fps, poses, expressions=None, trans=None, betas=None, speaking=None,
               name: str = "person", source: str = "") -> DyadMotion:
        """Build a one-person motion from (T, …) arrays; missing parts are zeros."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 2:
            raise MotionFormatError(f"{source or 'motion'}: poses have shape {poses.shape}; expected (T, 165)")
        T = poses.shape[0]
        expressions = np.zeros((T, 10)) if expressions is None else expressions
        trans = np.zeros((T, 3)) if trans is None else trans
        betas = np.zeros(10) if betas is None else np.asarray(betas).reshape(-1)
        speaking = np.zeros(T, bool) if speaking is None else speaking
        return cls(fps, poses[None], np.asarray(expressions)[None], np.asarray(trans)[None],
                   betas[None], np.asarray(speaking)[None], (name,), source)

    @classmethod
    def stack(cls, people: list[DyadMotion], source: str = "") -> DyadMotion:
        """Put one-person motions side by side (same fps, same length, same E)."""
        if len({m.fps for m in people}) != 1 or len({m.n_frames for m in people}) != 1:
            raise MotionFormatError("motions to combine must share fps and length")
        B = max(m.betas.shape[1] for m in people)
        betas = np.stack([np.pad(m.betas[0], (0, B - m.betas.shape[1])) for m in people])
        return cls(people[0].fps,
                   np.concatenate([m.poses for m in people]),
                   np.concatenate([m.expressions for m in people]),
                   np.concatenate([m.trans for m in people]), betas,
                   np.concatenate([m.speaking for m in people]),
                   tuple(n for m in people for n in m.names), source)

    # --- files ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the motion to `path` (.npz), atomically; the same motion always gives the same bytes."""
        write_npz(path, {
            "fps": np.float64(self.fps), "poses": self.poses.astype(np.float32),
            "expressions": self.expressions.astype(np.float32),
            "trans": self.trans.astype(np.float32), "betas": self.betas.astype(np.float32),
            "speaking": self.speaking, "names": np.array(self.names, dtype=str),
            "source": np.array(self.source, dtype=str),
        })

    @classmethod
    def load(cls, path: str | Path) -> DyadMotion:
        """Read a DyadMotion .npz written by `save`."""
        data = read_npz(path, MotionFormatError)
        missing = [k for k in FORMAT_KEYS if k not in data]
        if missing:
            raise MotionFormatError(
                f"{path}: not a DyadMotion file (missing {', '.join(missing)}); "
                "use `dyadbot retarget` with a BEAT2, AMASS or SHOW file, or re-save it"
            )
        source = str(data["source"]) or str(path)
        try:
            fps = float(np.asarray(data["fps"]).reshape(-1)[0])
            limits.check_fps(fps, str(path), MotionFormatError)
            return cls(fps, data["poses"], data["expressions"], data["trans"], data["betas"],
                       data["speaking"], tuple(np.asarray(data["names"]).reshape(-1).tolist()), source)
        except MotionFormatError as e:
            msg = str(e)
            raise MotionFormatError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        except (TypeError, ValueError, IndexError) as e:
            raise MotionFormatError(f"{path}: malformed DyadMotion file ({e}); re-save it") from None
