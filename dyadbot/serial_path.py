"""Tell, without opening it, whether a path can be a serial port.

A `--port` value names a serial port (a path) or a Reachy Mini daemon (`daemon://HOST:PORT`,
parsed by `dyadbot.reachy.address`); `is_daemon_address` tells the two apart, for the bus,
the Reachy driver and the CLI alike. A serial port is a character device. Memory devices (/dev/null, /dev/zero, /dev/urandom:
major number 1), regular files and folders are not; opening them as a port fails with
"Inappropriate ioctl for device", which says nothing useful, so the CLI refuses them first.
"""

from __future__ import annotations

import os
import stat

MEMORY_DEVICE_MAJOR = 1  # Linux: /dev/null, /dev/zero, /dev/full, /dev/random, /dev/urandom
EXAMPLE = "e.g. /dev/ttyUSB0 or /dev/ttyACM0 (`ls /dev/ttyUSB* /dev/ttyACM*`)"
DAEMON_SCHEME = "daemon"  # daemon://HOST[:PORT]


def is_daemon_address(where: str) -> bool:
    """Whether a `--port` value names a daemon (`daemon://...`) rather than a serial port."""
    return str(where).strip().lower().startswith(f"{DAEMON_SCHEME}://")


def serial_port_problem(path: str) -> str | None:
    """Why `path` cannot be a serial port (one line), or None when it may be one."""
    try:
        mode = os.stat(path)
    except OSError:
        return None  # a missing port has its own message
    if stat.S_ISDIR(mode.st_mode):
        kind = "a folder"
    elif stat.S_ISREG(mode.st_mode):
        kind = "a regular file"
    elif stat.S_ISCHR(mode.st_mode) and os.major(mode.st_rdev) == MEMORY_DEVICE_MAJOR:
        kind = "a memory device (like /dev/null)"
    elif not stat.S_ISCHR(mode.st_mode):
        kind = "not a character device"
    else:
        return None
    return f"{path} is not a serial port: it is {kind}; give the port of the USB adapter, {EXAMPLE}"
