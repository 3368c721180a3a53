"""Audio samples in, both people's motion windows out, one generator step at a time.

`LiveGenerator` runs the generator's `Streamer` (rolling-buffer features, the causal voice
activity detector) with its engine in the causal mode (`dyadbot.generator.modes.CAUSAL`:
where live decisions differ from offline ones, and why), and hands audio to it exactly when
the next window step can be made: the step's 4 frames, the audio encoder's look-ahead
(4 frames) and the feature margin past the last of them (half an FFT window for the mel
frame plus `pitch_margin_s` for Praat's pitch tracker). Splitting the audio at those sample counts
makes the motion independent of how the audio arrived (block sizes, timing), so the same
file gives the same motion on every run, and features are computed once per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dyadbot.generator.engine import GenerationSettings, MotionWindow
from dyadbot.generator.model import GeneratorModel
from dyadbot.generator.modes import CAUSAL
from dyadbot.generator.streaming import Streamer
from dyadbot.generator.vad import VadSettings

DEFAULT_PITCH_MARGIN_S = 0.0  # measured: 0 to 0.1 s changes voicing on 0.05 % of frames


@dataclass(frozen=True)
class StepBudget:
    """What the structure of the model costs in latency, in seconds (no compute)."""

    step_s: float  # one window step of audio (the frames a step draws together)
    lookahead_s: float  # the audio encoder's look-ahead past the step
    margin_s: float  # feature margin past the last frame (FFT half window + pitch margin)
    interpolation_s: float  # one frame: a tick between two frames needs the later one

    @property
    def playout_s(self) -> float:
        """Audio time from a tick's own time to when its goal can exist (before compute)."""
        return self.step_s - 1 / 30 + self.lookahead_s + self.margin_s + self.interpolation_s


class LiveGenerator:
    def __init__(self, model: GeneratorModel, settings: GenerationSettings | None = None,
                 sr: int = 16000, channels: int = 2, vad: VadSettings | None = None,
                 pitch_margin_s: float = DEFAULT_PITCH_MARGIN_S):
        self.model = model
        self.sr = int(sr)
        self.pitch_margin_s = pitch_margin_s
        # every step as soon as its audio is in: a robot cannot wait for a spread backlog
        self.streamer = Streamer(model, settings, sr=sr, channels=channels, vad=vad,
                                 mode=CAUSAL, pitch_margin_s=pitch_margin_s, spread_steps=None)
        self.engine = self.streamer.engine
        cfg = model.feature_config
        self.fs, self.fps = cfg.sr, cfg.fps
        self.right = self.streamer.right
        self.channels = channels
        self.exact = self.sr == self.fs  # without resampling, pushes split at exact samples
        self.pending = np.zeros((channels, 0), np.float32)
        self.received = 0  # input samples taken in
        self.pushed = 0  # input samples handed to the streamer
        self.next_step = 0
        self.steps_made = 0

    @property
    def budget(self) -> StepBudget:
        m = self.model
        return StepBudget(m.window / self.fps, m.chain.lookahead_frames / self.fps,
                          self.right / self.fs, 1 / self.fps)

    def needed(self, step: int) -> int:
        """Input samples that must have arrived before window step `step` can be made."""
        last = self.model.window * (step + 1) + self.model.chain.lookahead_frames - 1
        n = int(math.ceil(last * self.fs / self.fps - 1e-9)) + self.right
        return n if self.exact else int(math.ceil(n * self.sr / self.fs))

    def push(self, samples: np.ndarray) -> tuple[list[MotionWindow], int]:
        """(channels, n) float32 → (the windows now final, input samples they were made from)."""
        x = np.asarray(samples, np.float32).reshape(self.channels, -1)
        self.pending = np.concatenate([self.pending, x], axis=1)
        self.received += x.shape[1]
        out: list[MotionWindow] = []
        while self.received >= self.needed(self.next_step):
            upto = self.needed(self.next_step) if self.exact else self.received
            k = upto - self.pushed
            out += self.streamer.push(self.pending[:, :k])
            self.pending = self.pending[:, k:]
            self.pushed = upto
            self.next_step = max(self.next_step + 1, self.engine.cond_next)
        return out, self.pushed

    def warm_up(self, seconds: float = 1.5) -> None:
        """Run a throwaway generator over quiet noise, so that the first real step does not
        pay for imports and first graph runs (seconds, with the GIL held) while robots move."""
        other = LiveGenerator(self.model, self.streamer.settings, self.sr, self.channels,
                              self.streamer.vad_settings, self.pitch_margin_s)
        noise = np.random.default_rng(0).normal(0, 1e-3, (self.channels, int(seconds * self.sr)))
        other.push(noise.astype(np.float32))
        other.finish()

    def finish(self) -> list[MotionWindow]:
        out = self.streamer.push(self.pending) if self.pending.shape[1] else []
        self.pushed = self.received
        self.pending = self.pending[:, :0]
        return out + self.streamer.finish()
