"""One virtual servo for the emulator: a register table that moves toward its goal.

The servo keeps a 256-byte register image laid out by its family's `ControlTable`. Present
position advances toward the goal at the velocity cap (or the model's top speed) while
torque is on; with torque off it stays, or follows `external` (a hand moving the joint).
Every goal it accepts and every torque change is logged with its time, for the tests.

How it answers beyond its registers (its factory Return Delay Time, EEPROM writes refused
while torque is on, the registers a tripped watchdog locks) is its vendor's `ServoQuirks`.

Servos whose vendor names a `bus_watchdog` register (Dynamixel: address 98, ROBOTIS
e-Manual) model the Bus Watchdog: with torque on and 98 set to 1..127, a servo that
receives no instruction packet (addressed to it, broadcast, or a sync packet listing it)
for 98 × 20 ms stops where it is at that moment, applies Profile Velocity and Profile
Acceleration as 0, reads −1 (0xFF) at 98, and answers every write to a goal register
(Dynamixel: Goal PWM/Current/Velocity 100–107, Goal Position 116–119) with a Data Range
Error, changing nothing, until 98 is written 0 (writing another value there meanwhile is
refused the same way). Its state is worked out when the next packet (or `update`) comes,
for the moment it tripped: what the host sees is the same.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from dyadbot.servos.base import Vendor

WATCHDOG_UNIT_S = 0.02


@dataclass
class ServoLogs:
    goals: list[tuple[float, int]] = field(default_factory=list)  # (time, ticks)
    torque: list[tuple[float, int]] = field(default_factory=list)  # (time, 0/1)
    watchdog: list[float] = field(default_factory=list)  # times the Bus Watchdog tripped


class VirtualServo:
    def __init__(self, vendor: Vendor, servo_id: int, model_number: int, *, baudrate: int = 1_000_000,
                 position: int = 2048, top_speed: float = 6.0, firmware: int = 45):
        self.vendor, self.table, self.id = vendor, vendor.table, int(servo_id)
        self.quirks = quirks = vendor.servo
        self.regs = bytearray(256)
        self.logs = ServoLogs()
        self.present = float(position)
        self.top_speed = top_speed * self.table.ticks_per_rev / (2 * math.pi)  # ticks/s
        self.external: Callable[[float], float] | None = None  # ticks as a function of time
        self.held = False  # a hand or an obstacle holds the joint where it is (torque on or not)
        self.alarm = 0  # health bits (see the vendor's error_bits)
        self.online = True
        self._last = time.monotonic()
        self.last_instruction = self._last  # when an instruction packet last reached it
        self.watchdog_tripped = False
        # the registers every request touches, as (address, end, register); `update` runs on
        # every read and write, so it works on these directly
        t = self.table
        self._torque = t["torque_enable"].address
        self._baud = t["baud_rate"].address
        self._delay = t["return_delay"].address
        self._vcap = self._slot("velocity_cap")
        self._goal = self._slot("goal_position")
        self._present = self._slot("present_position")
        self._health = self._slot(vendor.health_register)
        self._cap_scale = t.velocity_unit * t.ticks_per_rev / (2 * math.pi)  # ticks/s per cap unit
        self._wd = t[vendor.bus_watchdog].address if vendor.bus_watchdog else None
        code = self.table.baud_code(baudrate)
        if code is None:
            raise ValueError(f"{self.table.family} servos have no baud rate {baudrate}")
        self._set("model_number", model_number)
        self._set("firmware", firmware)
        self._set("id", servo_id)
        self._set("baud_rate", code)
        self._set("return_delay", quirks.factory_return_delay)
        self._set("goal_position", position)
        self._set("present_position", position)
        if vendor.eeprom_lock_register:
            self._set(vendor.eeprom_lock_register, 1)  # EEPROM locked

    # --- register image --------------------------------------------------------------------
    def _slot(self, name: str) -> tuple[int, int, object]:
        reg = self.table[name]
        return reg.address, reg.address + reg.size, reg

    def _value(self, slot) -> int:
        a, b, reg = slot
        return reg.decode(int.from_bytes(self.regs[a:b], "little"))

    def _store(self, slot, value: int) -> None:
        a, b, reg = slot
        self.regs[a:b] = reg.encode(value).to_bytes(b - a, "little")

    def _set(self, name: str, value: int) -> None:
        reg = self.table[name]
        self.regs[reg.address: reg.address + reg.size] = bytes(reg.to_bytes(value))

    def get(self, name: str) -> int:
        reg = self.table[name]
        return reg.from_bytes(self.regs[reg.address: reg.address + reg.size])

    def raw(self, name: str) -> bytes:
        """A register's bytes as they stand in the image."""
        reg = self.table[name]
        return bytes(self.regs[reg.address: reg.address + reg.size])

    @property
    def torque(self) -> bool:
        return bool(self.regs[self._torque])

    @property
    def baudrate(self) -> int:
        return self.table.baud_codes.get(self.regs[self._baud], 0)

    @property
    def return_delay_s(self) -> float:
        return self.regs[self._delay] * self.table.return_delay_unit_us * 1e-6

    def error_byte(self) -> int:
        if not self.alarm:
            return 0
        return self.vendor.alert_bit or self.alarm

    # --- motion -----------------------------------------------------------------------------
    def update(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        due = self._watchdog_due()
        if due is not None and due <= now:
            self._advance(max(due, self._last))
            self._trip_watchdog(due)
        self._advance(now)
        self._store(self._present, int(round(self.present)))
        self._store(self._health, self.alarm)

    def instruction(self, now: float) -> None:
        """An instruction packet reached this servo at `now` (it feeds the Bus Watchdog)."""
        self.update(now)
        self.last_instruction = now

    def _watchdog_due(self) -> float | None:
        """When the Bus Watchdog trips if nothing comes (None: it is not running)."""
        if self._wd is None or self.watchdog_tripped or not self.regs[self._torque]:
            return None
        units = self.regs[self._wd]
        if not 1 <= units <= 127:
            return None
        return self.last_instruction + units * WATCHDOG_UNIT_S

    def _trip_watchdog(self, at: float) -> None:
        self.watchdog_tripped = True
        self.regs[self._wd] = 0xFF  # reads −1
        self._store(self._vcap, 0)  # Profile Velocity and Profile Acceleration applied as 0
        self._store(self._slot("acceleration_cap"), 0)
        self.logs.watchdog.append(at)

    def _advance(self, now: float) -> None:
        dt, self._last = max(0.0, now - self._last), now
        if self.watchdog_tripped or self.held:
            pass  # stopped where the watchdog found it (torque stays on), or held there
        elif self.regs[self._torque]:
            cap = self._value(self._vcap) * self._cap_scale
            speed = min(cap, self.top_speed) if cap > 0 else self.top_speed
            err = self._value(self._goal) - self.present
            self.present += max(-speed * dt, min(speed * dt, err))
        if not self.regs[self._torque] and self.external is not None and not self.held:
            self.present = float(self.external(now))

    def reboot(self, now: float) -> None:
        """The Reboot instruction (where the vendor has one): alarms cleared, torque off, the
        Bus Watchdog off."""
        self.alarm = 0
        self.watchdog_tripped = False
        if self._wd is not None:
            self.regs[self._wd] = 0
        self.write(self._torque, b"\x00", now)

    def trip(self, bits: int) -> None:
        """Raise an alarm (e.g. overload): the servo drops torque, as real ones do."""
        self.alarm |= bits
        self._set("torque_enable", 0)
        self.logs.torque.append((time.monotonic(), 0))

    def _refused_after_trip(self, address: int, data: bytes) -> bool:
        end = address + len(data)
        if any(address < b and a < end for a, b in self.quirks.watchdog_goal_ranges):
            return True
        return address <= self._wd < end and data[self._wd - address] != 0

    # --- bus access ---------------------------------------------------------------------------
    def read(self, address: int, length: int, now: float) -> bytes:
        self.update(now)
        return bytes(self.regs[address: address + length])

    def write(self, address: int, data: bytes, now: float) -> int:
        """Apply a write; returns the status error it is answered with (0 = accepted)."""
        self.update(now)
        torque, refused = self._torque, self.quirks.eeprom_torque_error
        if refused is not None and address < torque and self.regs[torque]:
            return refused
        end = address + len(data)
        if self.watchdog_tripped and self._refused_after_trip(address, data):
            return self.quirks.watchdog_error
        self.regs[address:end] = data
        if self.watchdog_tripped and address <= self._wd < end:  # 98 written 0: cleared
            self.watchdog_tripped = False
        if address <= self._goal[0] < end:
            self.logs.goals.append((now, self._value(self._goal)))
        if address <= torque < end:
            if self.alarm:
                self.regs[torque] = 0
            self.logs.torque.append((now, self.regs[torque]))
        return 0
