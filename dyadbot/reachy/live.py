"""`dyadbot live` on Reachy Minis through their daemons: `DaemonRobots`, the live loop's
handle on them, with the interface of `dyadbot.bus.live_play.LiveBuses`.

The live loop's goals (robot.toml servo angles, a `GoalFeed` per robot that shows the idle
motion until generated motion arrives and whenever it runs late) are read here a tick at a
time and turned into the daemon's targets by the stage's forward kinematics, followed row
by row on a stage object of each robot's own (`ReachyMiniHead.follow`). The control loops
are `DaemonRobot`s in this process: the daemons are processes of their own, and 50 Hz of
non-blocking sends per robot leave the model's compute its share. The producer's
`RemoteFeed`s are attached here as to the bus process: their `put`, `set_origin` and
`close` reach the feeds directly, and the feeds' events, answers and figures go back.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from dyadbot.bus.feed import GoalFeed, apply_remote_call
from dyadbot.bus.live_play import RemoteFeed
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.present import PresentPositions
from dyadbot.bus.stop import HOLD
from dyadbot.bus.streamer import RobotResult
from dyadbot.reachy.session import DaemonSession
from dyadbot.reachy.targets import ReachyLayout
from dyadbot.robot import RobotDescription
from dyadbot.seats import seat_keys


class FeedTaskPlan:
    """A `GoalFeed` of servo angles, read as the daemon's targets one tick at a time."""

    def __init__(self, feed: GoalFeed, layout: ReachyLayout):
        self.feed, self.layout = feed, layout
        self.stage = type(layout.robot.kinematics.stage)()  # its own warm start to follow
        self.driven, self.antennas = list(layout.driven), list(layout.antennas)

    @property
    def n_ticks(self) -> int | None:
        return None

    def bind_clock(self, t0: float) -> None:
        self.feed.bind_clock(t0)

    def first(self) -> tuple[np.ndarray, np.ndarray]:
        q = self.feed.target(0)[0]
        return self.stage.forward(q[self.driven][None])[0], q[self.antennas]

    def ended(self, k: int) -> bool:
        return self.feed.ended(k)

    def target(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        q = self.feed.target(k)[0]
        return self.stage.follow(q[self.driven][None])[0], q[self.antennas]

    def sent(self, k: int, at: float) -> None:
        self.feed.sent(k, at)


class DaemonRobots:
    def __init__(self, robots: list[RobotDescription], ports: Mapping[str, str], options: PlayOptions | None = None):
        """`robots` in seat order (person A's first); `ports` by seat key: `daemon://HOST:PORT`."""
        self.opts = options or PlayOptions()
        units = {k: r for k, r in zip(seat_keys([r.name for r in robots]), robots, strict=True) if k in ports}
        self.layouts = {k: ReachyLayout.of(r, k) for k, r in units.items()}
        self.session = DaemonSession(units, ports, {k: self.opts.settings for k in units},
                                     self.opts.stop_others_on_fault)
        self.control = self.session.control
        self.feeds: dict[str, RemoteFeed] = {}
        self.goal_feeds: dict[str, GoalFeed] = {}
        self.t0: float | None = None

    @property
    def dt(self) -> float:
        return self.opts.settings.dt

    def open(self) -> dict[str, np.ndarray]:
        """Reach every daemon and read every robot's pose (robot.toml servo angles)."""
        starts = self.session.open()
        return {k: self.layouts[k].joints(self.layouts[k].robot.kinematics.stage.solve(x[None])[0], a)
                for k, (x, a) in starts.items()}

    def start(self, feeds: Mapping[str, RemoteFeed], status_every_s: float = 0.25) -> float:
        """Motors on, every robot's start move to its idle pose, then the control threads."""
        self.feeds = dict(feeds)
        plans = {}
        for key, feed in self.feeds.items():
            feed.attach(self, key)
            q0 = feed.plan.first()
            self.goal_feeds[key] = feed.plan.build(q0, 0.0, self.dt, on_event=feed._event,
                                                   on_answer=feed._answered)
            plans[key] = FeedTaskPlan(self.goal_feeds[key], self.layouts[key])
        try:
            self.t0 = self.session.start(plans)
        except BaseException:
            self.close()
            raise
        return self.t0

    # --- what the producers send (RemoteFeed) ------------------------------------------------
    def send(self, msg) -> None:
        feed = self.goal_feeds.get(msg[1])
        if feed is not None:
            apply_remote_call(feed, msg)

    # --- the loop's questions -----------------------------------------------------------------
    def alive(self) -> bool:
        return self.session.alive()

    def join(self, timeout: float) -> None:
        self.session.join(timeout)
        for key, feed in self.feeds.items():  # the figures the loop shows and writes
            gf = self.goal_feeds[key]
            feed._status({"feed": gf.stats.as_dict(), "depth": gf.depth, "starving": gf.starving})

    def hold_and_wait(self, reason: str, timeout: float = 5.0) -> None:
        self.control.request(HOLD, reason)
        end = time.monotonic() + timeout
        while self.alive() and time.monotonic() < end:
            self.session.join(0.05)

    def positions(self) -> dict[str, np.ndarray]:
        """The latest commanded servo angles of every robot (for the viewer)."""
        out = {}
        for key, r in self.session.robots.items():
            if r.commanded is not None:
                out[key] = self.layouts[key].joints(*r.commanded)
        return out

    def present(self) -> dict[str, PresentPositions]:
        """The servo angles each daemon last pushed (its joint positions, read back from the
        motors), with their age now; robots whose daemon pushed nothing yet are left out."""
        out, now = {}, time.monotonic()
        for key, r in self.session.robots.items():
            pushed = r.present
            if pushed is not None:
                head, antennas, at = pushed
                out[key] = PresentPositions(self.layouts[key].joints(head, antennas), max(0.0, now - at))
        return out

    def recent(self) -> dict[str, dict]:
        """Per robot: rate, jitter, ... over the last second."""
        return {k: r.stats.recent() for k, r in self.session.robots.items()}

    @property
    def results(self) -> dict[str, RobotResult]:
        return self.session.results if self.session.started else {}

    @property
    def final_feeds(self) -> dict[str, dict]:
        return {k: f.stats.as_dict() for k, f in self.goal_feeds.items()}

    @property
    def warnings(self) -> list[str]:
        return list(self.session.warnings)

    def close(self) -> None:
        self.session.close()
