"""`BusClient`: the owner's side of the bus process (`dyadbot.bus.server`).

It starts the bus process, hands it the robots (`open`) and their plans (`start`), feeds it
(goals, stop requests, a heartbeat every HEARTBEAT_S) and mirrors what it reports: the stop
state (`control`, a `RemoteControl`), status, telemetry, feed events and, at the end, every
robot's `RobotResult`. Sending goes through one queue and one thread, so signal handlers and
any thread may send (`SimpleQueue.put` is reentrant).

If the bus process dies (killed, out of memory), the owner notices the socket's EOF at once
and takes the ports over: it locks and opens each one and turns torque off on every servo,
read back (`rescue.torque_off_after_crash`) — the only protection Feetech servos have when
the process that drives them is killed. The run then ends with a fault naming what happened.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path

from dyadbot.bus.errors import BusProcessDied
from dyadbot.bus.rescue import torque_off_after_crash
from dyadbot.bus.session import SessionSpec, SessionState
from dyadbot.bus.stop import _RANK, StopControl
from dyadbot.bus.streamer import RobotResult

HEARTBEAT_S = 0.1
OPEN_TIMEOUT_S = 120.0  # start-up of the bus process and verifying every bus


class RemoteControl(StopControl):
    """The bus process's stop state, mirrored; `request` forwards to it (signal-safe)."""

    def __init__(self, client: BusClient, stop_others_on_fault: bool):
        super().__init__(stop_others_on_fault)
        self._client = client

    def request(self, mode: str, reason: str) -> None:
        if _RANK[mode] > _RANK[self.mode]:  # no lock: this may run in a signal handler
            self.mode = mode
            self.reason = self.reason or reason
        self._client.send(("stop", mode, reason, self.interrupted))

    def mirror(self, state: SessionState) -> None:
        self.mode, self.reason = state.mode, state.reason or self.reason
        for robot, message in state.faults.items():
            self.faults.setdefault(robot, message)
        self.interrupted = self.interrupted or state.interrupted


