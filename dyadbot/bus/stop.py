"""`StopControl`: the stop requests and faults shared by every bus of one run.

Requests only escalate: "rest" (ease to the rest pose, then torque off) can become "hold"
(brake to a standstill where the joints are, then torque off), never the other way.
"""

from __future__ import annotations

import threading
import time

REST, HOLD = "rest", "hold"
_RANK = {None: 0, REST: 1, HOLD: 2}


def escalates(current: str | None, wanted: str | None) -> bool:
    """Whether `wanted` starts a stop (none runs yet) or turns a rest into a hold."""
    return _RANK[wanted] > _RANK[current]


class StopControl:
    def __init__(self, stop_others_on_fault: bool = True):
        self.stop_others_on_fault = stop_others_on_fault
        self.mode: str | None = None
        self.reason = ""
        self.faults: dict[str, str] = {}
        self.interrupted = False
        self._lock = threading.Lock()

    def request(self, mode: str, reason: str) -> None:
        with self._lock:
            if escalates(self.mode, mode):
                self.mode = mode
                if not self.reason:
                    self.reason = reason

    def fault(self, robot: str, message: str) -> None:
        """Record a persistent fault of one robot; by default the others stop too."""
        with self._lock:
            self.faults.setdefault(robot, message)
        if self.stop_others_on_fault:
            self.request(HOLD, f"fault on {robot}")

    def robot_fault(self, robot: str, message: str, result) -> None:
        """A robot's streamer found a persistent fault: worded for --no-stop-other (only this
        robot stops), kept as the robot's first fault in its `result` (a RobotResult), and
        recorded here (`fault`)."""
        if not self.stop_others_on_fault:
            message = message.replace("the robots were stopped", f"{robot} was stopped (the other robot goes on)")
        if result.fault is None:
            result.fault = message
            result.fault_time = time.monotonic()
        self.fault(robot, message)

    def interrupt(self, reason: str) -> None:
        """The run was interrupted (a signal, an exception in the supervisor): hold."""
        self.interrupted = True
        self.request(HOLD, reason)

    def stop_for(self, source: str, message: str) -> None:
        """A fault of the run itself rather than of one robot (`source`: "telemetry", ...):
        recorded as the run's fault, and every robot holds with `message` as the reason."""
        with self._lock:
            self.faults.setdefault(source, message)
        self.request(HOLD, message)

    @property
    def first_fault(self) -> str | None:
        return next(iter(self.faults.values()), None)
