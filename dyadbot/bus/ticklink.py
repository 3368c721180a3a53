"""`TickLink`: the control tick's two transactions without the SDKs' per-byte Python.

Every control tick sends one sync write of Goal Position and one sync read of Present
Position. Through the vendor SDKs these cost 0.1–0.3 ms of Python per tick — packets built
as lists, checksums and CRC-16 in Python loops (dynamixel_sdk even rebuilds its CRC table on
every call and allocates a 1 KiB stuffing buffer per packet), one read call per reply — which
at a few hundred ticks per second is a large share of the wire time. `TickLink` sends the
same bytes (the tests compare them with the SDKs', byte for byte), checks every reply as the
SDKs do (header, id, length, error byte range, checksum or CRC-16, byte stuffing), and takes
all replies of one sync read from one buffer. Everything else — pings, single-register reads
and writes, torque on and off, the servo-side caps — still goes through the SDKs.

A sync read fails as a whole (None) when any reply is missing, late, mangled or short, as
the SDKs' GroupSyncRead does; the caller counts it and may retry.
"""

from __future__ import annotations

import errno
import os
import select
import termios
import time
from collections.abc import Sequence

from dyadbot.bus.errors import BusLost
from dyadbot.bus.frames_dynamixel import crc16, stuff, unstuff

SYNC_READ, SYNC_WRITE, BROADCAST = 0x82, 0x83, 0xFE
_LOST = (OSError, ValueError, termios.error)


class _Feetech:
    """SCS/STS framing: FF FF ID LEN INST PARAMS CHK (LEN = INST/ERR + params + CHK)."""

    min_status = 6  # FF FF ID LEN ERR CHK

    @staticmethod
    def instruction(instruction: int, params: bytes) -> bytes:
        body = bytes([BROADCAST, len(params) + 2, instruction]) + params
        return b"\xff\xff" + body + bytes([~sum(body) & 0xFF])

    @staticmethod
    def sync_params(address: int, size: int) -> bytes:
        return bytes([address, size])

    @staticmethod
    def status(buf: bytearray, pos: int, end: int, want_id: int, size: int):
        """One status packet at or after `pos`: (next pos, data, error) for `want_id`,
        (next pos, None, None) for a valid packet of another id (skipped, as the SDK does),
        "more" when it is incomplete, or "corrupt"."""
        while True:
            start = buf.find(b"\xff\xff", pos, end)
            if start < 0:
                return "more"
            pos = start
            if end - pos < 6:
                return "more"
            sid, length, error = buf[pos + 2], buf[pos + 3], buf[pos + 4]
            if sid > 0xFD or length > 250 or error > 0x7F:  # not a packet start: skip a byte
                pos += 1
                continue
            total = length + 4
            if end - pos < total:
                return "more"
            if ~sum(buf[pos + 2: pos + total - 1]) & 0xFF != buf[pos + total - 1]:
                return "corrupt"
            if sid != want_id:
                return pos + total, None, None
            data = bytes(buf[pos + 5: pos + 5 + min(size, length - 2)])
            return pos + total, data, error


class _Dynamixel:
    """Protocol 2.0 framing: FF FF FD 00 ID LEN_L LEN_H INST PARAMS CRC_L CRC_H, byte stuffing."""

    min_status = 11  # header 4, id, length 2, 0x55, error, CRC 2

    @staticmethod
    def instruction(instruction: int, params: bytes) -> bytes:
        body = stuff(bytes([instruction]) + params)
        length = len(body) + 2
        packet = bytes([0xFF, 0xFF, 0xFD, 0x00, BROADCAST, length & 0xFF, length >> 8]) + body
        crc = crc16(packet)
        return packet + bytes([crc & 0xFF, crc >> 8])

    @staticmethod
    def sync_params(address: int, size: int) -> bytes:
        return bytes([address & 0xFF, address >> 8, size & 0xFF, size >> 8])

    @staticmethod
    def status(buf: bytearray, pos: int, end: int, want_id: int, size: int):
        while True:
            start = buf.find(b"\xff\xff\xfd", pos, end)
            if start < 0:
                return "more"
            pos = start
            if end - pos < 11:
                return "more"
            if buf[pos + 3] == 0xFD:  # FF FF FD FD is stuffing, not a header
                pos += 1
                continue
            sid, length = buf[pos + 4], buf[pos + 5] | (buf[pos + 6] << 8)
            if buf[pos + 3] != 0x00 or sid > 0xFC or length > 1024 or buf[pos + 7] != 0x55:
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


