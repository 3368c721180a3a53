"""The robots' present (measured) positions, as watchers see them.

Every control tick the streamer sync-reads Present Position for its tracking watchdog
(`dyadbot.bus.streamer`); the last good read is kept as one `PresentRead` and the bus
process's status messages carry it to the owner (`dyadbot.bus.server`), converted to
radians, with how old it was when the status was sent. Nothing is read for this: it is
what the control loop read anyway. A tick whose read failed leaves the last good read in
place, so its age grows; a watcher draws nothing for a read that is too old
(`PresentPositions.fresh`) instead of repeating it. Robots driven through a Reachy Mini
daemon report what the daemon pushes (`dyadbot.reachy.live`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class PresentRead(NamedTuple):
    """One good present-position read of a control tick, as the control thread keeps it.

    A tuple assigned in one go, so that another thread never pairs the ticks of one read
    with the time of another; a NamedTuple because one is made every tick (cheaper than a
    dataclass)."""

    tick: int  # the control tick whose read it was
    at: float  # time.monotonic() when its replies were in
    ticks: dict[int, int]  # servo id → Present Position (ticks)


@dataclass(frozen=True)
class PresentPositions:
    """A robot's present positions as last measured, for watchers (the live page)."""

    q: np.ndarray  # rad, robot.toml joint order
    age_s: float  # how long before the report they were read (grows while reads fail)

    def fresh(self, max_age_s: float) -> bool:
        """Whether they were read at most `max_age_s` before the report."""
        return self.age_s <= max_age_s


def status_fields(read: PresentRead | None, to_radians, now: float) -> dict:
    """The status message's fields for the last good read (`present` None: nothing was
    read yet in this run), `to_radians` being the robot's `JointMap.to_radians`."""
    if read is None:
        return {"present": None, "present_age_s": None}
    return {"present": to_radians(read.ticks).tolist(), "present_age_s": max(0.0, now - read.at)}


def from_status(status: dict) -> PresentPositions | None:
    """The present positions in one robot's status message (None: nothing read yet)."""
    q = status.get("present")
    if q is None:
        return None
    return PresentPositions(np.asarray(q, dtype=float), float(status["present_age_s"]))
