"""Dynamixel Protocol 2.0 framing, both directions: CRC-16, byte stuffing, packets.

Written from the protocol specification: header FF FF FD 00, then id, a little-endian 16-bit
length counting instruction (or 0x55 and the error byte) + parameters + CRC, CRC-16/BUYPASS
over the stuffed packet, and "FF FF FD" inside the body stuffed as "FF FF FD FD".
"""

from __future__ import annotations

from dyadbot.servos.framing import BROADCAST, Framing, Instruction, StatusFound

HEADER = b"\xff\xff\xfd"
STATUS = 0x55
MAX_LENGTH = 1024
MIN_STATUS = 11  # header 4, id, length 2, 0x55, error, CRC 2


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


# --- host side: what dyadbot sends, and the replies it reads ----------------------------------

def instruction_packet(instruction: int, params: bytes) -> bytes:
    """A broadcast instruction packet (the sync instructions of every control tick)."""
    body = stuff(bytes([instruction]) + params)
    length = len(body) + 2
    packet = bytes([0xFF, 0xFF, 0xFD, 0x00, BROADCAST, length & 0xFF, length >> 8]) + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


def find_status(buf: bytearray, pos: int, end: int, want_id: int, size: int) -> StatusFound:
    """One status packet at or after `pos` (see `framing.StatusFound`); a valid packet of
    another id is skipped, as the SDK does."""
    while True:
        start = buf.find(HEADER, pos, end)
        if start < 0:
            return "more"
        pos = start
        if end - pos < MIN_STATUS:
            return "more"
        if buf[pos + 3] == 0xFD:  # FF FF FD FD is stuffing, not a header
            pos += 1
            continue
        sid, length = buf[pos + 4], buf[pos + 5] | (buf[pos + 6] << 8)
        if buf[pos + 3] != 0x00 or sid > 0xFC or length > MAX_LENGTH or buf[pos + 7] != STATUS:
            pos += 1
            continue
        total = length + 7
        if end - pos < total:
            return "more"
        crc = buf[pos + total - 2] | (buf[pos + total - 1] << 8)
        if crc16(buf[pos: pos + total - 2]) != crc:
            return "corrupt"
        if sid != want_id:
            return pos + total, None, None
        body = bytes(buf[pos + 7: pos + total - 2])
        if b"\xff\xff\xfd\xfd" in buf[pos: pos + total - 2]:
            body = unstuff(body)
        return pos + total, body[2: 2 + size], body[1]


# --- servo side: what the emulator reads, and its answers ------------------------------------

def parse_instructions(buffer: bytearray) -> list[Instruction]:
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


FRAMING = Framing(field_width=2, min_status=MIN_STATUS, instruction_packet=instruction_packet,
                  find_status=find_status, parse_instructions=parse_instructions,
                  status_packet=status_packet)
