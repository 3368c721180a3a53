"""`BusSession`: the robots of one run, driven in the process that owns their ports.

Used by the bus process (`dyadbot.bus.server`), in steps, so that bad input never moves
anything: `open()` opens and verifies every bus (taking each port's lock) and reads every
start pose (inside the limits?), and checks alarms; `start(plans)` arms every servo (goal =
present, torque on, Bus Watchdog on) and runs one `RobotStreamer` thread per bus on one
deadline clock. A plan is a `TrajectoryPlan` (`play`: the whole trajectory, known in
advance) or a `FeedPlan` (`live`: a `GoalFeed` filled while it runs); both begin with a
minimum-jerk move from the read positions that takes the same time on every robot. Every
exit ends in a soft stop and torque off, in the streamers.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from dyadbot.bus.clock import ControlThreads
from dyadbot.bus.connect import AUTO, RobotBus, open_robot
from dyadbot.bus.feed import GoalFeed
from dyadbot.bus.stop import StopControl
from dyadbot.bus.streamer import Plan, RobotResult, RobotStreamer, StreamSettings
from dyadbot.robot import RobotDescription


@dataclass
class SessionSpec:
    """Everything the bus process needs to open the robots (sent to it, so: plain data)."""

    robots: list[RobotDescription]
    ports: dict[str, str]  # per robot, by its key
    settings: dict[str, StreamSettings]  # per robot, by its key
    stop_others_on_fault: bool = True
    calibration: object = AUTO  # "auto", or robot name → Calibration / None
    timeout_ms: float | None = None
    retries: int | None = None
    keys: list[str] = field(default_factory=list)  # per robot: its seat key (dyadbot.seats); default its name

    @property
    def units(self) -> list[tuple[str, RobotDescription]]:
        """(key, robot) of every robot: the key names it in ports, settings and results."""
        keys = self.keys or [r.name for r in self.robots]
        return list(zip(keys, self.robots, strict=True))

    def calibration_for(self, name: str):
        return self.calibration if self.calibration == AUTO else self.calibration.get(name, AUTO)  # type: ignore[union-attr]


@dataclass
class TrajectoryPlan:
    """`play`: one target per control tick, (N, J) radians."""

    targets: np.ndarray

    def first(self) -> np.ndarray:
        return self.targets[0]

    def build(self, q_start: np.ndarray, startup_s: float, dt: float, **_) -> Plan:
        return Plan.build(q_start, startup_s, self.targets, dt)


@dataclass
class FeedPlan:
    """`live`: goals come while it runs; `idle(t)` is the motion shown while none do."""

    idle: Callable[[float], np.ndarray]
    capacity: int = 1000
    blend_s: float = 0.4
    announce_s: float = 0.1

    def first(self) -> np.ndarray:
        return np.asarray(self.idle(0.0), dtype=float)

    def build(self, q_start: np.ndarray, startup_s: float, dt: float, on_event=None, on_answer=None) -> GoalFeed:
        return GoalFeed.startup_to_idle(q_start, self.idle, startup_s, dt, capacity=self.capacity,
                                        blend_s=self.blend_s, announce_s=self.announce_s,
                                        on_event=on_event, on_answer=on_answer)


@dataclass
class SessionState:
    """Where the run stands, for the process that feeds it."""

    mode: str | None
    reason: str
    faults: dict[str, str] = field(default_factory=dict)
    interrupted: bool = False


class BusSession:
    def __init__(self, spec: SessionSpec):
        self.spec = spec
        self.control = StopControl(spec.stop_others_on_fault)
        self.opened: list[RobotBus] = []
        self.streamers: list[RobotStreamer] = []
        self.starts: dict[str, np.ndarray] = {}
        self.plans: dict[str, object] = {}
        self.loops = ControlThreads()
        self.t0: float | None = None
        self.bus_warnings: list[str] = []
        self._switch: float | None = None

    def open(self) -> dict[str, np.ndarray]:
        """Open and verify every bus, read every start pose (inside the limits?), check alarms."""
        s = self.spec
        try:
            for key, robot in s.units:
                self.opened.append(open_robot(robot, s.ports[key], calibration=s.calibration_for(robot.name),
                                              timeout_ms=s.timeout_ms, retries=s.retries))
            self.streamers = [RobotStreamer(rb, s.settings[key], self.control, name=key)
                              for (key, _), rb in zip(s.units, self.opened, strict=True)]
            for st in self.streamers:
                self.starts[st.name] = st.limiter_clamp(st.read_start_pose())
            for st in self.streamers:
                st.check_alarms()
        except BaseException:
            self.close()
            raise
        self.bus_warnings = [w for rb in self.opened for w in rb.bus.warnings]
        return dict(self.starts)

    @property
    def warnings(self) -> list[str]:
        return self.bus_warnings + sorted({w for st in self.streamers for w in st.result.warnings})

    def start(self, plans: Mapping[str, object], **callbacks) -> float:
        """Arm every servo, build each robot's plan (same startup time on every robot) and
        start the control threads; returns the clock's start time. `callbacks(name)` gives
        the `on_event`/`on_answer` of a robot's feed."""
        startup = max(st.startup_duration(self.starts[st.name], plans[st.name].first()) for st in self.streamers)
        for st in self.streamers:
            cb = {k: f(st.name) for k, f in callbacks.items()}
            self.plans[st.name] = plans[st.name].build(self.starts[st.name], startup, st.settings.dt, **cb)
        armed: list[RobotStreamer] = []
        try:
            for st in self.streamers:
                armed.append(st)
                st.arm()
        except BaseException:  # nothing has moved yet: torque off what was armed, re-raise
            for st in armed:
                with contextlib.suppress(Exception):
                    st.torque_off()
            self.close()
            raise
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, 0.0002))  # hand the GIL over quickly between the buses
        loops = {st.name: (st.settings, functools.partial(st.run, plan=self.plans[st.name],
                                                          q_start=self.starts[st.name]))
                 for st in self.streamers}
        self.t0 = self.loops.start(loops, self.plans.values(), "stream")  # one start time for every bus
        return self.t0

    @property
    def total_s(self) -> float | None:
        """Length of the run when known in advance (a trajectory), else None."""
        n = [p.n_ticks * st.settings.dt for st in self.streamers
             if (p := self.plans.get(st.name)) is not None and p.n_ticks is not None]
        return max(n) if n and len(n) == len(self.streamers) else None

    @property
    def started(self) -> bool:
        return self.loops.started

    def alive(self) -> bool:
        return self.loops.alive()

    def join(self, timeout: float) -> None:
        self.loops.join(timeout)

    @property
    def state(self) -> SessionState:
        c = self.control
        return SessionState(c.mode, c.reason, dict(c.faults), c.interrupted)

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
