"""After the bus process died: take its port over and turn torque off on every servo.

The kernel drops a dead process's port lock and closes its port, so the owner (the process
that fed it) can lock and open the port at once. Torque off goes out twice as a broadcast
and is then read back from every servo; the Bus Watchdog is cleared (Dynamixel). This is
what keeps Feetech servos, which have no watchdog, from holding their last goal under
torque when only the bus process is killed. It needs no calibration: ids only.
"""

from __future__ import annotations

import time

from dyadbot.bus import watchdog
from dyadbot.bus.driver import ServoBus
from dyadbot.bus.errors import BusError, BusLost, PortBusyError
from dyadbot.robot import RobotDescription
from dyadbot.servos.registry import vendor_for

LOCK_WAIT_S = 0.3  # the dead process's files close as it exits: its lock may lag its socket


def torque_off_after_crash(robot: RobotDescription, port: str,
                           timeout_ms: float | None = None) -> tuple[list[int], list[int], str | None]:
    """(ids with torque off, ids that did not confirm, why none could be reached or None)."""
    ids = [j.id for j in robot.joints]
    bus = ServoBus(vendor_for(robot.bus.protocol), port, robot.bus.baudrate,
                   timeout_ms=robot.bus.timeout_ms if timeout_ms is None else timeout_ms, retries=1)
    deadline = time.monotonic() + LOCK_WAIT_S
    while True:
        try:
            bus.open()
            break
        except PortBusyError as e:
            if time.monotonic() > deadline:
                return [], ids, str(e)
            time.sleep(0.01)
        except BusError as e:
            return [], ids, str(e)
    off, unanswered = [], []
    try:
        for _ in range(2):
            bus.sync_write("torque_enable", {i: 0 for i in ids})
        for i in ids:
            value, _ = bus.read(i, "torque_enable", attempts=2)
            if value != 0 and bus.write(i, "torque_enable", 0, attempts=3)[0]:  # an ack confirms it
                value = 0
            (off if value == 0 else unanswered).append(i)
        watchdog.clear(bus, ids)
    except BusLost as e:
        return off, [i for i in ids if i not in off], str(e)
    finally:
        bus.close()
    return off, unanswered, None
