"""Talking to one Reachy Mini daemon (`reachy-mini-daemon`): its REST API and its SDK stream.

REST (`requests`, short timeouts, no proxies from the environment) for what needs an
answer: the daemon's status, the robot's state (`/api/state/full`), the motors' mode
(`/api/motors/...`), a minimum-jerk move (`/api/move/goto`) and whether one still runs.

The SDK WebSocket (`/ws/sdk`, `websockets`' threaded client) for the 50 Hz target stream.
The daemon answers no command on it (fire-and-forget) and pushes the robot's joint
positions at its own 50 Hz to every client. `TargetStream` never lets the network block
its caller: `post` puts the newest target in a one-slot box and returns at once; a sender
thread sends it (a target not sent before the next one arrives is replaced and counted),
and a reader thread keeps the newest pushed joint positions, so that a daemon that stops
taking targets or stops pushing is seen from the control loop within a tick.
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from array import array
from dataclasses import dataclass

import numpy as np

from dyadbot.reachy.address import DaemonAddress
from dyadbot.reachy.errors import DaemonError, DaemonLost, DaemonRefused, DaemonUnreachable

REQUEST_TIMEOUT_S = 2.0
OPEN_TIMEOUT_S = 3.0
CLOSE_TIMEOUT_S = 0.5
MOTORS_ON, MOTORS_OFF = "enabled", "disabled"


@dataclass(frozen=True)
class DaemonState:
    """The robot as the daemon reports it, in the daemon's (the SDK's) conventions."""

    head_pose: np.ndarray  # (4, 4) in the base's frame; identity = the init pose
    body_yaw: float  # rad
    antennas: np.ndarray  # (2,) rad, [right, left], the SDK's sign (minus the MJCF's)
    head_joints: np.ndarray  # (7,) rad: yaw_body, stewart_1..6
    motor_mode: str  # "enabled", "disabled" or "gravity_compensation"


@dataclass(frozen=True)
class PushedJoints:
    """One `joint_positions` message the daemon pushed, with when it arrived."""

    at: float  # time.monotonic()
    head_joints: np.ndarray  # (7,)
    antennas: np.ndarray  # (2,) the SDK's sign


class DaemonClient:
    """The REST side of one daemon; every failure is one `DaemonError` line naming it."""

    def __init__(self, address: DaemonAddress, timeout_s: float = REQUEST_TIMEOUT_S):
        import requests

        self.address, self.timeout_s = address, timeout_s
        self._requests = requests
        self.session = requests.Session()
        self.session.trust_env = False  # a local daemon: no proxy from the environment

    # --- requests ----------------------------------------------------------------------------
    def _call(self, method: str, path: str, body: dict | None = None, timeout: float | None = None):
        r = self._requests
        url = self.address.http + path
        try:
            reply = self.session.request(method, url, json=body, timeout=timeout or self.timeout_s)
        except r.exceptions.Timeout:
            raise DaemonUnreachable(f"the Reachy Mini daemon at {self.address} did not answer {method} {path} "
                                    f"within {timeout or self.timeout_s:g} s; check that it runs and is not "
                                    "overloaded") from None
        except r.exceptions.ConnectionError:
            raise DaemonUnreachable(f"no Reachy Mini daemon answers at {self.address} (connection refused or "
                                    "host unreachable); start it (`reachy-mini-daemon`, on the robot it runs "
                                    "by itself) or check the host and port") from None
        if reply.status_code >= 400:
            detail = _detail(reply)
            raise DaemonRefused(f"the Reachy Mini daemon at {self.address} refused {method} {path} "
                                f"(HTTP {reply.status_code}{': ' + detail if detail else ''})")
        try:
            return reply.json()
        except ValueError:
            raise DaemonRefused(f"{self.address} answered {method} {path} with something that is not "
                                "JSON; is it a Reachy Mini daemon (`reachy-mini-daemon`)?") from None

    def status(self) -> dict:
        """`GET /api/daemon/status`; refuses a daemon that is not running its backend."""
        status = self._call("GET", "/api/daemon/status")
        if not isinstance(status, dict) or "state" not in status:
            raise DaemonRefused(f"{self.address} does not answer as a Reachy Mini daemon "
                                "(no 'state' in /api/daemon/status)")
        if status["state"] != "running":
            error = status.get("error") or (status.get("backend_status") or {}).get("error")
            raise DaemonRefused(f"the Reachy Mini daemon at {self.address} is {status['state']!r}, not running"
                                f"{' (' + str(error) + ')' if error else ''}; start its backend "
                                f"(`curl -X POST '{self.address.http}/api/daemon/start?wake_up=false'`) or restart it")
        return status

    def state(self) -> DaemonState:
        """`GET /api/state/full` with the head pose as a matrix and the head joints."""
        s = self._call("GET", "/api/state/full?with_head_joints=true&use_pose_matrix=true"
                              "&with_control_mode=true")
        try:
            return DaemonState(
                head_pose=np.array(s["head_pose"]["m"], dtype=float).reshape(4, 4),
                body_yaw=float(s["body_yaw"]),
                antennas=np.array(s["antennas_position"], dtype=float).reshape(2),
                head_joints=np.array(s["head_joints"], dtype=float).reshape(7),
                motor_mode=str(s["control_mode"]))
        except (KeyError, TypeError, ValueError):
            raise DaemonRefused(f"the Reachy Mini daemon at {self.address} sent a state dyadbot cannot read "
                                "(/api/state/full); dyadbot needs reachy-mini 1.16") from None

    def motor_mode(self) -> str:
        return str(self._call("GET", "/api/motors/status")["mode"])

    def set_motor_mode(self, mode: str) -> None:
        self._call("POST", f"/api/motors/set_mode/{mode}")

    def busy(self) -> bool:
        """Whether a move of the daemon's own runs (it then ignores targets): an empty target
        (`POST /api/move/set_target {}`, which moves nothing) comes back 'ignored'."""
        return self._call("POST", "/api/move/set_target", {}).get("status") == "ignored"

    def goto(self, head: np.ndarray, antennas: np.ndarray, body_yaw: float, duration: float) -> str:
        """Start the daemon's minimum-jerk move to a target; returns its move id."""
        body = {"head_pose": {"m": [float(v) for v in np.asarray(head).reshape(16)]},
                "antennas": [float(a) for a in antennas], "body_yaw": float(body_yaw),
                "duration": float(duration), "interpolation": "minjerk"}
        return str(self._call("POST", "/api/move/goto", body)["uuid"])

    def stop_move(self, move: str) -> None:
        """Stop a move started through the REST API (gone already: nothing to do)."""
        with contextlib.suppress(DaemonRefused):
            self._call("POST", "/api/move/stop", {"uuid": move})

    def running(self) -> list[str]:
        """Ids of the moves started through the REST API that still run."""
        return [str(m["uuid"]) for m in self._call("GET", "/api/move/running")]

    def close(self) -> None:
        self.session.close()


