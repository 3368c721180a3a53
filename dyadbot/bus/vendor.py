"""What a servo family needs beyond its control table: its SDK, packet sizes and error bits.

`dynamixel.VENDOR` and `feetech.VENDOR` are the two instances; `vendor_for(protocol)` picks
one by the `[bus] protocol` of robot.toml.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import ModuleType

from dyadbot.bus.control_table import ControlTable


@dataclass(frozen=True)
class PacketSizes:
    """Byte counts of the packets the streamer sends per tick (for wire-time budgets)."""

    instruction_overhead: int  # bytes of an instruction packet around its parameters
    status_overhead: int  # bytes of a status packet around its parameters
    sync_header: int  # parameters of a sync instruction before the per-servo part

    def sync_write(self, n_servos: int, data_len: int) -> int:
        return self.instruction_overhead + self.sync_header + n_servos * (1 + data_len)

    def sync_read_request(self, n_servos: int) -> int:
        return self.instruction_overhead + self.sync_header + n_servos

    def status(self, data_len: int) -> int:
        return self.status_overhead + data_len

    def read_request(self) -> int:
        return self.instruction_overhead + self.sync_header


@dataclass(frozen=True)
class Vendor:
    protocol: str
    table: ControlTable
    sdk: ModuleType
    make_packet_handler: Callable[[], object]
    packets: PacketSizes
    broadcast_ping: bool  # the SDK has a broadcast ping (one request finds every id)
    health_register: str  # read round-robin to catch overload and other alarms
    error_bits: Mapping[int, str]  # bits of the health register / status error byte
    alert_bit: int  # status-packet error bit that means "read the health register"
    eeprom_lock_register: str | None  # written 0 before and 1 after an EEPROM write
    bus_watchdog: str | None = None  # register of a servo-side communication watchdog, if any

    def describe_alarm(self, error_byte: int, health_value: int | None) -> str | None:
        """A readable alarm, or None. Only the status error byte can raise one (servos flag
        every reply while an alarm stands), so a stray reply of a healthy servo never does;
        the health register only adds which alarm it is."""
        if self.alert_bit:  # Dynamixel: ALERT bit, details in Hardware Error Status
            if not error_byte & self.alert_bit:
                return None
            flags = health_value or 0
        else:  # Feetech: the error byte carries the alarm bits themselves
            flags = error_byte
        names = [name for bit, name in self.error_bits.items() if flags & bit]
        return ", ".join(names) if names else ("hardware alarm" if self.alert_bit else None)


def vendor_for(protocol: str) -> Vendor:
    if protocol == "dynamixel2":
        from dyadbot.bus.dynamixel import VENDOR
    elif protocol == "feetech_sts":
        from dyadbot.bus.feetech import VENDOR
    else:
        from dyadbot.bus.errors import BusError

        raise BusError(f"unknown bus protocol {protocol!r}; use dynamixel2 or feetech_sts")
    return VENDOR
