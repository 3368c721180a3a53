"""`open_robots`: the live loop's handle on the robots, servo buses or Reachy Mini daemons."""

from __future__ import annotations

from collections.abc import Mapping

from dyadbot.bus.live_play import LiveBuses
from dyadbot.bus.play import PlayOptions
from dyadbot.robot import RobotDescription


def open_robots(robots: list[RobotDescription], ports: Mapping[str, str], play: PlayOptions):
    """The live loop's handle on the robots: `LiveBuses` (servo buses, through the bus
    process) or, when the ports are Reachy Mini daemons, `dyadbot.reachy.live.DaemonRobots`
    (the same interface). One run drives one kind."""
    from dyadbot.bus.errors import BusError
    from dyadbot.reachy.address import is_daemon_address

    daemons = [k for k, v in ports.items() if is_daemon_address(v)]
    if not daemons:
        return LiveBuses(robots, ports, play)
    if len(daemons) != len(ports):
        raise BusError(f"{', '.join(daemons)} on a Reachy Mini daemon and "
                       f"{', '.join(k for k in ports if k not in daemons)} on a serial port: one run "
                       "drives either daemons or serial buses, not both")
    from dyadbot.reachy.live import DaemonRobots

    return DaemonRobots(robots, ports, play)