class TickLink:
    """Goal-position sync writes and present-position sync reads of a fixed set of servos
    on one `ServoBus`, at the bytes-per-tick cost of the wire and little more."""

    def __init__(self, bus, ids: Sequence[int]):
        self.bus = bus
        self.ids = tuple(int(i) for i in ids)
        self.frames = _Dynamixel if bus.vendor.protocol == "dynamixel2" else _Feetech
        table = bus.table
        self.goal = table["goal_position"]
        self.present = table["present_position"]
        self.read_request = self.frames.instruction(
            SYNC_READ, self.frames.sync_params(self.present.address, self.present.size) + bytes(self.ids))
        self.reply_bytes = len(self.ids) * bus.vendor.packets.status(self.present.size)
        self.errors: dict[int, int] = {}  # status error byte per servo of the last good read

    # --- sending --------------------------------------------------------------------------------
    def goal_packet(self, ticks: Sequence[int]) -> bytes:
        """The sync write of Goal Position: `ticks` in the order of `ids`."""
        encode, size = self.goal.encode, self.goal.size
        params = bytearray(self.frames.sync_params(self.goal.address, size))
        for servo_id, value in zip(self.ids, ticks, strict=True):
            params.append(servo_id)
            params += encode(value).to_bytes(size, "little")
        return self.frames.instruction(SYNC_WRITE, bytes(params))

    def send(self, data: bytes) -> float:
        """Discard stale input (a late reply must never pass as the next answer, as the SDKs'
        clearPort ensures) and write `data` in one go; returns the time it left."""
        fd = self._fd()
        try:
            termios.tcflush(fd, termios.TCIFLUSH)
            done = 0
            while done < len(data):
                try:
                    done += os.write(fd, data[done:])
                except BlockingIOError:
                    select.select([], [fd], [], 0.01)
        except _LOST as e:
            raise self._lost(e) from None
        return time.monotonic()

    # --- receiving ------------------------------------------------------------------------------
    def receive(self, sent_at: float) -> list[int] | None:
        """Present positions in the order of `ids`, from the replies to a read request sent at
        `sent_at`, or None (counted on the bus) when any reply was missing or bad."""
        bus = self.bus
        port = bus.port
        counters = bus.counters
        counters.transactions += 1
        deadline = sent_at + (self.reply_bytes * port.tx_time_per_byte + port.timeout_ms) / 1000.0
        fd = self._fd()
        buf = bytearray()
        frames, size, ids = self.frames, self.present.size, self.ids
        values: list[int] = []
        errors: dict[int, int] = {}
        pos, k = 0, 0
        while k < len(ids):
            out = frames.status(buf, pos, len(buf), ids[k], size) if len(buf) - pos >= frames.min_status else "more"
            if out == "more":
                chunk = self._read(fd, deadline)
                if chunk is None:
                    # only whole packets came: a servo's reply is missing (a timeout, as
                    # the SDKs count it); bytes of a packet left over: a mangled reply
                    if pos == len(buf):
                        counters.timeouts += 1
                    else:
                        counters.corrupt += 1
                    bus.drain()
                    return None
                buf += chunk
                continue
            if out == "corrupt":
                counters.corrupt += 1
                bus.drain()
                return None
            pos, data, error = out
            if data is None:
                continue  # another servo's packet, skipped as the SDKs do
            if len(data) < size:
                counters.corrupt += 1
                bus.drain()
                return None
            values.append(self.present.decode(int.from_bytes(data, "little")))
            errors[ids[k]] = error
            k += 1
        self.errors = errors
        return values

    def _read(self, fd: int, deadline: float) -> bytes | None:
        """What arrives before `deadline` (None when nothing does)."""
        try:
            while True:
                try:
                    data = os.read(fd, 4096)
                    if data:
                        return data
                except BlockingIOError:
                    pass
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                if select.select([fd], [], [], remaining)[0]:
                    try:
                        data = os.read(fd, 4096)
                    except BlockingIOError:
                        continue
                    if not data:  # readable but empty: the other end hung up
                        raise OSError(errno.EIO, "device disconnected")
                    return data
        except _LOST as e:
            raise self._lost(e) from None

    def _fd(self) -> int:
        try:
            return self.bus.port.ser.fileno()
        except _LOST as e:
            raise self._lost(e) from None
        except AttributeError:  # port closed
            raise self._lost(OSError(errno.EBADF, "port closed")) from None

    def _lost(self, e: BaseException) -> BusLost:
        return BusLost(f"lost the serial port {self.bus.path} ({e}); is the USB adapter unplugged?")
