"""`play_trajectory` on serial buses or Reachy Mini daemons: the one place that picks.

The ports say which: serial port paths go to `dyadbot.bus.play.play_on_buses`, `daemon://`
addresses to `dyadbot.reachy.play.play_on_daemons`; a run mixing the two is refused before
anything is contacted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from dyadbot.bus.errors import BusError
from dyadbot.bus.play import PlayOptions, PlayReport, match_seats, play_on_buses
from dyadbot.robot import RobotDescription
from dyadbot.serial_path import is_daemon_address
from dyadbot.trajectory import Trajectory


def daemon_keys(ports: Mapping[str, str], advice: str = "") -> list[str]:
    """The keys of `ports` whose robots are reached through a Reachy Mini daemon (none: every
    robot is on a serial bus). A run mixing the two kinds is a BusError, `advice` closing its
    message."""
    daemons = [k for k, v in ports.items() if is_daemon_address(v)]
    if daemons and len(daemons) != len(ports):
        raise BusError(f"{', '.join(daemons)} on a Reachy Mini daemon and "
                       f"{', '.join(k for k in ports if k not in daemons)} on a serial port: one run "
                       "drives either daemons or serial buses, not both" + advice)
    return daemons


def play_trajectory(traj: Trajectory, ports: Mapping[str, str],
                    robots: Mapping[str, RobotDescription] | Sequence[RobotDescription] | None = None,
                    options: PlayOptions | None = None) -> PlayReport:
    """Stream `traj` to the robots named in `ports`: robot name (or NAME@SEAT where two robots
    share a name) → serial port path, or a Reachy Mini daemon `daemon://HOST:PORT`
    (`dyadbot.reachy`; all ports of a run are of one kind).

    Raises an InputError subclass (BusError, TrajectoryMismatchError, CalibrationError,
    RobotDescriptionError, PortBusyError) before anything moves when the input is wrong. Faults while running are reported in the returned PlayReport after the robots have been
    stopped."""
    opts = options or PlayOptions()
    units, ports = match_seats(traj, ports, robots)
    if daemon_keys(ports, " (play them as two runs)"):
        from dyadbot.reachy.play import play_on_daemons

        return play_on_daemons(traj, units, ports, opts)
    return play_on_buses(traj, units, ports, opts)
