"""Robots driven from live goal feeds, through the bus process: the same safe start, limiter
and stops as `play`.

`LiveBuses` is the live loop's handle on the bus process (`dyadbot.bus.client`): `open()`
locks, opens and verifies every bus there and reads every start pose (bad input raises
before anything moves); `start(feeds)` arms the servos and runs one `RobotStreamer` thread
per bus there, each on a `GoalFeed` that begins with the minimum-jerk move from the read
positions to the idle pose. The model compute stays in this process, so it never competes
with the control threads for a GIL. `RemoteFeed` is the producer's side of such a feed:
`put`, `set_origin` and `close` travel to the bus process; its stats, events and answers
come back. Every exit — the feed's end, a stop request, a fault (which stops the other
robot too, unless told otherwise), a lost bus, an exception, this process dying — ends in a
soft stop and torque off, in the bus process.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from collections.abc import Callable, Mapping

import numpy as np

from dyadbot.bus.client import BusClient
from dyadbot.bus.errors import BusError
from dyadbot.bus.feed import FeedEvent
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.present import PresentPositions, from_status
from dyadbot.bus.session import FeedPlan, SessionSpec
from dyadbot.bus.stop import HOLD
from dyadbot.bus.streamer import RobotResult
from dyadbot.robot import RobotDescription
from dyadbot.seats import seat_keys

TAGS_KEPT = 2000  # answer tags waiting for their goal to be sent


@dataclasses.dataclass
class FeedStatsView:
    """A feed's figures as the bus process last reported them (`GoalFeed.stats.as_dict()`)."""

    values: dict

    def as_dict(self) -> dict:
        return dict(self.values)


class RemoteFeed:
    """The producer's side of a `GoalFeed` that runs in the bus process."""

    def __init__(self, idle: Callable[[float], np.ndarray], *, capacity: int = 1000, blend_s: float = 0.4,
                 announce_s: float = 0.1, on_event: Callable[[FeedEvent], None] | None = None,
                 on_answer: Callable[[object, float], None] | None = None):
        self.plan = FeedPlan(idle, int(capacity), float(blend_s), float(announce_s))
        self.on_event, self.on_answer = on_event, on_answer
        self.events: list[FeedEvent] = []
        self.stats = FeedStatsView({})
        self.depth, self.starving = 0, False
        self._client: BusClient | None = None
        self._name = ""
        self._tags: OrderedDict[int, object] = OrderedDict()
        self._next_tag = 0

    def attach(self, client: BusClient, name: str) -> None:
        self._client, self._name = client, name

    # --- the producer's side (as GoalFeed) ---------------------------------------------------
    def put(self, first: int, positions: np.ndarray, tag: object = None) -> None:
        tag_id = None
        if tag is not None:
            tag_id = self._next_tag
            self._next_tag += 1
            self._tags[tag_id] = tag
            while len(self._tags) > TAGS_KEPT:
                self._tags.popitem(last=False)
        self._client.send(("put", self._name, int(first), np.array(positions, dtype=float), tag_id))

    def set_origin(self, t: float, slew: float | None = None) -> None:
        self._client.send(("origin", self._name, float(t), slew))

    def close(self) -> None:
        if self._client is not None:
            self._client.send(("close_feed", self._name))

    # --- what the bus process reports --------------------------------------------------------
    def _status(self, status: dict) -> None:
        if "feed" in status:
            self.stats = FeedStatsView(status["feed"])
            self.depth, self.starving = status["depth"], status["starving"]

    def _event(self, ev: FeedEvent) -> None:
        self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)

    def _answered(self, tag_id: int, at: float) -> None:
        tag = self._tags.pop(tag_id, None)
        if tag is not None and self.on_answer is not None:
            self.on_answer(tag, at)


class LiveBuses:
    def __init__(self, robots: list[RobotDescription], ports: Mapping[str, str],
                 options: PlayOptions | None = None):
        """`robots` in seat order (person A's first); `ports` by seat key (dyadbot.seats)."""
        self.opts = options or PlayOptions()
        if not ports:
            raise BusError("no port given; name one per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
        units = [(k, r) for k, r in zip(seat_keys([r.name for r in robots]), robots, strict=True) if k in ports]
        self.robots = [r for _, r in units]
        self.ports = dict(ports)
        o = self.opts
        spec = SessionSpec(self.robots, self.ports, {k: o.settings for k, _ in units},
                           o.stop_others_on_fault, o.calibration, o.timeout_ms, o.retries,
                           keys=[k for k, _ in units])
        self.feeds: dict[str, RemoteFeed] = {}
        self.client = BusClient(spec, on_events=self._events, on_answers=self._answers, on_status=self._status)
        self.control = self.client.control
        self.starts: dict[str, np.ndarray] = {}
        self.t0: float | None = None

    @property
    def dt(self) -> float:
        return self.opts.settings.dt

    def open(self) -> dict[str, np.ndarray]:
        """Open and verify every bus, read every start pose (inside the limits?), check alarms."""
        try:
            self.starts = self.client.open()
        except BaseException:
            self.close()
            raise
        return dict(self.starts)

    def start(self, feeds: Mapping[str, RemoteFeed], status_every_s: float = 0.25) -> float:
        """Arm every servo and start the control threads; returns the clock's start time."""
        for name, feed in feeds.items():
            feed.attach(self.client, name)
        self.feeds = dict(feeds)
        try:
            self.t0, _ = self.client.start({n: f.plan for n, f in feeds.items()}, status_every_s=status_every_s)
        except BaseException:
            self.close()
            raise
        return self.t0

    def alive(self) -> bool:
        return self.t0 is not None and not self.client.done.is_set()

    def join(self, timeout: float) -> None:
        self.client.wait(timeout)

    def hold_and_wait(self, reason: str, timeout: float = 5.0) -> None:
        self.control.request(HOLD, reason)
        self.client.wait(timeout)

    def positions(self) -> dict[str, np.ndarray]:
        """The latest commanded position of every robot (for the viewer)."""
        status = self.client.status or {}
        return {n: np.array(v["q"]) for n, v in status.items()}

    def present(self) -> dict[str, PresentPositions]:
        """The present positions of every robot's last good read, with their age when the bus
        process last reported (robots with no read yet are left out; for the viewer)."""
        status = self.client.status or {}
        out = {n: from_status(v) for n, v in status.items()}
        return {n: p for n, p in out.items() if p is not None}

    def recent(self) -> dict[str, dict]:
        """Per robot: rate, jitter, ... over the last second, as last reported."""
        status = self.client.status or {}
        return {n: v["recent"] for n, v in status.items()}

    @property
    def results(self) -> dict[str, RobotResult]:
        return dict(self.client.results)

    @property
    def final_feeds(self) -> dict[str, dict]:
        return dict(self.client.feeds)

    @property
    def warnings(self) -> list[str]:
        return list(self.client.warnings)

    def close(self) -> None:
        self.client.close()

    # --- callbacks from the bus process (its reader thread) --------------------------------
    def _events(self, batch) -> None:
        for name, ev in batch:
            if name in self.feeds:
                self.feeds[name]._event(ev)

    def _status(self, per_robot: dict) -> None:
        for name, feed in self.feeds.items():
            if name in per_robot:
                feed._status(per_robot[name])

    def _answers(self, batch) -> None:
        for name, tag, at in batch:
            if name in self.feeds:
                self.feeds[name]._answered(tag, at)
