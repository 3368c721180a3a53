"""The incremental generator: features and speaking flags in, both people's motion frames out.

Offline generation and streaming run this same object (offline pushes everything and calls
`finish`), and every graph is run on windows that either hold a frame's whole receptive
field or end where the conversation or a role segment really ends, so the frames it emits
do not depend on how the input was chunked. Live generation runs it too, in the causal
mode chosen at construction: what a decision may wait for, per mode, is in
`dyadbot.generator.modes` (roles, codes and features read ahead, step joins, flags).

Per window step t (4 frames): the speaker is `roles[t]` (RoleTracker over the flags); the
conditioning of t is the audio/style encoders over the speaker's normalised features
(computed for both role assignments at once, batch 2); the chain sampler draws the five
codes. Each person's motion is a list of role segments: while speaking, body and hands come
from the speaker VQ decoders and the face from the face regressor; while listening, body,
hands and face from the listener VQ decoders. At a role swap at step t both people's last
frames are re-encoded with the other role's VQ encoders; those codes seed the new segments
(decoder context) and a fresh transformer cache (the last `history` steps), and the offset
between the old motion and the new decoding at frame 4t−1 fades out over `fade_frames`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dyadbot.audio.voice import VoiceNormaliser
from dyadbot.blas_threads import capped
from dyadbot.generator.buffers import FrameBuffer
from dyadbot.generator.chain import ChainSampler
from dyadbot.generator.model import GeneratorModel, part_spans
from dyadbot.generator.modes import EXACT, Mode
from dyadbot.generator.roles import RoleTracker, step_flags
from dyadbot.generator.sampling import SamplingSettings
from dyadbot.generator.smoothing import WindowSmoother
from dyadbot.modelformat.parts import PARTS, ROLES, STREAMS, TOKEN_ORDER

# (role, part) → its token's slot within a window step, from the model format's token order
SLOT_OF = {(STREAMS[s].role, STREAMS[s].part): i for i, s in enumerate(TOKEN_ORDER)}
# role → part → its VQ stream, or None where no token carries it (the speaker's face: regressed)
ROLE_STREAMS = {role: {part: STREAMS[f"{role}_{part}"].name if (role, part) in SLOT_OF else None
                       for part in PARTS} for role in ROLES}


DEFAULT_STYLE_GUIDANCE = 3.0  # the emotion edit's push: 3× the style's own effect (measured)
MAX_GUIDANCE = 10.0  # style guidance above this leaves the motion the model knows
# the emotion edit's style input: own + 6·(style − own) (measured, decision 29)
DEFAULT_STYLE_STRENGTH = 6.0
MAX_STRENGTH = 10.0  # beyond it the style input is far outside what the model was trained on


def guidance_problem(g: float) -> str | None:
    """Why `g` cannot be a style guidance (one line), or None; the one range check of the
    engine, `generate --style-guidance` and `dyadbot evaluate`."""
    return None if 0.0 <= g <= MAX_GUIDANCE else f"must be within 0–{MAX_GUIDANCE:g}, got {g:g}"


def strength_problem(a: float) -> str | None:
    """Why `a` cannot be a style strength (one line), or None (engine, CLI, evaluate)."""
    return None if 0.0 <= a <= MAX_STRENGTH else f"must be within 0–{MAX_STRENGTH:g}, got {a:g}"


@dataclass(frozen=True)
class GenerationSettings:
    """How to generate; `None` sizes come from the model."""

    sampling: SamplingSettings = field(default_factory=SamplingSettings)
    overlap: int | None = None  # steps kept when the cache is full (default block_steps // 2)
    history: int | None = None  # steps of re-encoded history at a role swap (default overlap)
    fade_frames: int = 8
    min_turn_steps: int = 4
    style: np.ndarray | None = None  # (style_dim,) fixed style vector (emotion editing)
    # how far to push the motion towards `style`: codes are drawn from own + g·(styled − own)
    # logits, own = the conversation's own style (1: the styled logits alone; 0: no edit;
    # docs/generator.md, "Emotion editing"). Unused without a style.
    style_guidance: float = DEFAULT_STYLE_GUIDANCE
    # how far the style input itself is moved: own + a·(style − own), own = the
    # conversation's own style at each step (1: the style as given, 0: no edit; decision
    # 29). Unused without a style.
    style_strength: float = DEFAULT_STYLE_STRENGTH
    chunk_steps: int = 64  # most steps handled per graph call when much input is waiting
    # Gaussian smoothing of the body and hands, in frames (0: off; None: the engine mode's
    # default, `Mode.smooth_sigma`); frames wait ceil(2·sigma) more (generator.smoothing)
    smooth_sigma: float | None = None
    # the same for a person's listening frames (None: the mode's `listener_smooth_sigma`,
    # or `smooth_sigma` where that is given and this is not)
    listener_smooth_sigma: float | None = None
    # scale body and hand motion by the model's calibrated variance gains, if it has them
    # (generator.variance; `dyadbot variance`); False: the decoders' own output
    variance: bool = True
    # move each talker's long-term spectral envelope onto the training voices' before the
    # transformer hears it, if the model has the reference (dyadbot.audio.voice, decision 22)
    voice: bool = True


@dataclass(frozen=True)
class MotionWindow:
    """Frames [start, start + n) of both people, as 6D part features and speaking flags."""

    start: int
    features: np.ndarray  # (2, n, body+hands+face) float32: 6D joints, then expressions
    speaking: np.ndarray  # (2, n) bool
    speaker: np.ndarray  # (n,) int: who holds the speaker role

    @property
    def n_frames(self) -> int:
        return self.features.shape[1]


def fade_out(k: np.ndarray, n: int) -> np.ndarray:
    """Weights 1 − k/(n+1) clipped to [0, 1]: a gap carried into frames k = 1, 2, … is gone
    after n frames (role-swap cross-fades, live window joins)."""
    return np.clip(1.0 - k / (n + 1), 0.0, 1.0)


@dataclass
class Segment:
    """A stretch of one person's motion in one role; codes start `hist` steps before `start`."""

    role: str
    start: int
    hist: int
    codes: dict[str, list[int]]
    end: int | None = None
    delta: np.ndarray | None = None  # fade offset at the start (None: no fade)

    @property
    def first(self) -> int:
        return self.start - self.hist

    @property
    def known(self) -> int:
        """First step whose codes are not known yet."""
        return self.first + len(self.codes["body"])


