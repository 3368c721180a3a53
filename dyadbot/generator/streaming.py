"""Streaming generation: push audio chunks as they arrive, get motion windows back.

    s = Streamer(model, channels=2)              # stereo: one person per channel
    for chunk in microphone():                   # (2, n) float32 at `sr`
        for win in s.push(chunk):
            robot.play(win)
    tail = s.finish()

Features are computed on a rolling buffer (`context_s` of past audio before the new
frames), so every frame's mel, MFCC, energy and onset see the same samples as offline;
Praat's voicing threshold is relative to the loudest part of the analysed signal, so
`log_f0`/`voiced` can differ from whole-file extraction at quiet frames, and turns are
found by the same causal voice activity detector as offline. With the same features the
motion is exactly the offline motion (the shared `Engine`); `latency_s` is the most any
frame can be late (see docs/generator.md for the figures). Live generation builds one in the
causal mode (`mode=CAUSAL`, `dyadbot.generator.modes`) with no pitch margin
(`dyadbot.live.generator`).
"""

from __future__ import annotations

import math

import numpy as np

from dyadbot.audio import extract_features
from dyadbot.audio.framing import frame_count
from dyadbot.generator.engine import Engine, GenerationSettings, MotionWindow
from dyadbot.generator.errors import ConversationError
from dyadbot.generator.model import GeneratorModel
from dyadbot.generator.modes import EXACT, Mode
from dyadbot.generator.vad import VadSettings, VoiceActivity

# After a role swap the engine has several chain steps waiting at once (the swap waits for
# the old segments' last frames to be final); drawing them all in one push made that push
# 2× the others. One waiting step per push on top of the new ones spreads them over the
# next pushes: the same steps and bytes, a few windows one push later (docs/generator.md,
# "Speed").
DEFAULT_SPREAD_STEPS = 1


class Streamer:
    def __init__(self, model: GeneratorModel, settings: GenerationSettings | None = None,
                 sr: int = 16000, channels: int = 2, vad: VadSettings | None = None,
                 context_s: float = 0.5, mode: Mode = EXACT, pitch_margin_s: float = 0.1,
                 spread_steps: int | None = DEFAULT_SPREAD_STEPS):
        if channels not in (1, 2):
            raise ConversationError(f"channels must be 1 (one speaker) or 2 (one person per "
                                    f"channel), got {channels}")
        self.m, self.channels, self.sr = model, channels, int(sr)
        self.cfg = model.feature_config
        self.fs, self.fps = self.cfg.sr, self.cfg.fps
        self.settings = settings or GenerationSettings()
        self.vad_settings = vad or VadSettings()
        self.engine = Engine(model, self.settings, mode=mode)
        # a push draws at most the steps its audio brought plus `spread_steps` waiting ones
        # (None: all waiting ones); see DEFAULT_SPREAD_STEPS
        if spread_steps is not None and spread_steps < 1:
            raise ConversationError(f"spread_steps must be >= 1 or None, got {spread_steps}")
        self.spread = spread_steps
        self.vad = VoiceActivity(channels, self.vad_settings)
        self.resampler = None
        if self.sr != self.fs:
            import soxr

            self.resampler = soxr.ResampleStream(self.sr, self.fs, channels, dtype="float32")
        # frames whose centres are a whole number of samples apart: buffer starts snap to them
        self.grid = next(k for k in range(1, 1000) if (k * self.fs / self.fps).is_integer())
        self.context = int(math.ceil(context_s * self.fps / self.grid)) * self.grid
        # samples past a frame's centre before its features are computed: half an FFT window
        # for the mel frame, plus `pitch_margin_s` for Praat's pitch tracker
        self.right = self.cfg.n_fft // 2 + int(round(pitch_margin_s * self.fs))
        self.audio = np.zeros((channels, 0), np.float32)
        self.a0 = 0  # global sample index of audio[:, 0]
        self.total = 0  # samples received (at the feature rate)
        self.frames = 0  # frames whose features went to the engine

    @property
    def latency_s(self) -> float:
        """Most seconds between a sound and the motion frame at its time being returned (the
        exact mode; live's figure is `LiveGenerator.budget`)."""
        e, c = self.engine, self.m.chain
        w = self.m.window
        flags = w * (self.settings.min_turn_steps - 1) + self.vad_settings.delay
        frames = (w * (e.reach + 1) + max(flags, c.lookahead_frames, self.m.face_reach)
                  + e.smoother.hold)
        return frames / self.fps + self.right / self.fs + w / self.fps

    def push(self, chunk: np.ndarray) -> list[MotionWindow]:
        """(channels, n) or, for one channel, (n,) float32 samples at `sr` → final windows."""
        x = np.asarray(chunk, np.float32)
        if x.ndim == 1 and self.channels == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[0] != self.channels:
            raise ConversationError(f"expected ({self.channels}, n) samples, got {x.shape}")
        if self.resampler is not None:
            x = self.resampler.resample_chunk(np.ascontiguousarray(x.T)).T
        self.audio = np.concatenate([self.audio, x], axis=1)
        self.total += x.shape[1]
        ready = max(0, int(math.floor((self.total - self.right) * self.fps / self.fs)) + 1)
        return self._features(ready, final=False)

    def finish(self) -> list[MotionWindow]:
        """End of input: the last frames, then everything the engine still holds."""
        if self.resampler is not None:
            tail = self.resampler.resample_chunk(np.zeros((0, self.channels), np.float32), last=True)
            self.audio = np.concatenate([self.audio, tail.T], axis=1)
            self.total += tail.shape[0]
        n = frame_count(self.total, self.fs, self.fps)
        if n < self.m.window:
            raise ConversationError("the stream ended before one window step of audio arrived")
        out = self._features(n, final=True)
        return out + self.engine.finish()

    def _features(self, ready: int, final: bool) -> list[MotionWindow]:
        if ready <= self.frames and not final:
            return []
        g0 = max(0, self.frames - self.context) // self.grid * self.grid
        s0 = int(round(g0 * self.fs / self.fps))
        buf = self.audio[:, s0 - self.a0:]
        new = []
        if ready > self.frames:
            for c in range(self.channels):
                f = extract_features(buf[c], self.fs, None, self.cfg)
                new.append(f)
        cap = None
        if self.spread is not None:
            cap = -(-max(0, ready - self.frames) // self.m.window) + self.spread
        if new:
            a, b = self.frames - g0, ready - g0
            energy = np.stack([f.energy[a:b, 0] for f in new])
            voiced = np.stack([f.voiced[a:b, 0] for f in new])
            x = np.stack([self.m.stats.apply(f)[a:b] for f in new])
            if self.channels == 1:
                x = np.concatenate([x, x])
            self.frames = ready
        else:
            energy = voiced = np.zeros((self.channels, 0))
            x = None
        flags = self.vad.push(energy, voiced, final=final)
        if self.channels == 1:
            flags = np.concatenate([flags, np.zeros_like(flags)])
        out = self.engine.push(x, flags, max_steps=None if final else cap)
        keep = max(0, self.frames - self.context) // self.grid * self.grid
        cut = int(round(keep * self.fs / self.fps)) - self.a0
        if cut > 0:
            self.audio = self.audio[:, cut:]
            self.a0 += cut
        return out
