"""Feetech SCS/STS framing for the emulator: FF FF ID LEN INST PARAMS CHK.

LEN counts instruction (or error) + parameters + checksum; the checksum is the inverted
low byte of the sum of ID, LEN, INST/ERR and the parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff"


def checksum(data: bytes | bytearray) -> int:
    return ~sum(data) & 0xFF


@dataclass(frozen=True)
class Instruction:
    servo_id: int
    instruction: int
    params: bytes
    size: int


def parse(buffer: bytearray) -> list[Instruction]:
    """Take every complete, valid packet off the front of `buffer` (garbage is dropped)."""
    found: list[Instruction] = []
    while True:
        start = buffer.find(HEADER)
        if start < 0:
            del buffer[: max(0, len(buffer) - 1)]
            return found
        if start:
            del buffer[:start]
        if len(buffer) < 4:
            return found
        servo_id, length = buffer[2], buffer[3]
        if servo_id == 0xFF or length < 2:
            del buffer[0]
            continue
        total = 4 + length
        if len(buffer) < total:
            return found
        packet = bytes(buffer[:total])
        if checksum(packet[2:-1]) != packet[-1]:
            del buffer[0]
            continue
        del buffer[:total]
        found.append(Instruction(servo_id, packet[4], packet[5:-1], total))


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, error & 0xFF]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])
