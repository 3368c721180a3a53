"""Errors of the servo-bus side.

`BusError` and its subclasses are bad input (a port, a baud rate, ids, a model number, a
calibration file): the CLI prints them as one line and exits with code 2, and nothing has
moved (`PortBusyError`: another dyadbot process holds the port). `BusFault` is a fault found
while running (a servo that stops answering, a port that vanishes, an overload, the bus
process killed); the robots have already been stopped safely when it is raised.
"""

from __future__ import annotations

from dyadbot.errors import DyadbotError, InputError


class BusError(InputError):
    """A port, baud rate or set of servos that cannot be used as configured."""


class PortNotFoundError(BusError):
    """The serial port does not exist or cannot be opened."""


class ServoMismatchError(BusError):
    """Servos are missing, or answer with a model number robot.toml does not expect."""


class CalibrationError(BusError):
    """A calibration file is corrupt or does not fit the robot."""


class TrajectoryMismatchError(BusError):
    """A trajectory does not fit the robots or ports it is played on."""


class PortBusyError(BusError):
    """Another dyadbot process holds the port (its lock names it)."""


class BusFault(DyadbotError):
    """A fault while streaming; the robots were stopped safely before this is raised."""


class BusLost(BusFault):
    """The serial port failed (unplugged adapter, closed pseudo-terminal)."""


class BusProcessDied(BusFault):
    """The bus process ended without its report (its owner then turned torque off)."""
