"""Robots where they are reached: on serial servo buses (`dyadbot.bus`) or through Reachy Mini
daemons (`dyadbot.reachy`), one kind per run.

`play_trajectory` plays a Trajectory on either kind, with the same `PlayOptions` and
`PlayReport`; `daemon_keys` tells a run's daemons from its serial ports and refuses a mix
(the live loop asks it too). This package sits above both, so the bus never imports the
Reachy driver.

Public API:
    play_trajectory(traj, ports, robots=None, options=None) -> PlayReport
    daemon_keys(ports) -> the seat keys on daemons ([] for serial buses)
    PlayOptions, PlayReport  (dyadbot.bus.play)
"""

from dyadbot.bus.play import PlayOptions, PlayReport
from dyadbot.drive.play import daemon_keys, play_trajectory

__all__ = ["PlayOptions", "PlayReport", "daemon_keys", "play_trajectory"]
