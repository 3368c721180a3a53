"""The guard: a small process that turns the motors off if the dyadbot process driving them dies.

A daemon is a process of its own: killed mid-run (SIGKILL, the OOM killer), or stopped
(SIGSTOP), dyadbot would leave each robot holding its last target with the motors on. So
`DaemonSession` starts this guard first (`python -m dyadbot.reachy.guard ADDRESS...`, in a
session of its own so that a terminal's Ctrl-C reaches dyadbot only) and talks to it over
its stdin: `armed` once a robot's motors may be on, a heartbeat every `HEARTBEAT_S`, and
`done` once dyadbot has turned them off itself. End of input (dyadbot died) or `SILENCE_S`
without a line (dyadbot stopped) while armed and not done: the guard asks every daemon for
motors off (`POST /api/motors/set_mode/disabled`, retried for `RETRY_S`) and exits.
"""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

HEARTBEAT_S = 0.1
SILENCE_S = 1.0
RETRY_S = 3.0


class Guard:
    """dyadbot's side: start the guard process, keep it fed, tell it when all is safe."""

    def __init__(self, addresses: list[str]):
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))])}
        self.proc = subprocess.Popen([sys.executable, "-m", "dyadbot.reachy.guard", *addresses],
                                     stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True, env=env, text=True)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._beat = threading.Thread(target=self._heartbeat, name="daemon guard heartbeat", daemon=True)
        self._beat.start()

    def _send(self, line: str) -> None:
        with self._lock, contextlib.suppress(OSError, ValueError):
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()

    def _heartbeat(self) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            self._send("hb")

    def armed(self) -> None:
        """From now on the motors may be on: if dyadbot dies, the guard turns them off."""
        self._send("armed")

    def done(self, safe: bool = True) -> None:
        """`safe`: dyadbot turned the motors off itself (or never on), and the guard exits.
        Not safe (a daemon did not confirm): the guard is left to try once more, on its own."""
        self._stop.set()
        self._beat.join(timeout=1.0)
        if safe:
            self._send("done")
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        if not safe:
            return
        try:
            self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _motors_off(clients: dict) -> None:
    from dyadbot.reachy.daemon_client import MOTORS_OFF
    from dyadbot.reachy.errors import DaemonError

    pending = dict(clients)
    end = time.monotonic() + RETRY_S
    while pending and time.monotonic() < end:
        for address, client in list(pending.items()):
            with contextlib.suppress(DaemonError):
                client.set_motor_mode(MOTORS_OFF)
                if client.motor_mode() == MOTORS_OFF:
                    del pending[address]
        if pending:
            time.sleep(0.05)


def main(addresses: list[str]) -> int:
    from dyadbot.reachy.address import DaemonAddress
    from dyadbot.reachy.daemon_client import DaemonClient

    # ready before it is needed: imports and sessions now, not once dyadbot has died
    clients = {a: DaemonClient(DaemonAddress.parse(a), timeout_s=0.5) for a in addresses}
    for client in clients.values():  # a first request warms the HTTP stack and the connection
        with contextlib.suppress(Exception):
            client.motor_mode()
    armed = False
    fd = sys.stdin.fileno()
    buffer = b""
    last = time.monotonic()
    while True:
        ready, _, _ = select.select([fd], [], [], HEARTBEAT_S)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:  # dyadbot is gone
                break
            last = time.monotonic()
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            for line in lines:
                if line == b"armed":
                    armed = True
                elif line == b"done":
                    return 0
        elif time.monotonic() - last > SILENCE_S:  # dyadbot stopped (SIGSTOP) or hangs
            break
    if armed:
        _motors_off(clients)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
