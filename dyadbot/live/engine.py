"""The generator made causal for live use: every decision is taken with what has been heard.

`LiveEngine` is the generator's `Engine` (same conditioning, chain sampler, KV cache, role
swaps with re-encoded history and fade) with four changes, each because a live robot cannot
wait for the future:

- **roles**: the speaker of step t is the one the turn logic (`RoleTracker`,
  `min_turn_steps`) has settled on by the time step t is sampled; offline, a turn is dated
  back to its first step once it is confirmed, live it takes effect at the step where it is
  confirmed (so a cough still never swaps roles, and a real turn swaps `min_turn_steps`
  steps plus the voice-activity delay later than offline);
- **body, hands and listener face**: each step's frames are decoded as soon as the step's
  codes are drawn, with the codes up to that step (the VQ decoders are not causal: offline
  each frame also sees `decoder_reach` later codes);
- **speaker face**: the regressor sees features up to the audio encoder's look-ahead past
  the frames it makes (offline: its whole reach);
- **continuity**: a frame decoded with fewer codes differs a little from the same frame
  decoded one step later; that difference at the last frame already sent is carried into
  the next step's frames and faded out over them (as the engine does at role swaps).

The frames do not depend on how the input is chunked (one step is decoded at a time with
the codes up to it), so a file played live gives the same motion on every run.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dyadbot.generator.engine import (
    Engine,
    GenerationSettings,
    MotionWindow,
    Segment,
    fade_out,
)
from dyadbot.generator.model import GeneratorModel
from dyadbot.generator.roles import step_flags


class LiveEngine(Engine):
    SMOOTH_SIGMA = 0.0  # live keeps its latency: no smoothing unless the settings ask
    def __init__(self, model: GeneratorModel, settings: GenerationSettings | None = None):
        # one step per graph call: each step is decoded with the codes up to it
        settings = dataclasses.replace(settings or GenerationSettings(), chunk_steps=1)
        super().__init__(model, settings)

    # --- roles: causal -------------------------------------------------------------------
    def _roles(self) -> bool:
        w = self.w
        n = self.flags.end // w
        if n > self.flag_steps:
            self.tracker.push(step_flags(self.flags.get(self.flag_steps * w, n * w).T, w),
                              final=self.finished)
            self.flag_steps = n
        elif self.finished and self.tracker.pending:
            self.tracker.push(np.zeros((2, 0), bool), final=True)
        target = self.n_steps if self.finished else self.cond_next
        before = len(self.roles)
        self.roles.extend([self.tracker.speaker] * max(0, target - before))
        return len(self.roles) > before

    # --- decoding: with the codes and features heard so far ------------------------------
    def _decodable_end(self, p: int, seg: Segment) -> int:
        if seg.end is not None:
            return seg.end * self.w
        return max(seg.start, seg.known) * self.w

    def _codes_ahead(self, stream: str) -> int:
        return 0  # the codes up to this step only

    def _features_ahead(self) -> int:
        return self.m.chain.lookahead_frames  # what the audio encoder already waited for

    def _finalize(self, p: int) -> bool:
        moved, w = False, self.w
        while self.segments[p]:
            done = self.final[p].end
            seg = next((s for s in self.segments[p] if s.end is None or s.end * w > done), None)
            if seg is None:
                return moved
            end = min(self._decodable_end(p, seg), done + w)
            if end <= done:
                return moved
            s0 = seg.start * w
            if seg.start > 0 and seg.delta is None and done == s0:  # a role swap (as offline)
                prev = self.final[p].get(done - 1, done)[0]
                seg.delta = prev - self._raw(p, seg, done - 1, done)[0]
            cont = done > s0  # the frame before `done` was decoded with one step fewer
            fa = done - 1 if cont else done
            raw = self._raw(p, seg, fa, end)
            if seg.delta is not None:
                f = np.arange(fa, end) - s0
                raw = raw + fade_out(f + 1, self.s.fade_frames)[:, None] * seg.delta[None, :]
            if cont:
                gap = self.final[p].get(done - 1, done)[0] - raw[0]
                k = np.arange(1, end - done + 1)
                raw = raw[1:] + fade_out(k, w)[:, None] * gap[None, :]
            self.final[p].append(raw.astype(np.float32))
            moved = True
        return moved

    # --- output: speaking flags may still be undecided ------------------------------------
    def _emit(self) -> MotionWindow | None:
        end = min(self.final[0].end, self.final[1].end)
        if self.finished:
            end = min(end, self.n_frames)
        if end <= self.emitted:
            return None
        a = self.emitted
        feats = np.stack([self.final[p].get(a, end) for p in range(2)])
        speaker = np.asarray(self.roles, np.int64)[np.arange(a, end) // self.w]
        known = min(end, self.flags.end)
        flags = np.zeros((end - a, 2), bool)
        if known > a:
            flags[:known - a] = self.flags.get(a, known)
        if known < end and self.flags.end > self.flags.start:  # not decided yet: the latest
            flags[max(known, a) - a:] = self.flags.get(self.flags.end - 1, self.flags.end)[0]
        self.emitted = end
        return MotionWindow(a, feats, flags.T.copy(), speaker)

    def _trim(self) -> None:
        w, c = self.w, self.m.chain
        ctx = max(-(-c.audio_context_frames // w), c.style_context_steps) + 1
        done = min(self.final[p].end for p in range(2))
        keep_feats = min(self.cond_next * w - ctx * w, done - self.m.face_reach - w)
        self._drop_features_before(keep_feats)
        for p in range(2):
            self.final[p].drop_before(min(self.emitted, (self.step_next - self.hist_decode) * w) - 1)
        self.flags.drop_before(min(self.emitted, self.flag_steps * w) - 1)
        for t in [t for t in self.cond if t < self.step_next - c.block_steps - 1]:
            del self.cond[t]
