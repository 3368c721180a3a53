"""The servo-side Bus Watchdog (Dynamixel X, control-table address 98): servos that stop on their own.

While torque is on, a servo whose watchdog is set (1..127, × 20 ms) stops when no instruction
packet has reached it for that long: it holds where it is, Profile Velocity and Profile
Acceleration are applied as 0, register 98 reads −1, and every write to a goal register is
refused with a Data Range Error until 98 is written 0 (ROBOTIS e-Manual, "Bus Watchdog").
The streamer arms it right after torque on and clears it after torque off on a normal stop,
so that a killed bus process can never leave the servos driving. A servo found tripped from
an earlier run is first turned off, then cleared (cleared with torque on, it would rush to
its old goal). Feetech STS has no such register: every function here does nothing there.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

UNIT_S = 0.02  # seconds per unit of register 98
TRIPPED = -1  # register 98 after a trip


def supported(bus) -> bool:
    return bus.vendor.bus_watchdog is not None


def units(seconds: float) -> int:
    """Register value for a timeout of `seconds` (1..127 units of 20 ms)."""
    return max(1, min(127, math.ceil(seconds / UNIT_S - 1e-9)))


def arm(bus, ids: Iterable[int], seconds: float) -> list[int]:
    """Set the watchdog on every servo (acknowledged); returns the ids that did not take it."""
    if not supported(bus) or not seconds:
        return []
    value = units(seconds)
    failed = []
    for i in ids:
        ok, error = bus.write(i, bus.vendor.bus_watchdog, value, attempts=3)
        if not ok or error & 0x7F:
            failed.append(i)
    return failed


def clear(bus, ids: Iterable[int]) -> None:
    """Switch the watchdog off (clearing a trip) on every servo: one broadcast, sent twice."""
    if supported(bus):
        values = {int(i): 0 for i in ids}
        for _ in range(2):
            bus.sync_write(bus.vendor.bus_watchdog, values)


def read(bus, servo_id: int) -> int | None:
    """Register 98 of one servo (−1: tripped), or None (no answer, or no such register)."""
    if not supported(bus):
        return None
    value, _ = bus.read(servo_id, bus.vendor.bus_watchdog, attempts=2)
    return value


def clear_tripped(bus, ids: Iterable[int]) -> list[int]:
    """Before arming: servos whose watchdog tripped in an earlier run get torque off, then 0
    in register 98 (so that they accept goals again). Returns their ids."""
    if not supported(bus):
        return []
    tripped = [i for i in ids if read(bus, i) == TRIPPED]
    for i in tripped:
        bus.write(i, "torque_enable", 0, attempts=3)
        bus.write(i, bus.vendor.bus_watchdog, 0, attempts=3)
    return tripped
