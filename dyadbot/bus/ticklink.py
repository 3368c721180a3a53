"""`TickLink`: the control tick's two transactions without the SDKs' per-byte Python.

Every control tick sends one sync write of Goal Position and one sync read of Present
Position. Through the vendor SDKs these cost 0.1–0.3 ms of Python per tick — packets built
as lists, checksums and CRC-16 in Python loops (dynamixel_sdk even rebuilds its CRC table on
every call and allocates a 1 KiB stuffing buffer per packet), one read call per reply — which
at a few hundred ticks per second is a large share of the wire time. `TickLink` sends the
same bytes (the tests compare them with the SDKs', byte for byte), checks every reply as the
SDKs do (header, id, length, error byte range, checksum or CRC-16, byte stuffing), and takes
all replies of one sync read from one buffer. The packets are the vendor's host-side framing
(`dyadbot.servos.<vendor>.frames`). Everything else — pings, single-register reads and writes,
torque on and off, the servo-side caps — still goes through the SDKs.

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
from dyadbot.servos.framing import SYNC_READ, SYNC_WRITE

_LOST = (OSError, ValueError, termios.error)


class TickLink:
    """Goal-position sync writes and present-position sync reads of a fixed set of servos
    on one `ServoBus`, at the bytes-per-tick cost of the wire and little more."""

    def __init__(self, bus, ids: Sequence[int]):
        self.bus = bus
        self.ids = tuple(int(i) for i in ids)
        self.framing = framing = bus.vendor.framing
        table = bus.table
        self.goal = table["goal_position"]
        self.present = table["present_position"]
        self.read_request = framing.instruction_packet(
            SYNC_READ, framing.fields(self.present.address, self.present.size) + bytes(self.ids))
        self.reply_bytes = len(self.ids) * bus.vendor.packets.status(self.present.size)
        self._goal_fields = framing.fields(self.goal.address, self.goal.size)
        self.errors: dict[int, int] = {}  # status error byte per servo of the last good read

    # --- sending --------------------------------------------------------------------------------
    def goal_packet(self, ticks: Sequence[int]) -> bytes:
        """The sync write of Goal Position: `ticks` in the order of `ids`."""
        encode, size = self.goal.encode, self.goal.size
        params = bytearray(self._goal_fields)
        for servo_id, value in zip(self.ids, ticks, strict=True):
            params.append(servo_id)
            params += encode(value).to_bytes(size, "little")
        return self.framing.instruction_packet(SYNC_WRITE, bytes(params))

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
        find, min_status = self.framing.find_status, self.framing.min_status
        size, ids = self.present.size, self.ids
        values: list[int] = []
        errors: dict[int, int] = {}
        pos, k = 0, 0
        while k < len(ids):
            out = find(buf, pos, len(buf), ids[k], size) if len(buf) - pos >= min_status else "more"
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
