"""Dynamixel Protocol 2.0 framing for the emulator: CRC-16, byte stuffing, packet parsing.

Written from the protocol specification (header FF FF FD 00, little-endian 16-bit length
counting instruction + parameters + CRC, CRC-16/BUYPASS over the stuffed packet, and
"FF FF FD" inside the body stuffed as "FF FF FD FD").
"""

from __future__ import annotations

from dataclasses import dataclass

HEADER = b"\xff\xff\xfd"
STATUS = 0x55
MAX_LENGTH = 1024


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray) -> int:
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an extra FD after every FF FF FD inside the body (instruction onwards)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        b = body[i]
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF \
                and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed FD
        i += 1
    return bytes(out)


@dataclass(frozen=True)
class Instruction:
    servo_id: int
    instruction: int
    params: bytes
    size: int  # bytes on the wire


def parse(buffer: bytearray) -> list[Instruction]:
    """Take every complete, valid packet off the front of `buffer` (garbage is dropped)."""
    found: list[Instruction] = []
    while True:
        start = buffer.find(HEADER)
        if start < 0:
            del buffer[: max(0, len(buffer) - 2)]  # keep a possible partial header
            return found
        if start:
            del buffer[:start]
        if len(buffer) < 7:
            return found
        length = buffer[5] | (buffer[6] << 8)
        if buffer[3] != 0x00 or not 3 <= length <= MAX_LENGTH:
            del buffer[0]
            continue
        total = 7 + length
        if len(buffer) < total:
            return found
        packet = bytes(buffer[:total])
        if crc16(packet[:-2]) != (packet[-2] | (packet[-1] << 8)):
            del buffer[0]
            continue
        del buffer[:total]
        body = unstuff(packet[7:-2])
        found.append(Instruction(packet[4], body[0], body[1:], total))


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    body = stuff(bytes([STATUS, error & 0xFF]) + bytes(params))
    length = len(body) + 2
    head = HEADER + bytes([0x00, servo_id, length & 0xFF, length >> 8])
    packet = head + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])
