"""The live run's compute thread: audio blocks → generator steps → poses → streaming retarget
of every robot → goals into each robot's feed; and the playout delay those goals are due at.

The delay is what the model's structure needs (`LiveGenerator.budget.playout_s`) plus one
audio block plus an allowance for compute. Adaptive (no fixed `delay_s`), the allowance follows
the 95th percentile of the last ~10 s of compute (+10 ms, within `compute_allowance_s`..
`max_allowance_s`) and the delay moves by at most SLEW, so that motion never jumps.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping

import numpy as np

from dyadbot.bus.live_play import RemoteFeed
from dyadbot.bus.stop import HOLD, REST
from dyadbot.generator.assemble import to_poses
from dyadbot.live.audio import AudioEnded, AudioInputLost
from dyadbot.live.generator import LiveGenerator
from dyadbot.live.latency import LatencyLog
from dyadbot.live.options import LiveOptions
from retarget.streaming import StreamRetargeter

SLEW = 0.02  # the playout delay moves by at most 20 ms per second (motion 2 % slower/faster)


def playout_delay(structure_s: float, block_s: float,
                  opts: LiveOptions) -> tuple[float, tuple[float, float, float] | None]:
    """The starting playout delay, and (structure's part, least and most allowance for
    compute) when it adapts; None when `opts.delay_s` fixes it."""
    base = structure_s + block_s
    if opts.delay_s is not None:
        return opts.delay_s, None
    return base + opts.compute_allowance_s, (base, opts.compute_allowance_s, opts.max_allowance_s)


class Compute:
    """The compute thread: source blocks in, goals out (into each robot's feed, due at the
    playout delay after the sound they answer). Ends the run through `control` when the
    input is lost or a bug is hit; closes every feed when it stops."""

    def __init__(self, source, gen: LiveGenerator, people: Mapping[str, int],
                 retargeters: Mapping[str, StreamRetargeter], feeds: Mapping[str, RemoteFeed],
                 log: LatencyLog, control, delay_s: float, slow_step_s: float,
                 adaptive: tuple[float, float, float] | None = None):
        self.source, self.gen, self.people = source, gen, people
        self.retargeters, self.feeds, self.log = retargeters, feeds, log
        self.control, self.delay_s, self.slow = control, delay_s, slow_step_s
        self.adaptive = adaptive  # (structure's part, least and most allowance for compute)
        self.recent: list[float] = []
        self.delays: list[float] = []
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.audio_error: str | None = None
        self.ended = False
        self.step_s: list[float] = []
        self.frames = 0
        self.speaker = 0
        self.origin: float | None = None
        self.thread = threading.Thread(target=self._run, name="live compute", daemon=True)

    def _run(self) -> None:
        try:
            self.source.start()
            while not self.stop.is_set() and self.control.mode is None:
                try:
                    block = self.source.read(0.1)
                except AudioEnded:
                    self._emit(self.gen.finish(), self.gen.received, time.monotonic(), time.monotonic())
                    self.ended = True
                    return
                if block is None:
                    continue
                self.log.block(block)
                self._origin(block.captured - block.end / self.source.sr)
                t_a = time.monotonic()
                windows, heard = self.gen.push(block.samples)
                if windows and self.slow:
                    time.sleep(self.slow * len(windows))
                self._emit(windows, heard, block.delivered, t_a)
        except AudioInputLost as e:
            self.audio_error = str(e)
            self.control.request(REST, f"audio input lost: {e}")
        except BaseException as e:  # a bug: stop the robots, report it after the stop
            self.error = e
            self.control.request(HOLD, f"internal error in the live loop: {e!r}")
        finally:
            for f in self.feeds.values():
                f.close()

    def _origin(self, estimate: float) -> None:
        """Wall time of the input's sample 0: the least-delayed block's estimate (drift of a
        device clock moves it slowly; only moves of more than 2 ms are passed on)."""
        if self.origin is None or estimate < self.origin - 0.002 or estimate > self.origin + 0.05:
            first = self.origin is None
            self.origin = estimate
            for f in self.feeds.values():
                f.set_origin(estimate + self.delay_s, None if first else SLEW)

    def _adapt(self, took: float) -> None:
        """Adaptive playout delay: the structure's part plus the 95th percentile of the last
        ~10 s of compute (+10 ms), within [min, max]; moved at SLEW so motion never jumps."""
        if self.adaptive is None:
            return
        self.recent.append(took)
        del self.recent[:-75]
        if len(self.recent) < 8:
            return
        base, lo, hi = self.adaptive
        want = base + min(hi, max(lo, float(np.percentile(self.recent, 95)) + 0.010))
        if abs(want - self.delay_s) > 0.005 and self.origin is not None:
            self.delay_s = want
            for f in self.feeds.values():
                f.set_origin(self.origin + want, SLEW)

    def _emit(self, windows, heard: int, delivered: float, t_a: float) -> None:
        if not windows:
            return
        t_b = time.monotonic()
        self.step_s.append(t_b - t_a)
        del self.step_s[:-20000]
        spans = self.gen.engine.spans
        for win in windows:
            chunks = {}
            for name, person in self.people.items():
                poses, expr = to_poses(win.features[person], spans)
                # the speaking flags feed rules with a speaking term (Reachy Mini's antennas)
                chunks[name] = self.retargeters[name].push(poses, expr, win.start,
                                                           win.speaking[person])
            t_c = time.monotonic()
            timing = self.log.window(win.start, win.n_frames, heard, delivered, t_b, t_c)
            for name, c in chunks.items():
                self.feeds[name].put(c.first, c.positions, tag=timing)
            self._adapt(t_c - delivered)
            self.delays.append(self.delay_s)
            del self.delays[:-20000]
            self.frames += win.n_frames
            self.speaker = int(win.speaker[-1])