class Engine:
    def __init__(self, model: GeneratorModel, settings: GenerationSettings | None = None,
                 identities: tuple[int, int] = (0, 0),
                 progress: Callable[[int], None] | None = None, mode: Mode = EXACT):
        self.m, self.s, self.mode = model, settings or GenerationSettings(), mode
        self.chunk_steps = mode.chunk_steps(self.s.chunk_steps)
        c = model.chain
        self.w = model.window
        self.overlap = c.block_steps // 2 if self.s.overlap is None else self.s.overlap
        self.overlap = int(min(max(self.overlap, 1), c.block_steps - 1))
        self.history = int(min(max(self.s.history or self.overlap, 1), c.block_steps - 1))
        self.reach = max(model.decoder_reach.values())
        self.hist_decode = max(self.history, self.reach + 1)
        self.codes_wait = max(mode.codes_ahead(model, s) for s in model.decoder_reach)
        self.ids = identities
        self.progress = progress
        width = model.stats.mean.size
        dims = model.stream_dims
        self.spans = part_spans(dims)
        self.width = self.spans["face"][1]
        self.variance = model.variance if self.s.variance else None
        self.feats = [FrameBuffer((width,)) for _ in range(2)]  # as pushed: the face reads them
        self.voice = ([VoiceNormaliser(model.stats) for _ in range(2)]
                      if self.s.voice and model.stats.voiced_mel is not None else None)
        # what the transformer reads: voice-normalised when the model can, else the same rows
        self.cond_feats = ([FrameBuffer((width,)) for _ in range(2)] if self.voice
                           else self.feats)
        self.flags = FrameBuffer((2,), bool)
        self.final = [FrameBuffer((self.width,)) for _ in range(2)]
        sigma = mode.smooth_sigma if self.s.smooth_sigma is None else float(self.s.smooth_sigma)
        if self.s.listener_smooth_sigma is not None:
            listener_sigma = float(self.s.listener_smooth_sigma)
        else:
            listener_sigma = mode.listener_smooth_sigma if self.s.smooth_sigma is None else sigma
        self.smoother = WindowSmoother(sigma, (0, self.spans["hands"][1]), self.width, listener_sigma)
        self.tracker = RoleTracker(self.s.min_turn_steps)
        self.roles: list[int] = []
        self.cond: dict[int, np.ndarray] = {}
        self.cond_next = 0
        self.step_next = 0
        self.step_budget: int | None = None  # chain steps the current push may still draw
        guidance = float(self.s.style_guidance)
        if problem := guidance_problem(guidance):
            raise ValueError(f"style guidance {problem}")
        if problem := strength_problem(float(self.s.style_strength)):
            raise ValueError(f"style strength {problem}")
        if self.s.style is None:
            guidance = 1.0  # nothing to push towards: the conversation's own style alone
        self.sampler = ChainSampler(model, self.s.sampling, self.overlap, guidance)
        self.segments: list[list[Segment]] = [[], []]
        self.emitted = 0
        self.flag_steps = 0  # steps whose flags went to the role tracker
        self.finished = False
        self.n_frames = 0  # real frames, known at finish
        if self.s.style is not None:
            st = np.asarray(self.s.style, np.float32).reshape(1, 1, -1)
            if st.shape[2] != c.style_dim:
                raise ValueError(f"style vector has {st.shape[2]} values, the model {c.style_dim}")
            self.fixed_style = np.repeat(st, 2, axis=0)
        else:
            self.fixed_style = None

    # --- input ---------------------------------------------------------------------------

    def push(self, features: np.ndarray | None = None, flags: np.ndarray | None = None,
             max_steps: int | None = None) -> list[MotionWindow]:
        """(2, n, D) normalised features and/or (2, n) speaking flags → newly final windows.

        `max_steps` caps the chain steps drawn in this call (None: all that can be); the
        rest are drawn by later calls or `finish`, the same steps with the same bytes, so a
        streamer can spread a backlog (the steps after a role swap) over several pushes."""
        if self.finished:
            raise RuntimeError("push after finish")
        if max_steps is not None and max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.step_budget = max_steps
        with capped(self.m.threads):
            return self._smoothed(self._push(features, flags), final=False)

    def _push(self, features: np.ndarray | None, flags: np.ndarray | None) -> list[MotionWindow]:
        if features is not None and features.shape[1]:
            self._append_features(features)
        if flags is not None and flags.shape[1]:
            self.flags.append(np.asarray(flags, bool).T)
        return self._advance()

    def finish(self) -> list[MotionWindow]:
        """No more input: pad to whole steps, decide the rest, emit every remaining frame."""
        with capped(self.m.threads):
            return self._smoothed(self._finish(), final=True)

    def _smoothed(self, windows: list[MotionWindow], final: bool) -> list[MotionWindow]:
        for w in windows:
            f = w.features if self.variance is None else self.variance.apply(w.features, w.speaker)
            self.smoother.push(f, w.speaking, w.speaker)
        out = self.smoother.take(final)
        return [] if out is None else [MotionWindow(*out)]

    def _finish(self) -> list[MotionWindow]:
        n = self.feats[0].end
        if self.flags.end != n:
            raise ValueError(f"{n} feature frames but {self.flags.end} flag frames")
        if n < self.w:
            raise ValueError("need at least one window step of input")
        self.n_frames = n
        pad = (-n) % self.w
        if pad:
            self._append_features(np.stack([np.repeat(self.feats[p].get(n - 1, n), pad, axis=0)
                                            for p in range(2)]))
            self.flags.append(np.repeat(self.flags.get(n - 1, n), pad, axis=0))
        self.finished = True
        self.step_budget = None
        return self._advance()

    def _append_features(self, features: np.ndarray) -> None:
        for p in range(2):
            self.feats[p].append(features[p])
            if self.voice:
                self.cond_feats[p].append(features[p] + self.voice[p].push(features[p]))

    def _drop_features_before(self, frame: int) -> None:
        for p in range(2):
            self.feats[p].drop_before(frame)
            if self.voice:
                self.cond_feats[p].drop_before(frame)

    @property
    def n_steps(self) -> int | None:
        return self.feats[0].end // self.w if self.finished else None

    # --- the loop ------------------------------------------------------------------------

    def _advance(self) -> list[MotionWindow]:
        out = []
        while True:
            moved = self._roles() | self._conditioning() | self._sample()
            for p in range(2):
                moved |= self._finalize(p)
            win = self._emit()
            if win is not None:
                out.append(win)
                moved = True
            self._trim()
            if not moved:
                return out

    def _roles(self) -> bool:
        w = self.w
        n = self.flags.end // w
        decided = []
        if n > self.flag_steps or (self.finished and self.tracker.pending):
            steps = step_flags(self.flags.get(self.flag_steps * w, n * w).T, w)
            self.flag_steps = n
            decided = self.tracker.push(steps, final=self.finished)
        before = len(self.roles)
        target = self.n_steps if self.finished else self.cond_next
        self.roles.extend(self.mode.roles(decided, self.tracker.speaker, target - before))
        return len(self.roles) > before

    def _conditioning(self) -> bool:
        c, w = self.m.chain, self.w
        have = self.feats[0].end
        last = have // w if self.finished else (have - c.lookahead_frames) // w
        t_a, t_b = self.cond_next, min(last, self.cond_next + self.chunk_steps)
        if t_b <= t_a:
            return False
        ctx = max(-(-c.audio_context_frames // w), c.style_context_steps)
        f_lo = max(0, (t_a - ctx) * w)
        f_hi = have if self.finished else t_b * w + c.lookahead_frames
        x = np.stack([self.cond_feats[p].get(f_lo, f_hi) for p in range(2)])
        # whole steps up to t_b; frames a negative look-ahead has not heard yet are zeros,
        # which no output up to t_b reads
        x = np.pad(x, ((0, 0), (0, max(t_b * w - f_lo, x.shape[1] + (-x.shape[1]) % w)
                                   - x.shape[1]), (0, 0)))
        # the sampler's branches: the given style (if any; moved away from the conversation's
        # own by the style strength), then the conversation's own where there is none or
        # where guidance needs it as its reference
        styles = [] if self.fixed_style is None else [self.fixed_style]
        strength = float(self.s.style_strength)
        if self.fixed_style is None or self.sampler.branches == 2 or strength != 1.0:
            own = self.m.run(self.m.manifest.transformer["graphs"]["style"],
                             {"mel": np.ascontiguousarray(x[:, :, self.m.mel_columns])})[0]
            if self.fixed_style is not None and strength != 1.0:
                styles = [np.ascontiguousarray(own + strength * (self.fixed_style - own))]
            if self.fixed_style is None or self.sampler.branches == 2:
                styles.append(own)
        a, b = self.ids
        conds = [self.m.run(self.m.manifest.transformer["graphs"]["audio"], {
            "features": np.ascontiguousarray(x[:, :, self.m.cond_columns]), "style": style,
            "speaker_id": np.array([a, b], np.int64), "listener_id": np.array([b, a], np.int64)})[0]
            for style in styles]
        # per step: (2 role assignments, d), or (2, 2 branches, d) with guidance
        cond = conds[0] if len(conds) == 1 else np.stack(conds, axis=2)
        s0 = f_lo // w
        for t in range(t_a, t_b):
            self.cond[t] = cond[:, t - s0]
        self.cond_next = t_b
        return True

    def _sample(self) -> bool:
        moved = False
        limit = min(len(self.roles), self.cond_next)
        while self.step_next < limit and self.step_budget != 0:
            t = self.step_next
            if t == 0:
                self._start_segments(0, None)
            elif self.roles[t] != self.roles[t - 1]:
                if not self._swap(t):
                    return moved
                if self.step_budget is not None:  # the swap's encoders and cache prime cost
                    self.step_budget = max(1, self.step_budget - 1)  # about a step; t still is
            sp = self.roles[t]
            codes = self.sampler.step(self.cond[t][sp])
            for p in range(2):
                seg = self.segments[p][-1]
                for part in PARTS:
                    if ROLE_STREAMS[seg.role][part] is not None:
                        seg.codes[part].append(self._code(codes[SLOT_OF[seg.role, part]]))
            self.step_next += 1
            if self.step_budget is not None:
                self.step_budget -= 1
            moved = True
            if self.progress:
                self.progress(self.step_next)
        if self.finished and self.step_next == self.n_steps:
            for p in range(2):
                if self.segments[p] and self.segments[p][-1].end is None:
                    self.segments[p][-1].end = self.step_next
                    moved = True
        return moved

    def _code(self, code):
        """One stream's code of one step as a segment keeps it: an int, or a (D,) array of
        FSQ level indices (vector codes, decision 26)."""
        return np.array(code, np.int64) if self.m.chain.vector else int(code)

    def _start_segments(self, t: int, hist: list[dict[str, np.ndarray]] | None) -> None:
        sp = self.roles[t]
        for p in range(2):
            role = "speaker" if p == sp else "listener"
            codes = {part: ([] if hist is None else [self._code(v) for v in hist[p][part]])
                     for part in PARTS if ROLE_STREAMS[role][part] is not None}
            h = 0 if hist is None else len(next(iter(hist[p].values())))
            self.segments[p].append(Segment(role, t, h, codes))

    def _swap(self, t: int) -> bool:
        """Roles change at step t: re-encode both people's recent motion in the other role."""
        w = self.w
        for p in range(2):
            self.segments[p][-1].end = t
            self._finalize(p)
        if min(self.final[p].end for p in range(2)) < t * w:
            return False  # the old segments' last frames need more input
        hd = min(self.hist_decode, t)
        new_sp = self.roles[t]
        hist = []
        for p in range(2):
            role = "speaker" if p == new_sp else "listener"
            motion = self.final[p].get((t - hd) * w, t * w)
            codes = {}
            for part, stream in ROLE_STREAMS[role].items():
                if stream is None:
                    continue
                a, b = self.spans[part]
                codes[part] = self.m.run(self.m.encoder(stream), {
                    "motion": np.ascontiguousarray(motion[None, :, a:b])})[0][0]
            hist.append(codes)
        self._start_segments(t, hist)
        h = min(self.history, hd)
        ctx = np.zeros((h, len(TOKEN_ORDER), *self.m.chain.code_shape), np.int64)
        for p in range(2):
            seg = self.segments[p][-1]
            for part, v in seg.codes.items():
                ctx[:, SLOT_OF[seg.role, part]] = v[hd - h:hd]
        cond = np.stack([self.cond[s][new_sp] for s in range(t - h, t)])
        self.sampler.reset(ctx, cond)
        return True

    # --- decoding ------------------------------------------------------------------------

    def _decodable_end(self, p: int, seg: Segment) -> int:
        """First frame of `seg` that cannot be final yet: its frames wait for the later codes
        and (the speaker's face) features they read, as many as the mode reads ahead."""
        w = self.w
        if seg.end is not None:
            end = seg.end * w
        else:
            end = max(seg.start, seg.known - self.codes_wait) * w
        if seg.role == "speaker" and not self.finished:
            end = min(end, self.feats[p].end - self.mode.features_ahead(self.m))
        return end

    def _finalize(self, p: int) -> bool:
        moved, w = False, self.w
        while self.segments[p]:
            done = self.final[p].end
            seg = next((s for s in self.segments[p] if s.end is None or s.end * w > done), None)
            if seg is None:
                return moved
            end = min(self._decodable_end(p, seg), done + self.chunk_steps * w)
            if end <= done:
                return moved
            s0 = seg.start * w
            if seg.start > 0 and seg.delta is None and done == s0:  # a role swap
                prev = self.final[p].get(done - 1, done)[0]
                seg.delta = prev - self._raw(p, seg, done - 1, done)[0]
            join = self.mode.rejoins and done > s0  # the last frame sent, decoded again
            fa = done - 1 if join else done
            raw = self._raw(p, seg, fa, end)
            if seg.delta is not None:
                f = np.arange(fa, end) - s0
                raw = raw + fade_out(f + 1, self.s.fade_frames)[:, None] * seg.delta[None, :]
            if join:
                gap = self.final[p].get(done - 1, done)[0] - raw[0]
                k = np.arange(1, end - done + 1)
                raw = raw[1:] + fade_out(k, w)[:, None] * gap[None, :]
            self.final[p].append(raw.astype(np.float32))
            moved = True
        return moved

    def _raw(self, p: int, seg: Segment, fa: int, fb: int) -> np.ndarray:
        """(fb − fa, width) decoded features of frames [fa, fb) of a segment, no fade."""
        w = self.w
        out = np.zeros((fb - fa, self.width), np.float32)
        for part, stream in ROLE_STREAMS[seg.role].items():
            a, b = self.spans[part]
            if stream is None:
                out[:, a:b] = self._face(p, fa, fb)
                continue
            r = self.m.decoder_reach[stream]
            lo = max(fa // w - r, seg.first)
            hi = min(-(-fb // w) + self.mode.codes_ahead(self.m, stream),
                     seg.end if seg.end is not None else seg.known)
            codes = np.asarray(seg.codes[part][lo - seg.first:hi - seg.first], np.int64)[None]
            y = self.m.run(self.m.decoder(stream), {"indices": codes})[0][0]
            out[:, a:b] = y[fa - lo * w:fb - lo * w]
        return out

    def _face(self, p: int, fa: int, fb: int) -> np.ndarray:
        lo = max(0, fa - self.m.face_reach)
        hi = min(fb + self.mode.features_ahead(self.m), self.feats[p].end)
        x = self.feats[p].get(lo, hi)[:, self.m.face_columns]
        if hi < fb:  # live with a negative look-ahead: the step's last frames are not heard
            x = np.concatenate([x, np.repeat(x[-1:], fb - hi, axis=0)])
        y = self.m.run(self.m.face_graph, {"features": np.ascontiguousarray(x[None]),
                                           "identity": np.zeros(1, np.int64)})[0][0]
        return y[fa - lo:fb - lo]

    # --- output --------------------------------------------------------------------------

    def _emit(self) -> MotionWindow | None:
        end = min(self.final[0].end, self.final[1].end)
        if self.mode.waits_for_flags:
            end = min(end, self.flags.end)
        if self.finished:
            end = min(end, self.n_frames)
        if end <= self.emitted:
            return None
        a = self.emitted
        feats = np.stack([self.final[p].get(a, end) for p in range(2)])
        speaker = np.asarray(self.roles, np.int64)[np.arange(a, end) // self.w]
        self.emitted = end
        return MotionWindow(a, feats, self._speaking(a, end), speaker)

    def _speaking(self, a: int, b: int) -> np.ndarray:
        """(2, b − a) speaking flags of frames [a, b); frames whose flags are not decided yet
        (causal mode only) get the latest decided ones."""
        known = min(b, self.flags.end)
        flags = np.zeros((b - a, 2), bool)
        if known > a:
            flags[:known - a] = self.flags.get(a, known)
        if known < b and self.flags.end > self.flags.start:
            flags[max(known, a) - a:] = self.flags.get(self.flags.end - 1, self.flags.end)[0]
        return flags.T.copy()

    def _trim(self) -> None:
        w, c = self.w, self.m.chain
        ctx = max(-(-c.audio_context_frames // w), c.style_context_steps) + 1
        done = min(self.final[p].end for p in range(2))
        keep_feats = min(self.cond_next * w - ctx * w, done - self.m.face_reach - w)
        self._drop_features_before(keep_feats)
        for p in range(2):
            self.final[p].drop_before(min(self.emitted, (self.step_next - self.hist_decode) * w) - 1)
        # the flags of steps not yet given to the role tracker are kept (causal frames may be
        # emitted before their flags; exact ones never pass flag_steps · w: the same rule)
        self.flags.drop_before(min(self.emitted, self.flag_steps * w) - 1)
        for t in [t for t in self.cond if t < self.step_next - c.block_steps - 1]:
            del self.cond[t]