class BusClient:
    def __init__(self, spec: SessionSpec, *, on_events=None, on_answers=None, on_status=None):
        self.spec = spec
        self.on_events, self.on_answers, self.on_status = on_events, on_answers, on_status
        self.control = RemoteControl(self, spec.stop_others_on_fault)
        self.status: dict | None = None  # the latest ("status", t, per robot)
        self.status_t = 0.0
        self.telemetry: queue.SimpleQueue = queue.SimpleQueue()  # (t, per robot)
        self.results: dict[str, RobotResult] = {}
        self.feeds: dict[str, dict] = {}
        self.warnings: list[str] = []
        self.armed = False
        self.died: str | None = None
        self.done = threading.Event()
        self._replies: queue.SimpleQueue = queue.SimpleQueue()
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        mine, theirs = socket.socketpair()
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))])}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dyadbot.bus.server", "--fd", str(theirs.fileno()), "--owner", str(os.getpid())],
            pass_fds=(theirs.fileno(),), start_new_session=True, stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, env=env)
        theirs.close()
        self.conn = Connection(mine.detach())
        self._closed = False
        self._receiver = threading.Thread(target=self._receive, name="bus process reader", daemon=True)
        self._sender = threading.Thread(target=self._send_loop, name="bus process writer", daemon=True)
        self._receiver.start()
        self._sender.start()

    # --- talking -----------------------------------------------------------------------------
    def send(self, msg) -> None:
        self._outbox.put(msg)

    def _send_loop(self) -> None:
        while True:
            try:
                msg = self._outbox.get(timeout=HEARTBEAT_S)
            except queue.Empty:
                msg = ("hb",)
            if msg is None:
                return
            try:
                self.conn.send(msg)
            except (OSError, ValueError):
                return

    def _call(self, msg, timeout: float):
        self.send(msg)
        try:
            reply = self._replies.get(timeout=timeout)
        except queue.Empty:
            self.close()
            raise BusProcessDied(f"the bus process did not answer for {timeout:g} s; it was stopped") from None
        if reply[0] == "error":
            raise reply[1]
        if reply[0] == "died":
            raise BusProcessDied(reply[1])
        return reply

    def open(self, timeout: float = OPEN_TIMEOUT_S) -> dict:
        """Open and verify every robot's bus in the bus process; returns the start poses.
        Bad input raises there and here (an InputError: nothing moved)."""
        _, starts, warnings = self._call(("open", self.spec), timeout)
        self.warnings = list(warnings)
        return starts

    def start(self, plans: dict, *, status_every_s: float | None = None,
              telemetry_every_s: float | None = None, timeout: float = 30.0) -> tuple[float, float | None]:
        """Arm the servos and start streaming `plans`; returns (clock start, run length or None)."""
        self.armed = True  # from here on, a death of the bus process means a takeover
        _, t0, total = self._call(("start", plans, {"status_every_s": status_every_s,
                                                    "telemetry_every_s": telemetry_every_s}), timeout)
        return t0, total

    def wait(self, timeout: float | None = None) -> bool:
        """True once the run is over (the report is in)."""
        return self.done.wait(timeout)

    # --- what comes back -----------------------------------------------------------------------
    def _receive(self) -> None:
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                break
            except Exception as e:  # an answer that cannot be read: treat the link as gone
                print(f"warning: unreadable message from the bus process ({e!r})", file=sys.stderr)
                break
            kind = msg[0]
            if kind in ("opened", "armed", "error"):
                self._replies.put(msg)
            elif kind == "control":
                self.control.mirror(msg[1])
            elif kind == "status":
                self.status_t, self.status = msg[1], msg[2]
                if self.on_status:
                    self.on_status(msg[2])
            elif kind == "telemetry":
                self.telemetry.put((msg[1], msg[2]))
            elif kind == "events" and self.on_events:
                self.on_events(msg[1])
            elif kind == "answered" and self.on_answers:
                self.on_answers(msg[1])
            elif kind == "done":
                self.results, self.feeds = msg[1], msg[2]
                self.warnings = list(msg[3])
                self.control.mirror(msg[4])
                self.done.set()
        if not self.done.is_set() and not self._closed:
            self._died()

    def _died(self) -> None:
        """The bus process is gone without its report: find out how, and make the servos safe."""
        code = None
        with contextlib.suppress(subprocess.TimeoutExpired):
            code = self.proc.wait(timeout=1.0)
        how = (f"was killed by {signal.Signals(-code).name}" if code is not None and code < 0
               else f"exited with code {code}" if code is not None else "stopped answering")
        message = f"the bus process (pid {self.proc.pid}) {how}"
        if not self.armed:
            self.died = message + " before any servo was armed"
            self._replies.put(("died", self.died))
            self.done.set()
            return
        parts, unsafe = [], []
        for key, robot in self.spec.units:
            port = self.spec.ports[key]
            off, unanswered, error = torque_off_after_crash(robot, port, self.spec.timeout_ms)
            parts.append(f"{key} {len(off)}/{len(off) + len(unanswered)}")
            if unanswered:
                unsafe.append(f"{key} servos {', '.join(map(str, unanswered))}"
                              + (f" ({error})" if error else ""))
            self.results[key] = RobotResult(key, port, stop_mode="torque off",
                                                   stop_reason="the bus process died", fault=message,
                                                   fault_time=time.monotonic(), stop_time=time.monotonic(),
                                                   torque_off=off, unanswered=unanswered)
        self.died = (f"{message}; this process took over the ports and turned torque off "
                     f"({', '.join(parts)} servos confirmed)")
        if unsafe:
            self.died += (f"; {'; '.join(unsafe)} did not confirm — they may still hold their last "
                          "position with torque on: switch their power off")
        self.control.faults.setdefault("bus process", self.died)
        self._replies.put(("died", self.died))
        self.done.set()

    # --- the end -------------------------------------------------------------------------------
    def close(self, timeout: float = 5.0) -> None:
        """Tell the bus process to finish (it stops the robots first if they still run) and
        wait for it to exit, so that its ports are free again when this returns."""
        if self._closed:
            return
        self.send(("quit",))
        try:
            self.proc.wait(timeout=timeout + 10.0 if self.armed and not self.done.is_set() else timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._closed = True
        self.send(None)
        self._receiver.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self.conn.close()
