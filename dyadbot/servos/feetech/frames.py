"""Feetech SCS/STS framing, both directions: FF FF ID LEN INST PARAMS CHK.

LEN counts instruction (or error) + parameters + checksum; the checksum is the inverted
low byte of the sum of ID, LEN, INST/ERR and the parameters.
"""

from __future__ import annotations

from dyadbot.servos.framing import BROADCAST, Framing, Instruction, StatusFound

HEADER = b"\xff\xff"
MIN_STATUS = 6  # FF FF ID LEN ERR CHK


def checksum(data: bytes | bytearray) -> int:
    return ~sum(data) & 0xFF


# --- host side: what dyadbot sends, and the replies it reads ----------------------------------

def instruction_packet(instruction: int, params: bytes) -> bytes:
    """A broadcast instruction packet (the sync instructions of every control tick)."""
    body = bytes([BROADCAST, len(params) + 2, instruction]) + params
    return HEADER + body + bytes([checksum(body)])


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
        sid, length, error = buf[pos + 2], buf[pos + 3], buf[pos + 4]
        if sid > 0xFD or length > 250 or error > 0x7F:  # not a packet start: skip a byte
            pos += 1
            continue
        total = length + 4
        if end - pos < total:
            return "more"
        if checksum(buf[pos + 2: pos + total - 1]) != buf[pos + total - 1]:
            return "corrupt"
        if sid != want_id:
            return pos + total, None, None
        data = bytes(buf[pos + 5: pos + 5 + min(size, length - 2)])
        return pos + total, data, error


# --- servo side: what the emulator reads, and its answers ------------------------------------

def parse_instructions(buffer: bytearray) -> list[Instruction]:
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


FRAMING = Framing(field_width=1, min_status=MIN_STATUS, instruction_packet=instruction_packet,
                  find_status=find_status, parse_instructions=parse_instructions,
                  status_packet=status_packet)
