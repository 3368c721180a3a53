"""Real Reachy Mini daemons for the tests: `reachy-mini-daemon --mockup-sim` on localhost.

Each daemon runs with a HOME and temporary folder of its own, telemetry off
(REACHY_MINI_TELEMETRY=0), no media, no dataset downloads or update checks, bound to
127.0.0.1 on a free port, and starts asleep (no wake-up move), as a robot that was just
switched on. It is stopped by its pid (SIGTERM, then SIGKILL). Tests skip, saying why, when
the `reachy` extra or the daemon's command is missing.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from reachy_helpers import EXTRA_MISSING, HAVE_REACHY

DAEMON = Path(sys.executable).parent / "reachy-mini-daemon"
HAVE_CLIENT = all(importlib.util.find_spec(m) is not None for m in ("requests", "websockets"))
START_TIMEOUT_S = 90.0  # 3-6 s on an idle machine; much more on a loaded one


def skip_reason() -> str | None:
    if not HAVE_REACHY:
        return EXTRA_MISSING
    if not DAEMON.exists():
        return f"the Reachy Mini daemon's command is not installed ({DAEMON} is missing)"
    if not HAVE_CLIENT:
        return "the reachy extra's HTTP/WebSocket packages (requests, websockets) are missing"
    return None


needs_daemon = pytest.mark.skipif(skip_reason() is not None, reason=skip_reason() or "")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Daemon:
    """One started daemon: its address, process and log."""

    port: int
    proc: subprocess.Popen
    log: Path
    _http: object = field(default=None, repr=False)

    @property
    def address(self) -> str:
        return f"daemon://127.0.0.1:{self.port}"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def get(self, path: str, timeout: float = 2.0):
        import requests

        if self._http is None:
            self._http = requests.Session()
            self._http.trust_env = False
        r = self._http.get(self.url + path, timeout=timeout)
        r.raise_for_status()
        return r.json()

    def post(self, path: str, body=None, timeout: float = 5.0):
        import requests

        r = requests.post(self.url + path, json=body, timeout=timeout, proxies={"http": None})
        r.raise_for_status()
        return r.json()

    def motors(self) -> str:
        return self.get("/api/motors/status")["mode"]

    def state(self) -> dict:
        s = self.get("/api/state/full?with_head_joints=true&use_pose_matrix=true")
        return {"t": time.monotonic(), "head_joints": np.array(s["head_joints"]),
                "antennas": np.array(s["antennas_position"]), "body_yaw": s["body_yaw"],
                "head_pose": np.array(s["head_pose"]["m"]).reshape(4, 4), "mode": s["control_mode"]}

    def put_to_sleep_pose(self) -> None:
        """Back to the sleep pose, limp, as after the daemon's own goto_sleep."""
        from reachy_mini.reachy_mini import SLEEP_ANTENNAS_JOINT_POSITIONS, SLEEP_HEAD_POSE

        self.post("/api/motors/set_mode/enabled")
        move = self.post("/api/move/goto", {"head_pose": {"m": list(np.asarray(SLEEP_HEAD_POSE).reshape(16))},
                                            "antennas": list(SLEEP_ANTENNAS_JOINT_POSITIONS), "body_yaw": 0.0,
                                            "duration": 0.5})["uuid"]
        end = time.monotonic() + 10
        while any(m["uuid"] == move for m in self.get("/api/move/running")) and time.monotonic() < end:
            time.sleep(0.05)
        self.post("/api/motors/set_mode/disabled")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL, to this daemon's pid only."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)

    def kill(self) -> None:
        """SIGKILL, as a daemon that dies mid-run."""
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5)


def launch_daemon(root: Path) -> Daemon:
    """Start one mockup daemon in `root` (its HOME, temp folder and log); `wait_ready` next."""
    home, tmp = root / "home", root / "tmp"
    home.mkdir(parents=True, exist_ok=True)
    tmp.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.lower().endswith("_proxy")}
    env.update(HOME=str(home), TMPDIR=str(tmp), REACHY_MINI_TELEMETRY="0", HF_HUB_OFFLINE="1",
               XDG_CACHE_HOME=str(home / ".cache"), XDG_CONFIG_HOME=str(home / ".config"))
    port = free_port()
    log = root / "daemon.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [str(DAEMON), "--mockup-sim", "--no-media", "--headless", "--no-nfc",
             "--fastapi-host", "127.0.0.1", "--fastapi-port", str(port), "--no-preload-datasets",
             "--dataset-update-interval", "0", "--no-wake-up-on-start", "--no-goto-sleep-on-stop",
             "--log-level", "WARNING"],
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=str(root),
            start_new_session=True)
    return Daemon(port, proc, log)


def wait_ready(d: Daemon) -> Daemon:
    """Until the daemon's backend runs and answers a state request."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if d.proc.poll() is not None:
            raise RuntimeError(f"reachy-mini-daemon exited ({d.proc.returncode}): {d.log.read_text()[-2000:]}")
        with contextlib.suppress(Exception):
            if d.get("/api/daemon/status", timeout=1.0)["state"] == "running":
                d.get("/api/state/full")
                return d
        time.sleep(0.2)
    d.stop()
    raise RuntimeError(f"reachy-mini-daemon did not start within {START_TIMEOUT_S:g} s: {d.log.read_text()[-2000:]}")


@contextlib.contextmanager
def daemons(root: Path, n: int):
    """`n` daemons side by side (started together), stopped by pid afterwards."""
    started: list[Daemon] = []
    try:
        for i in range(n):
            started.append(launch_daemon(root / f"daemon{i}"))
        for d in started:
            wait_ready(d)
        yield started
    finally:
        for d in started:
            d.stop()
