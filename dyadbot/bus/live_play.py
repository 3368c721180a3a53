"""Robots driven from live goal feeds: the same safe start, limiter and stops as `play`.

`LiveBuses` does `play_trajectory`'s work in steps, because live motion is not known in
advance: `open()` opens and verifies every bus and reads every start pose (bad input raises
before anything moves); `start(feeds)` arms the servos (goal = present, torque on) and runs
one `RobotStreamer` thread per bus on one deadline clock, each fed by its `GoalFeed` (which
begins with the minimum-jerk move from the read positions to the idle pose). Every exit —
the feed's end, a stop request, a fault (which stops the other robot too, unless told
otherwise), a lost bus, an exception — ends in a soft stop and torque off, in the streamer.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Mapping

import numpy as np

from dyadbot.bus.clock import DeadlineClock
from dyadbot.bus.connect import AUTO, RobotBus, open_robot
from dyadbot.bus.errors import BusError
from dyadbot.bus.feed import GoalFeed
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.stop import HOLD, StopControl
from dyadbot.bus.streamer import RobotResult, RobotStreamer
from dyadbot.robot import RobotDescription


class LiveBuses:
    def __init__(self, robots: list[RobotDescription], ports: Mapping[str, str],
                 options: PlayOptions | None = None, control: StopControl | None = None):
        self.opts = options or PlayOptions()
        if not ports:
            raise BusError("no port given; name one per robot, e.g. --port desk-dxl=/dev/ttyUSB0")
        self.robots = [r for r in robots if r.name in ports]
        self.ports = dict(ports)
        self.control = control or StopControl(self.opts.stop_others_on_fault)
        self.opened: list[RobotBus] = []
        self.streamers: list[RobotStreamer] = []
        self.starts: dict[str, np.ndarray] = {}
        self.threads: list[threading.Thread] = []
        self.t0: float | None = None
        self._switch: float | None = None

    @property
    def dt(self) -> float:
        return self.opts.settings.dt

    def open(self) -> dict[str, np.ndarray]:
        """Open and verify every bus, read every start pose (inside the limits?), check alarms."""
        o = self.opts
        try:
            for robot in self.robots:
                cal = o.calibration if o.calibration == AUTO else o.calibration.get(robot.name, AUTO)  # type: ignore[union-attr]
                self.opened.append(open_robot(robot, self.ports[robot.name], calibration=cal,
                                              timeout_ms=o.timeout_ms, retries=o.retries))
            self.streamers = [RobotStreamer(rb, o.settings, self.control) for rb in self.opened]
            for st in self.streamers:
                self.starts[st.name] = st.limiter_clamp(st.read_start_pose())
            for st in self.streamers:
                st.check_alarms()
        except BaseException:
            self.close()
            raise
        return dict(self.starts)

    def startup_s(self, targets: Mapping[str, np.ndarray]) -> float:
        """One startup duration for every robot (from its start pose to `targets[name]`)."""
        return max(st.startup_duration(self.starts[st.name], targets[st.name]) for st in self.streamers)

    def start(self, feeds: Mapping[str, GoalFeed]) -> float:
        """Arm every servo and start the control threads; returns the clock's start time."""
        armed: list[RobotStreamer] = []
        try:
            for st in self.streamers:
                armed.append(st)
                st.arm()
            if callable(self.opts.on_armed):
                self.opts.on_armed(self.streamers)
        except BaseException:  # nothing has moved yet: torque off what was armed, re-raise
            for st in armed:
                with contextlib.suppress(Exception):
                    st.torque_off()
            self.close()
            raise
        self.t0 = time.monotonic() + 0.02
        skip = 2.0 if self.opts.settings.skip_missed else None
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, 0.0002))  # hand the GIL over quickly
        for st in self.streamers:
            feed = feeds[st.name]
            feed.bind_clock(self.t0)
            th = threading.Thread(target=st.run, args=(DeadlineClock(self.t0, st.settings.dt, skip),
                                                       feed, self.starts[st.name]),
                                  name=f"stream {st.name}", daemon=True)
            self.threads.append(th)
        for th in self.threads:
            th.start()
        return self.t0

    def alive(self) -> bool:
        return any(th.is_alive() for th in self.threads)

    def join(self, timeout: float) -> None:
        alive = [th for th in self.threads if th.is_alive()]
        if alive:
            alive[0].join(timeout)

    def hold_and_wait(self, reason: str, timeout: float = 5.0) -> None:
        self.control.request(HOLD, reason)
        for th in self.threads:
            th.join(timeout)

    @property
    def results(self) -> dict[str, RobotResult]:
        return {st.name: st.result for st in self.streamers}

    def close(self) -> None:
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None
        for rb in self.opened:
            with contextlib.suppress(Exception):
                rb.close()
        self.opened = []
