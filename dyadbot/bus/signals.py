"""`stop_on_signals`: SIGINT and SIGTERM as a soft stop of every bus of a run.

Shared by `play_trajectory`, the Reachy daemons' player and the live loop, so that Ctrl-C
means the same everywhere: brake to a standstill, then torque off, with no second Ctrl-C.
"""

from __future__ import annotations

import contextlib
import signal
import threading

from dyadbot.bus.stop import StopControl


@contextlib.contextmanager
def stop_on_signals(control: StopControl, enabled: bool = True):
    """SIGINT and SIGTERM → hold (brake to a standstill), then torque off: safe within 0.5 s,
    with no second Ctrl-C. Restored afterwards. Does nothing off the main thread."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_int(signum, frame):
        control.interrupt("interrupted (Ctrl-C)")

    def on_term(signum, frame):
        control.interrupt("terminated (SIGTERM)")

    old = {sig: signal.signal(sig, h) for sig, h in ((signal.SIGINT, on_int), (signal.SIGTERM, on_term))}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
