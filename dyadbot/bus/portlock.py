"""One dyadbot process per serial port: an exclusive lock keyed by the device's real path.

`PortLock.acquire(path)` takes `flock(LOCK_EX | LOCK_NB)` on a lock file named after the
device's realpath (in /run/lock when it is writable, else the user's runtime folder, else
the temporary folder; `DYADBOT_LOCK_DIR` overrides) and writes who holds it (pid, the
command, and the process that owns it when the holder is a bus process). The kernel drops
the lock when the holder dies in any way, so a lock is never stale. A second process is
refused with `PortBusyError`, one line naming the holder.

`exclusive(fd, path)` also sets TIOCEXCL on a real serial device, so that other programs
(vendor tools) cannot open it either (root can). Not on pseudo-terminals: there the flag
belongs to the pty pair and outlives its holder while the other side stays open (measured),
which would lock the supervisor out of the emulator after a crash.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import re
import shlex
import tempfile
import termios
import time
from pathlib import Path

from dyadbot.bus.errors import BusError, PortBusyError

PTY_MAJORS = range(136, 144)  # Unix98 pty slaves (/dev/pts/N)
_owner: dict | None = None  # set by a bus process: the process that feeds it


def command_line(pid: int | str = "self", limit: int = 160) -> str:
    """A process's command line, as a user would type it (`dyadbot play ...`)."""
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")[:-1]
    except OSError:
        return "?"
    names = [Path(a).name for a in args[:2]]
    if len(args) >= 3 and args[1] == "-m" and args[2].startswith("dyadbot.cli"):
        args = ["dyadbot", *args[3:]]  # python -m dyadbot.cli.main ...
    elif "dyadbot" in names:  # .venv/bin/dyadbot ..., or python .venv/bin/dyadbot ...
        args = ["dyadbot", *args[names.index("dyadbot") + 1:]]
    text = " ".join(shlex.quote(a) for a in args)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def set_owner(pid: int, command: str) -> None:
    """In a bus process: name the process it works for in every lock it takes."""
    global _owner
    _owner = {"owner_pid": int(pid), "owner_command": command}


def lock_dir() -> Path:
    env = os.environ.get("DYADBOT_LOCK_DIR")
    candidates = [Path(env)] if env else []
    candidates.append(Path("/run/lock"))
    if os.environ.get("XDG_RUNTIME_DIR"):
        candidates.append(Path(os.environ["XDG_RUNTIME_DIR"]) / "dyadbot")
    candidates.append(Path(tempfile.gettempdir()) / f"dyadbot-locks-{os.getuid()}")
    for d in candidates:
        with contextlib.suppress(OSError):
            d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK | os.X_OK):
            return d
    raise BusError("no writable folder for port locks (tried "
                   f"{', '.join(map(str, candidates))}); set DYADBOT_LOCK_DIR to one")


def lock_path(port: str) -> Path:
    real = os.path.realpath(port)
    slug = re.sub(r"[^A-Za-z0-9]+", "_", real.strip("/"))[-40:]
    return lock_dir() / f"dyadbot-{slug}-{hashlib.sha1(real.encode()).hexdigest()[:8]}.lock"


def holder(port: str) -> dict | None:
    """Who holds the port's lock (a dict with pid, command, ...), or None when it is free."""
    path = lock_path(port)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_holder(fd) or {"pid": None, "command": "another dyadbot process"}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _read_holder(fd: int) -> dict | None:
    for _ in range(5):  # the holder writes right after it locks: wait a moment for it
        with contextlib.suppress(OSError, ValueError):
            data = os.pread(fd, 4096, 0)
            if data:
                return json.loads(data.decode())
        time.sleep(0.01)
    return None


def describe(info: dict) -> str:
    pid, command = info.get("pid"), info.get("command", "?")
    if info.get("owner_pid"):
        return (f"`{info.get('owner_command', '?')}` (pid {info['owner_pid']}, its bus process "
                f"pid {pid})")
    return f"`{command}` (pid {pid})" if pid else command


class PortLock:
    def __init__(self, port: str, fd: int, path: Path):
        self.port, self.fd, self.path = port, fd, path

    @classmethod
    def acquire(cls, port: str) -> PortLock:
        """Lock `port` for this process, or raise PortBusyError naming the holder."""
        path = lock_path(port)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as e:
            raise BusError(f"cannot create the lock file {path} for {port} ({e.strerror}); "
                           "set DYADBOT_LOCK_DIR to a writable folder") from None
        with contextlib.suppress(OSError):
            os.fchmod(fd, 0o666)  # other users may lock it too (when we created it)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            info = _read_holder(fd) or {"pid": None, "command": "another dyadbot process"}
            os.close(fd)
            owner = info.get("owner_pid") or info.get("pid")
            stop = f", or stop it first (Ctrl-C in its terminal, or `kill {owner}`)" if owner else ""
            raise PortBusyError(f"serial port {port} is in use by {describe(info)}; wait for it to "
                                f"finish{stop}") from None
        info = {"pid": os.getpid(), "command": command_line(), "port": port,
                "since": time.strftime("%Y-%m-%d %H:%M:%S"), **(_owner or {})}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        return cls(port, fd, path)

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self.fd, 0)
        with contextlib.suppress(OSError):
            os.close(self.fd)  # closing drops the flock
        self.fd = None


def is_pty(path: str) -> bool:
    try:
        return os.major(os.stat(path).st_rdev) in PTY_MAJORS
    except OSError:
        return False


def exclusive(fd: int, path: str) -> bool:
    """TIOCEXCL on a real serial device (not a pty, see above); True when set."""
    if is_pty(path):
        return False
    try:
        fcntl.ioctl(fd, termios.TIOCEXCL)
        return True
    except OSError:
        return False


def not_exclusive(fd: int) -> None:
    with contextlib.suppress(OSError, ValueError):
        fcntl.ioctl(fd, termios.TIOCNXCL)
