"""`open_robots`: the live loop's handle on the robots, servo buses or Reachy Mini daemons."""

from __future__ import annotations

from collections.abc import Mapping

from dyadbot.bus.live_play import LiveBuses
from dyadbot.bus.play import PlayOptions
from dyadbot.drive import daemon_keys
from dyadbot.robot import RobotDescription


def open_robots(robots: list[RobotDescription], ports: Mapping[str, str], play: PlayOptions):
    """The live loop's handle on the robots: `LiveBuses` (servo buses, through the bus
    process) or, when the ports are Reachy Mini daemons, `dyadbot.reachy.live.DaemonRobots`
    (the same interface). One run drives one kind (`daemon_keys` refuses a mix)."""
    if not daemon_keys(ports):
        return LiveBuses(robots, ports, play)
    from dyadbot.reachy.live import DaemonRobots

    return DaemonRobots(robots, ports, play)
