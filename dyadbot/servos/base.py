"""What a servo vendor provides: its table, framing, SDK, packet sizes and quirks, as data.

Each vendor package fills one `Vendor` (`servos.dynamixel.VENDOR`, `servos.feetech.VENDOR`);
`registry.vendor_for(protocol)` picks one by the `[bus] protocol` of robot.toml. Nothing
here names a vendor: where the families differ, a field says how.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType

from dyadbot.servos.control_table import ControlTable
from dyadbot.servos.framing import Framing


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
class ServoQuirks:
    """How the family's servos answer beyond reading and writing registers (what the
    emulator imitates). Error values are the status packet's error byte."""

    factory_return_delay: int  # raw Return Delay Time a servo comes with
    ping_reply: tuple[str, ...] = ()  # registers a ping's status packet carries, in order
    reboot: bool = False  # knows the Reboot instruction (alarms cleared, torque off)
    instruction_error: int = 0  # answer to an instruction it does not know
    eeprom_torque_error: int | None = None  # answer to a write below Torque Enable while torque is on (None: accepted)
    watchdog_goal_ranges: tuple[tuple[int, int], ...] = ()  # [start, end) refused after a Bus Watchdog trip
    watchdog_error: int = 0  # answer to such a refused write


@dataclass(frozen=True)
class Vendor:
    """One servo family: everything the driver, the streamer and the emulator need of it."""

    protocol: str  # robot.toml's [bus] protocol
    table: ControlTable
    framing: Framing
    sdk_module: str  # the vendor SDK's import name, imported when a bus first needs it
    packet_handler_arg: float  # argument of the SDK's PacketHandler (its protocol version)
    packets: PacketSizes
    broadcast_ping: bool  # the SDK has a broadcast ping (one request finds every id)
    health_register: str  # read round-robin to catch overload and other alarms
    error_bits: Mapping[int, str]  # bits of the health register / status error byte
    alert_bit: int  # status-packet error bit that means "read the health register"
    eeprom_lock_register: str | None  # written 0 before and 1 after an EEPROM write
    servo: ServoQuirks
    bus_watchdog: str | None = None  # register of a servo-side communication watchdog, if any

    @property
    def sdk(self) -> ModuleType:
        """The SDK module (PortHandler, GroupSyncWrite/Read, COMM_* codes); loading a robot
        or emulating one needs only the table, so it is imported here, on first use."""
        return importlib.import_module(self.sdk_module)

    def make_packet_handler(self):
        return self.sdk.PacketHandler(self.packet_handler_arg)

    def describe_alarm(self, error_byte: int, health_value: int | None) -> str | None:
        """A readable alarm, or None. Only the status error byte can raise one (servos flag
        every reply while an alarm stands), so a stray reply of a healthy servo never does;
        the health register only adds which alarm it is."""
        if self.alert_bit:  # an ALERT bit, the details in the health register (Dynamixel)
            if not error_byte & self.alert_bit:
                return None
            flags = health_value or 0
        else:  # the error byte carries the alarm bits themselves (Feetech)
            flags = error_byte
        names = [name for bit, name in self.error_bits.items() if flags & bit]
        return ", ".join(names) if names else ("hardware alarm" if self.alert_bit else None)
