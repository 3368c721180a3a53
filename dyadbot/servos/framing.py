"""What a vendor's wire format provides, and the instruction codes both families share.

A `Framing` is one protocol's packets in both directions. The host side builds broadcast
instruction packets and finds status packets in what came back (`ticklink.TickLink`; the
SDKs do the rest); the servo side parses instruction packets and builds status packets (the
emulator). The address and length fields of READ, WRITE and the sync instructions are
`field_width` bytes each, little-endian.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

# Instruction codes: Dynamixel Protocol 2.0 and Feetech SCS/STS share them.
PING, READ, WRITE, REBOOT, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x08, 0x82, 0x83
BROADCAST = 0xFE

# find_status's answer: (next position, data, error) for the servo asked for, (next position,
# None, None) for a valid packet of another servo, "more" when incomplete, or "corrupt".
StatusFound = tuple[int, bytes | None, int | None] | str


@dataclass(frozen=True)
class Instruction:
    """One instruction packet as a servo receives it."""

    servo_id: int
    instruction: int
    params: bytes
    size: int  # bytes on the wire


@dataclass(frozen=True)
class Framing:
    """One protocol's packets: four functions and two sizes."""

    field_width: int  # bytes of an address or length field
    min_status: int  # bytes of the shortest status packet
    # host side
    instruction_packet: Callable[[int, bytes], bytes]  # (instruction, params) → broadcast packet
    find_status: Callable[[bytearray, int, int, int, int], StatusFound]  # (buf, pos, end, id, size)
    # servo side
    parse_instructions: Callable[[bytearray], list[Instruction]]  # takes whole packets off the front
    status_packet: Callable[..., bytes]  # (servo id, error, params=b"") → status packet

    def fields(self, *values: int) -> bytes:
        """Address and length fields of an instruction, `field_width` bytes each."""
        return b"".join(v.to_bytes(self.field_width, "little") for v in values)

    def split(self, params: bytes, count: int) -> tuple[list[int], bytes]:
        """The first `count` fields of an instruction's parameters, and what follows them."""
        w = self.field_width
        if len(params) < count * w:
            raise IndexError(f"{len(params)} parameter bytes, {count} fields of {w} expected")
        values = [int.from_bytes(params[k * w: (k + 1) * w], "little") for k in range(count)]
        return values, params[count * w:]