def _detail(reply) -> str:
    """The daemon's own reason (its JSON `detail`), else the HTTP reason phrase."""
    try:
        detail = reply.json().get("detail", "")
    except (ValueError, AttributeError):
        detail = reply.reason or ""
    return " ".join(str(detail).split())[:160]


class TargetStream:
    """The SDK WebSocket of one daemon: non-blocking target sends, pushed joint positions."""

    def __init__(self, address: DaemonAddress):
        from websockets.exceptions import WebSocketException
        from websockets.sync.client import connect

        self.address = address
        try:
            self.ws = connect(f"{address.ws}/ws/sdk", open_timeout=OPEN_TIMEOUT_S, close_timeout=CLOSE_TIMEOUT_S,
                              proxy=None, compression=None, max_queue=64)
        except (OSError, TimeoutError, WebSocketException) as e:
            raise DaemonUnreachable(f"the Reachy Mini daemon at {address} did not open its SDK stream "
                                    f"(/ws/sdk: {' '.join(str(e).split())[:120]}); restart the daemon") from None
        self.lost: str | None = None  # why the stream ended, once it has
        self.pushed: PushedJoints | None = None
        self.sent = 0  # targets sent (commands not counted)
        self.replaced = 0  # targets replaced by a newer one before they were sent
        self.send_s = array("d")  # seconds each send took
        self._commands: list[str] = []  # sent in order, before the next target
        self._target: str | None = None
        self._pending_since: float | None = None  # when the oldest unsent message was posted
        self._wake = threading.Condition()
        self._closing = False
        self._reader = threading.Thread(target=self._read, name=f"daemon {address} reader", daemon=True)
        self._sender = threading.Thread(target=self._send, name=f"daemon {address} sender", daemon=True)
        self._reader.start()
        self._sender.start()

    # --- the control loop's side ----------------------------------------------------------------
    def post(self, message: dict) -> None:
        """Send a target as soon as the sender can; never waits. A target still unsent is replaced."""
        text = json.dumps(message)
        with self._wake:
            if self._target is not None:
                self.replaced += 1
            self._target = text
            if self._pending_since is None:
                self._pending_since = time.monotonic()
            self._wake.notify()

    def command(self, message: dict) -> None:
        """Queue a command (sent in order, none ever replaced)."""
        with self._wake:
            self._commands.append(json.dumps(message))
            if self._pending_since is None:
                self._pending_since = time.monotonic()
            self._wake.notify()

    def pending_s(self) -> float:
        """How long the oldest message not yet sent has waited (0 when all are out)."""
        since = self._pending_since
        return 0.0 if since is None else time.monotonic() - since

    def flush(self, timeout: float) -> bool:
        """Wait until every posted message is out; False if not within `timeout`."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self._pending_since is None or self.lost:
                return self._pending_since is None
            time.sleep(0.002)
        return False

    # --- threads ----------------------------------------------------------------------------------
    def _send(self) -> None:
        while True:
            with self._wake:
                while not self._closing and not self._commands and self._target is None:
                    self._wake.wait()
                if self._closing:
                    return
                is_target = not self._commands
                if is_target:
                    text, self._target = self._target, None
                else:
                    text = self._commands.pop(0)
            t = time.monotonic()
            try:
                self.ws.send(text)
            except Exception as e:  # noqa: BLE001 - a closed or broken stream ends it
                self._end(f"sending failed: {type(e).__name__}")
                return
            if is_target:
                self.send_s.append(time.monotonic() - t)
                self.sent += 1
            with self._wake:
                if not self._commands and self._target is None:
                    self._pending_since = None
                else:
                    self._pending_since = time.monotonic()

    def _read(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            for raw in self.ws:
                try:
                    msg = json.loads(raw)
                except ValueError:
                    continue
                if isinstance(msg, dict) and msg.get("type") == "joint_positions":
                    with contextlib.suppress(KeyError, TypeError, ValueError):
                        self.pushed = PushedJoints(time.monotonic(),
                                                   np.array(msg["head_joint_positions"], dtype=float).reshape(7),
                                                   np.array(msg["antennas_joint_positions"], dtype=float).reshape(2))
            self._end("its stream closed")
        except ConnectionClosed:
            self._end("its stream closed")
        except Exception as e:  # noqa: BLE001
            self._end(f"reading failed: {type(e).__name__}")

    def _end(self, why: str) -> None:
        if self.lost is None and not self._closing:
            self.lost = why

    def check(self) -> None:
        """Raise `DaemonLost` if the stream has ended."""
        if self.lost:
            raise DaemonLost(f"the Reachy Mini daemon at {self.address} went away mid-run ({self.lost})")

    def close(self) -> None:
        """Send what is posted (briefly), then close; never blocks for long."""
        self.flush(0.2)
        with self._wake:
            self._closing = True
            self._wake.notify_all()
        if self._sender.is_alive() and self._pending_since is not None:  # a send is stuck: unblock it
            with contextlib.suppress(OSError):
                self.ws.socket.shutdown(socket.SHUT_RDWR)
        with contextlib.suppress(Exception):
            self.ws.close()
        self._sender.join(timeout=1.0)
        self._reader.join(timeout=1.0)


def require_requests_and_websockets() -> None:
    """One line when the extra's HTTP/WebSocket libraries are missing."""
    for module in ("requests", "websockets"):
        try:
            __import__(module)
        except ModuleNotFoundError:
            raise DaemonError(f"driving a Reachy Mini through its daemon needs the Python package "
                              f"{module!r}: `pip install 'dyadbot[reachy]'`") from None
