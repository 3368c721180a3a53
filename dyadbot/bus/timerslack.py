"""Waking on time, for control threads.

Linux lets every timed wait of a thread end up to its "timer slack" late (50 µs by default);
a control loop sleeping to deadlines several hundred times a second asks for 1 µs instead
(prctl PR_SET_TIMERSLACK, per thread). `request_realtime` optionally asks for a real-time
scheduling class. Elsewhere than Linux both do nothing."""

from __future__ import annotations

import ctypes
import os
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


def request_realtime(priority: int = 10) -> bool:
    """Ask for SCHED_FIFO for the calling thread (needs root or CAP_SYS_NICE); True if given.

    Control threads only block in select and sleep, so a real-time priority lets them wake
    on time on a busy machine without starving it (Linux also caps real-time threads at 95 %
    of each second)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError, PermissionError):
        return False
