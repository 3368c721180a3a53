"""Errors of driving a Reachy Mini through its daemon.

`DaemonError` is bad input, found before anything moves (no daemon at the address, one that
refuses a request, one that is not ready or is busy with a move of its own): one line, exit
code 2, as `BusError` for a serial port. `DaemonLost` is a daemon that stops answering, or
closes the stream, while its robot runs: the other robots are stopped softly and the run
ends with exit code 1, as `BusLost` for a serial port.
"""

from __future__ import annotations

from dyadbot.bus.errors import BusError, BusLost


class DaemonError(BusError):
    """A daemon that cannot be used as given (not there, refusing, not ready, busy)."""


class DaemonUnreachable(DaemonError):
    """Nothing answers at the daemon's address, or it does not answer in time."""


class DaemonRefused(DaemonError):
    """The daemon answered a request with an error (or with something not its API)."""


class DaemonLost(BusLost):
    """The daemon stopped answering, or closed the stream, while its robot ran."""
