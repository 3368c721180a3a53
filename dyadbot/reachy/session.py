"""`DaemonSession`: the Reachy Minis of one run, each through its own daemon, on one clock.

The daemons are processes of their own, so the control loops (one `DaemonRobot` thread per
robot, 50 Hz of non-blocking sends) run here; nothing else of dyadbot runs meanwhile in
`play`. In steps, so that bad input never moves anything: `open()` reaches every daemon and
reads every robot's pose; `start(plans)` turns the motors on, runs every robot's start move
(the same length for all, so that they start together), checks that each arrived, and
starts the control threads on one deadline clock. Anything that goes wrong before the
threads run turns the motors off again before it is raised; afterwards every robot's own
loop ends in its soft stop and motors off.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Mapping

import numpy as np

from dyadbot.bus.clock import ControlThreads
from dyadbot.bus.stop import StopControl
from dyadbot.bus.streamer import RobotResult, StreamSettings
from dyadbot.reachy.address import DaemonAddress
from dyadbot.reachy.driver import START_SLACK_S, DaemonRobot
from dyadbot.reachy.errors import DaemonError
from dyadbot.reachy.guard import Guard
from dyadbot.robot import RobotDescription


class DaemonSession:
    def __init__(self, units: Mapping[str, RobotDescription], addresses: Mapping[str, str],
                 settings: Mapping[str, StreamSettings], stop_others_on_fault: bool = True):
        """`units`: seat key → robot; `addresses`: seat key → `daemon://HOST:PORT`."""
        from dyadbot.reachy.daemon_client import require_requests_and_websockets

        require_requests_and_websockets()
        parsed = {k: DaemonAddress.parse(addresses[k]) for k in units}
        seen: dict[DaemonAddress, str] = {}
        for key, address in parsed.items():
            if address in seen:
                raise DaemonError(f"{address} is given for {seen[address]} and {key}; each Reachy Mini has a "
                                  "daemon of its own (one per robot, on its own host or port)")
            seen[address] = key
        self.control = StopControl(stop_others_on_fault)
        self.robots = {k: DaemonRobot(k, units[k], parsed[k], settings[k], self.control) for k in units}
        self.loops = ControlThreads()
        self.guard: Guard | None = None  # turns the motors off if this process dies
        self.warnings: list[str] = []
        self.t0: float | None = None
        self.startup_s = 0.0

    @property
    def armed(self) -> bool:
        return any(r.armed for r in self.robots.values())

    def open(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Reach every daemon, read every robot's pose (targets, antennas), open the streams."""
        try:
            starts = {k: r.open() for k, r in self.robots.items()}
        except BaseException:
            self.close()
            raise
        for key, r in self.robots.items():
            x, a = starts[key]
            ws = r.robot.kinematics.workspace
            inside = bool(np.all(x >= ws.lower - 1e-6) and np.all(x <= ws.upper + 1e-6)
                          and ws.allowed_joints(ws.stage.solve(x[None]))[0]
                          and np.all(a >= r.antennas.lower) and np.all(a <= r.antennas.upper))
            if not inside:
                self.warnings.append(f"{key} starts outside dyadbot's limits (asleep, or moved by another app); "
                                     "the daemon's own minimum-jerk move brings it to the first frame")
        return starts

    def start(self, plans: Mapping[str, object]) -> float:
        """Motors on, start moves (one length for all), then the control threads; returns the
        clock's start. Each plan answers `first()`, `n_ticks`, `ended(k)`, `target(k)`."""
        moves: dict[str, str] = {}
        self.guard = Guard([str(r.address) for r in self.robots.values()])
        self.guard.armed()
        try:
            for r in self.robots.values():
                r.arm()
            self.startup_s = max(r.startup_duration(plans[k].first()) for k, r in self.robots.items())
            for key, r in self.robots.items():
                moves[key] = r.start_move(plans[key].first(), self.startup_s)
            until = time.monotonic() + self.startup_s + START_SLACK_S
            for key, r in self.robots.items():
                r.wait_started(moves[key], until, self.control)
            if self.control.mode is not None:  # Ctrl-C during the start move: it was stopped
                raise _Interrupted
        except BaseException as e:
            for key, r in self.robots.items():
                if key in moves:
                    with contextlib.suppress(DaemonError):
                        r.client.stop_move(moves[key])
                if r.armed:
                    r.motors_off()
            if isinstance(e, _Interrupted):
                return 0.0
            raise
        loops = {key: (r.settings, functools.partial(r.run, plan=plans[key])) for key, r in self.robots.items()}
        self.t0 = self.loops.start(loops, plans.values(), "daemon stream")  # a live feed's goals: on this clock
        return self.t0

    @property
    def started(self) -> bool:
        return self.loops.started

    def alive(self) -> bool:
        return self.loops.alive()

    def join(self, timeout: float) -> None:
        self.loops.join(timeout)

    @property
    def results(self) -> dict[str, RobotResult]:
        return {k: r.result for k, r in self.robots.items()}

    def recent(self, first: Mapping[str, int] | None = None) -> dict[str, dict]:
        """Per robot: rate, jitter, ... over its ticks from `first[key]` on (default all)."""
        return {k: r.stats.window((first or {}).get(k, 0)) for k, r in self.robots.items()}

    def close(self) -> None:
        for th in self.loops.threads:
            th.join(timeout=10.0)
        for r in self.robots.values():
            r.close()
        if self.guard is not None:  # a robot whose motors did not confirm off: the guard tries again
            self.guard.done(safe=not self.loops.alive()
                            and not any(r.result.unanswered for r in self.robots.values()))
            self.guard = None


class _Interrupted(Exception):
    """Ctrl-C or SIGTERM arrived during the start move (the motors are off again)."""
