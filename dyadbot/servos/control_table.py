"""Control tables as plain data: register addresses, sizes and value encodings.

Each vendor package (`servos.dynamixel`, `servos.feetech`) fills one `ControlTable` in its
`table` module; the drivers and the emulator both read their addresses from it, so the two
can never disagree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

UNSIGNED = "unsigned"
TWOS_COMPLEMENT = "twos_complement"
SIGN_MAGNITUDE = "sign_magnitude"  # Feetech: bit 15 is the sign, bits 0..14 the magnitude


@dataclass(frozen=True)
class Register:
    address: int
    size: int  # bytes: 1, 2 or 4
    encoding: str = UNSIGNED
    eeprom: bool = False

    def encode(self, value: int) -> int:
        """Signed host value → raw unsigned register value."""
        bits = 8 * self.size
        if self.encoding == SIGN_MAGNITUDE:
            mag = min(abs(int(value)), (1 << (bits - 1)) - 1)
            return mag | (1 << (bits - 1)) if value < 0 else mag
        if self.encoding == TWOS_COMPLEMENT:
            return int(value) & ((1 << bits) - 1)
        if value < 0:
            raise ValueError(f"register at {self.address} is unsigned, got {value}")
        return int(value) & ((1 << bits) - 1)

    def decode(self, raw: int) -> int:
        """Raw unsigned register value → signed host value."""
        bits = 8 * self.size
        raw &= (1 << bits) - 1
        if self.encoding == SIGN_MAGNITUDE and raw & (1 << (bits - 1)):
            return -(raw & ((1 << (bits - 1)) - 1))
        if self.encoding == TWOS_COMPLEMENT and raw & (1 << (bits - 1)):
            return raw - (1 << bits)
        return raw

    def to_bytes(self, value: int) -> list[int]:
        """Little-endian bytes of a host value, ready for the SDK's sync write."""
        return list(self.encode(value).to_bytes(self.size, "little"))

    def from_bytes(self, data) -> int:
        if len(data) < self.size:
            raise ValueError(f"expected {self.size} bytes, got {len(data)}")
        return self.decode(int.from_bytes(bytes(data[: self.size]), "little"))


@dataclass(frozen=True)
class ControlTable:
    """One servo family's registers plus the unit conversions the drivers need."""

    family: str
    protocol: str
    registers: Mapping[str, Register]
    baud_codes: Mapping[int, int]  # register code → baud rate
    models: Mapping[int, str]  # model number → model name
    velocity_unit: float  # rad/s per raw unit of the velocity-cap register
    acceleration_unit: float  # rad/s² per raw unit of the acceleration-cap register
    velocity_cap_max: int
    acceleration_cap_max: int
    return_delay_unit_us: float = 2.0
    ticks_per_rev: int = 4096
    position_range: tuple[int, int] = (0, 4095)
    extra: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "registers", MappingProxyType(dict(self.registers)))
        object.__setattr__(self, "baud_codes", MappingProxyType(dict(self.baud_codes)))
        object.__setattr__(self, "models", MappingProxyType(dict(self.models)))

    def __getitem__(self, name: str) -> Register:
        return self.registers[name]

    def baud_code(self, baudrate: int) -> int | None:
        for code, baud in self.baud_codes.items():
            if baud == baudrate:
                return code
        return None

    def model_name(self, number: int) -> str:
        return self.models.get(number, f"unknown model {number}")

    def velocity_raw(self, rad_per_s: float) -> int:
        """rad/s → velocity-cap register value (at least 1: 0 means 'no cap' on both families)."""
        return max(1, min(self.velocity_cap_max, math.ceil(rad_per_s / self.velocity_unit)))

    def acceleration_raw(self, rad_per_s2: float) -> int:
        return max(1, min(self.acceleration_cap_max, math.ceil(rad_per_s2 / self.acceleration_unit)))
