"""Tighter sleeps for control threads: Linux lets every timed wait of a thread end up to its
"timer slack" late (50 µs by default). A control loop sleeping to deadlines several hundred
times a second asks for 1 µs instead (prctl PR_SET_TIMERSLACK, per thread). Elsewhere this
does nothing."""

from __future__ import annotations

import ctypes
import sys

PR_SET_TIMERSLACK = 29


def tighten_timer_slack(nanoseconds: int = 1000) -> bool:
    """Set the calling thread's timer slack; True when the kernel took it."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(nanoseconds), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
