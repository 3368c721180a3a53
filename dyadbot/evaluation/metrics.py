"""One row's metrics from its motion for every held-out clip (one list per seed).

`Evaluator` prepares the held-out clips once (role masks, audio onsets, the ground truth's
feature sets) and scores any row against them: the distribution metrics (FGD, FD on poses
and velocities, Var) on the row's speaker and listener motion, the aligned ones (BC, face
L2/LVD, CCC, TLCC, rules) frame by frame against the ground truth of the same clip.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from dyadbot.corpus.dataset import CorpusClip
from dyadbot.evaluation import beat, rules
from dyadbot.evaluation.correlation import LagCorrelation, ccc_columns, zscore
from dyadbot.evaluation.extractor import FgdExtractor
from dyadbot.evaluation.face import face_errors
from dyadbot.evaluation.features import (
    BODY_6D_DIM,
    FACE_EXPR,
    GESTURE_6D_DIM,
    GESTURE_JOINTS,
    angular_velocity,
    arm_speed,
    face_vector,
    gesture_features,
    motion_energy,
    nod_signal,
)
from dyadbot.evaluation.frechet import frechet_distance
from dyadbot.evaluation.results import DyadMetrics, RoleMetrics, RuleMetrics
from dyadbot.evaluation.roles import ROLES, role_masks, role_windows
from dyadbot.evaluation.variation import SeedVariation, TimeVariation
from dyadbot.motion import DyadMotion

FGD_HOP = 16  # frames between FGD windows
TLCC_MAX_LAG_S = 2.0
FACE_DIM = 3 + FACE_EXPR


@dataclass
class Sample:
    """A row's motion for one held-out clip; `set_speaking` (2, T) says which of its frames
    are speaker / listener motion in the distribution metrics (the held-out flags, except
    for the random-clip baseline, whose own flags are used)."""

    motion: DyadMotion
    set_speaking: np.ndarray


@dataclass
class HeldOut:
    clip: CorpusClip
    masks: dict[str, np.ndarray]  # role → (2, T), from the ground-truth flags
    onsets: tuple[np.ndarray, ...]  # each person's audio onsets inside their turns (s)
    face: bool = True  # False: the clip's face is not real data (clip.json), left out of scores

    @property
    def motion(self) -> DyadMotion:
        return self.clip.motion


@dataclass
class Sets:
    """Pooled distribution sets of one role."""

    pose: np.ndarray
    vel: np.ndarray
    latent: np.ndarray


def align(motion: DyadMotion, n_frames: int) -> DyadMotion:
    """Crop or pad (repeating the last frame) a motion to `n_frames`."""
    if motion.n_frames == n_frames:
        return motion
    idx = np.minimum(np.arange(n_frames), motion.n_frames - 1)
    return DyadMotion(motion.fps, motion.poses[:, idx], motion.expressions[:, idx],
                      motion.trans[:, idx], motion.betas, motion.speaking[:, idx], motion.names,
                      motion.source)


class Evaluator:
    def __init__(self, clips: list[CorpusClip], extractor: FgdExtractor,
                 faceless: Collection[str] = ()):
        self.extractor = extractor
        self.held = []
        for c in clips:
            masks = role_masks(c.motion.speaking)
            fps = c.motion.fps
            onsets = []
            for p in range(c.motion.n_people):
                t = beat.audio_onsets(c.audio[p], c.sr)
                f = np.clip(np.round(t * fps).astype(int), 0, c.motion.n_frames - 1)
                onsets.append(t[masks["speaker"][p][f]])
            self.held.append(HeldOut(c, masks, tuple(onsets), c.name not in faceless))
        gt = [Sample(h.motion, h.motion.speaking) for h in self.held]
        self.ref = self.sets(gt)
        self.halves = (self.sets(gt, half=0), self.sets(gt, half=1))

    @property
    def fps(self) -> float:
        return self.held[0].motion.fps

    # --- distribution sets ---------------------------------------------------------------
    def sets(self, samples: list[Sample], half: int | None = None) -> dict[str, Sets]:
        """Pooled sets of every clip; `half` 0 / 1: only the first / second half of each."""
        pose = {r: [] for r in ROLES}
        vel = {r: [] for r in ROLES}
        windows = {r: [] for r in ROLES}
        W = self.extractor.window
        for s in samples:
            m, fps = s.motion, s.motion.fps
            masks = role_masks(s.set_speaking)
            keep = np.ones(m.n_frames, bool)
            if half is not None:
                keep[:] = (np.arange(m.n_frames) < m.n_frames // 2) == (half == 0)
            for p in range(m.n_people):
                g = gesture_features(m.poses[p])
                v = angular_velocity(m.poses[p], GESTURE_JOINTS, fps)
                for r in ROLES:
                    k = masks[r][p] & keep
                    pose[r].append(g[k])
                    vel[r].append(v[k[1:] & k[:-1]])
                for person, start, r in role_windows(s.set_speaking, W, FGD_HOP):
                    if person == p and keep[start:start + W].all():
                        windows[r].append(g[start:start + W])
        out = {}
        for r in ROLES:
            lat = (self.extractor.embed(np.stack(windows[r])) if windows[r]
                   else np.zeros((0, self.extractor.latent_dim)))
            out[r] = Sets(_cat(pose[r], GESTURE_6D_DIM), _cat(vel[r], 3 * len(GESTURE_JOINTS)), lat)
        return out

    # --- one seed of one row -------------------------------------------------------------
    def score(self, samples: list[Sample], reference: bool = False
              ) -> tuple[dict[str, RoleMetrics], DyadMetrics, RuleMetrics]:
        """Metrics of one seed's samples (one per held-out clip, in order). With
        `reference=True` the samples are the ground truth: the Fréchet distances compare the
        first against the second half of every clip and the per-frame comparisons with itself
        are left out."""
        if len(samples) != len(self.held):
            raise ValueError("one sample per held-out clip")
        out = {r: RoleMetrics() for r in ROLES}
        if reference:
            a, b = self.halves
            for r in ROLES:
                out[r].fgd = frechet_distance(a[r].latent, b[r].latent)
                out[r].fd_pose = frechet_distance(a[r].pose, b[r].pose)
                out[r].fd_vel = frechet_distance(a[r].vel, b[r].vel)
        else:
            sets = self.sets(samples)
            for r in ROLES:
                out[r].fgd = frechet_distance(sets[r].latent, self.ref[r].latent)
                out[r].fd_pose = frechet_distance(sets[r].pose, self.ref[r].pose)
                out[r].fd_vel = frechet_distance(sets[r].vel, self.ref[r].vel)
        tv = {r: TimeVariation() for r in ROLES}
        l2 = {r: [] for r in ROLES}
        lvd = {r: [] for r in ROLES}
        body = {r: ([], []) for r in ROLES}
        face = {r: ([], []) for r in ROLES}
        bc_d = []
        lag = LagCorrelation(int(round(TLCC_MAX_LAG_S * self.fps)))
        nods, strokes = rules.NodTiming(), rules.StrokeLift()
        for h, s in zip(self.held, samples, strict=True):
            m, gt, fps = s.motion, h.motion, h.motion.fps
            set_masks = role_masks(s.set_speaking)
            P = gt.n_people
            energy = [zscore(motion_energy(m.poses[p], fps)) for p in range(P)]
            for p in range(P):
                g, g_gt = gesture_features(m.poses[p]), gesture_features(gt.poses[p])
                fv, fg = face_vector(m.poses[p], m.expressions[p]), face_vector(gt.poses[p], gt.expressions[p])
                for r in ROLES:
                    tv[r].add(g, set_masks[r][p])
                    k = h.masks[r][p]
                    if not reference:
                        body[r][0].append(g[k, :BODY_6D_DIM])
                        body[r][1].append(g_gt[k, :BODY_6D_DIM])
                    if not reference and h.face:
                        e2, ev = face_errors(fv, fg, k)
                        l2[r].append(e2)
                        lvd[r].append(ev)
                        face[r][0].append(fv[k])
                        face[r][1].append(fg[k])
                speed = arm_speed(m.poses[p], fps)
                bc_d.append(beat.beat_distances(h.onsets[p], beat.motion_beats(speed, fps)))
                strokes.add(rules.event_times(h.clip.events, "gesture_stroke", p), speed,
                            h.masks["speaker"][p], fps)
                if P == 2:
                    o = 1 - p
                    if energy[p] is not None and energy[o] is not None:
                        lag.add(energy[p], energy[o], h.masks["speaker"][p])
                    nods.add(rules.event_times(h.clip.events, "phrase_end", o),
                             rules.detect_nods(nod_signal(m.poses[p]), fps),
                             h.masks["listener"][p], fps)
        out["speaker"].bc = beat.bc_of_distances(np.concatenate(bc_d))
        for r in ROLES:
            out[r].var_time = tv[r].value()
            if not reference:
                out[r].face_l2 = _pooled_mean(l2[r])
                out[r].face_lvd = _pooled_mean(lvd[r])
                out[r].ccc_body = ccc_columns(_cat(body[r][0], BODY_6D_DIM), _cat(body[r][1], BODY_6D_DIM))
                out[r].ccc_face = ccc_columns(_cat(face[r][0], FACE_DIM), _cat(face[r][1], FACE_DIM))
        peak, at = lag.peak()
        zero = lag.curve()[lag.max_lag]
        dyad = DyadMetrics(peak, at / self.fps if np.isfinite(peak) else float("nan"), float(zero))
        rule = RuleMetrics(nods.hit_rate, nods.chance, nods.delay, strokes.lift, strokes.control)
        return out, dyad, rule

    def seed_variation(self, seeds: list[list[Sample]]) -> dict[str, float]:
        """Var (seeds) of a row generated with several seeds."""
        out = {}
        for r in ROLES:
            sv = SeedVariation()
            for i, h in enumerate(self.held):
                for p in range(h.motion.n_people):
                    stack = np.stack([gesture_features(s[i].motion.poses[p]) for s in seeds])
                    sv.add(stack, h.masks[r][p])
            out[r] = sv.value()
        return out


def _cat(parts: list[np.ndarray], dim: int) -> np.ndarray:
    parts = [p for p in parts if len(p)]
    return np.concatenate(parts) if parts else np.zeros((0, dim))


def _pooled_mean(parts: list[np.ndarray]) -> float:
    x = np.concatenate(parts) if parts else np.zeros(0)
    return float(x.mean()) if x.size else float("nan")
