"""Live audio from one two-channel device or two devices (one microphone per person).

`MicrophoneSource([(device, channel)] * people)`: person A's and B's channel, each on a
device (the same device or two). One PortAudio input stream per device, opened at `sr`
(the default 16 kHz; PortAudio's host API resamples where the hardware cannot). Each
stream's callback stamps its block with the time it arrived (minus the stream's input
latency) and hands it to an aligner, which passes on equal numbers of samples per person;
with two devices their clocks drift apart a little, so a device that gets more than
`max_skew_s` ahead has its oldest samples dropped (counted in `dropped`). No callback for
`lost_after_s` (a device unplugged) ends the source with `AudioInputLost`.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from dyadbot.live.audio import AudioBlock, AudioInputError, AudioInputLost, BlockQueue
from dyadbot.live.devices import InputDevice, sounddevice


class MicrophoneSource:
    def __init__(self, people: list[tuple[InputDevice, int]], sr: int = 16000,
                 block_s: float = 0.01, lost_after_s: float = 0.5, max_skew_s: float = 0.05):
        if not 1 <= len(people) <= 2:
            raise AudioInputError("give one or two input channels (person A, person B)")
        for dev, ch in people:
            if not 0 <= ch < dev.channels:
                raise AudioInputError(f"--channels: device {dev.index} ({dev.name}) has "
                                      f"{dev.channels} input channel(s); channel {ch + 1} does not exist")
        self.people, self.sr, self.channels = people, int(sr), len(people)
        self.block = max(1, int(round(block_s * self.sr)))
        self.lost_after_s, self.max_skew = lost_after_s, int(max_skew_s * self.sr)
        names = [f"{d.name} channel {c + 1}" for d, c in people]
        self.description = "microphones: " + ", ".join(f"{p} = {n}" for p, n in zip("AB", names, strict=False))
        self.queue = BlockQueue()
        self.origin: float | None = None
        self.dropped = 0
        self.overflows = 0
        self._devices = sorted({d.index: d for d, _ in people}.values(), key=lambda d: d.index)
        self._bufs = [deque() for _ in people]  # per person: (samples, captured) chunks
        self._have = [0] * len(people)
        self._lock = threading.Lock()
        self._streams: list = []
        self._last = 0.0
        self._n = 0
        self._stop = threading.Event()
        self._watch: threading.Thread | None = None
        self._error: str | None = None

    def start(self) -> None:
        sd = sounddevice()
        try:
            for dev in self._devices:
                want = max(ch for d, ch in self.people if d.index == dev.index) + 1
                s = sd.InputStream(device=dev.index, channels=want, samplerate=self.sr,
                                   blocksize=self.block, dtype="float32",
                                   callback=self._callback(dev.index),
                                   finished_callback=self._finished(dev))
                self._streams.append(s)
            self._last = time.monotonic()
            for s in self._streams:
                s.start()
        except sd.PortAudioError as e:
            self.stop()
            raise AudioInputError(f"could not open the microphone(s) at {self.sr} Hz ({e}); check "
                                  "`dyadbot devices`, or try --samplerate 48000") from None
        self.origin = time.monotonic()
        self._watch = threading.Thread(target=self._watchdog, name="microphone watchdog", daemon=True)
        self._watch.start()

    def _callback(self, index: int):
        def cb(indata, frames, t, status):
            now = time.monotonic()
            if status and status.input_overflow:
                self.overflows += 1
            with self._lock:
                self._last = now
                for p, (d, ch) in enumerate(self.people):
                    if d.index == index:
                        self._bufs[p].append(indata[:, ch].copy())
                        self._have[p] += frames
                self._flush(now, self._latency(index))
        return cb

    def _latency(self, index: int) -> float:
        for s, d in zip(self._streams, self._devices, strict=False):
            if d.index == index:
                lat = s.latency
                return float(lat if np.isscalar(lat) else lat[0])
        return 0.0

    def _flush(self, now: float, latency: float) -> None:
        # drop the surplus of a device that ran ahead (two devices, two clocks)
        lo = min(self._have)
        for p in range(len(self.people)):
            while self._have[p] - lo > self.max_skew and self._bufs[p]:
                extra = min(self._have[p] - lo, len(self._bufs[p][0]))
                self._bufs[p][0] = self._bufs[p][0][extra:]
                if not len(self._bufs[p][0]):
                    self._bufs[p].popleft()
                self._have[p] -= extra
                self.dropped += extra
        n = min(self._have)
        if n <= 0:
            return
        out = np.empty((len(self.people), n), np.float32)
        for p in range(len(self.people)):
            k = 0
            while k < n:
                chunk = self._bufs[p][0]
                take = min(n - k, len(chunk))
                out[p, k:k + take] = chunk[:take]
                if take == len(chunk):
                    self._bufs[p].popleft()
                else:
                    self._bufs[p][0] = chunk[take:]
                k += take
            self._have[p] -= n
        self.queue.put(AudioBlock(out, self._n, now - latency, now))
        self._n += n

    def _finished(self, dev: InputDevice):
        def done():
            if not self._stop.is_set():
                self._error = f"the audio input {dev.name} (device {dev.index}) stopped"
        return done

    def _watchdog(self) -> None:
        while not self._stop.wait(0.05):
            silent = time.monotonic() - self._last
            if self._error or silent > self.lost_after_s:
                self.queue.lost(self._error or f"no audio from the microphone(s) for {silent:.1f} s "
                                "(unplugged?)")
                return

    def read(self, timeout: float = 0.1) -> AudioBlock | None:
        return self.queue.get(timeout)

    def stop(self) -> None:
        self._stop.set()
        for s in self._streams:
            try:
                s.stop()
                s.close()
            except Exception:  # a vanished device may fail to close; nothing more to do
                pass
        self._streams = []


__all__ = ["AudioInputLost", "MicrophoneSource"]
