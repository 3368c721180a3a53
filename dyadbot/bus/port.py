"""The SDKs' PortHandler, tuned for a control loop.

Both SDKs ship the same PortHandler design: a non-blocking pyserial port polled in a busy
loop, a wall-clock timer, and a reply timeout that assumes the 16 ms FTDI latency timer.
The subclass made here keeps the SDK's packet code untouched and changes only the waiting:

- reads and writes the port's file descriptor directly (pyserial still opens and configures
  it) and waits for reply bytes in `select`: no busy loop, the GIL is free for the other bus;
- times with the monotonic clock;
- reply timeout = wire time of the expected reply + `timeout_ms` (configurable);
- `clearPort` empties the input buffer on both SDKs (scservo_sdk's version only flushes
  output, so a late reply could otherwise be taken for the answer to the next request).
"""

from __future__ import annotations

import errno
import os
import select
import time
from pathlib import Path

_CACHE: dict[type, type] = {}


def _read_now(fd: int, length: int) -> bytes:
    """What is waiting on a non-blocking fd, up to `length` bytes (b"" when nothing is)."""
    try:
        return os.read(fd, length)
    except BlockingIOError:
        return b""


def tuned_port_class(base: type) -> type:
    """A subclass of an SDK `PortHandler` class with the waiting behaviour described above."""
    if base in _CACHE:
        return _CACHE[base]

    class TunedPort(base):  # type: ignore[misc, valid-type]
        timeout_ms: float = 4.0

        def getCurrentTime(self) -> float:  # noqa: N802 - SDK API
            return time.monotonic() * 1000.0

        def setPacketTimeout(self, packet_length) -> None:  # noqa: N802 - SDK API
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + self.timeout_ms

        def clearPort(self) -> None:  # noqa: N802 - SDK API
            self.ser.reset_input_buffer()

        def readPort(self, length):  # noqa: N802 - SDK API
            if length <= 0:  # the SDK asks for a negative count after some mangled headers
                return b""
            fd = self.ser.fileno()
            data = _read_now(fd, length)
            if data:
                return data
            remaining = self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)
            if remaining > 0 and select.select([fd], [], [], remaining / 1000.0)[0]:
                data = _read_now(fd, length)
                if not data:  # readable but empty: the other end hung up
                    raise OSError(errno.EIO, "device disconnected")
            return data

        held: bytes = b""  # a packet kept back by `hold_next_write`
        holding: bool = False

        def hold_next_write(self) -> None:
            """Keep the next packet back and send it with the one after: a goal write and the
            read request that follows it then leave in one write (one USB transfer)."""
            self.holding = True

        def writePort(self, packet):  # noqa: N802 - SDK API
            if self.holding:
                self.holding = False
                self.held = bytes(packet)
                return len(packet)
            data, self.held = self.held + bytes(packet), b""
            self._write_all(data)
            return len(packet)

        def flush_held(self) -> None:
            self.holding = False
            if self.held:
                data, self.held = self.held, b""
                self._write_all(data)

        def _write_all(self, data: bytes) -> None:
            fd, done = self.ser.fileno(), 0
            while done < len(data):
                try:
                    done += os.write(fd, data[done:])
                except BlockingIOError:
                    select.select([], [fd], [], 0.01)

    TunedPort.__name__ = f"Tuned{base.__name__}"
    _CACHE[base] = TunedPort
    return TunedPort


def usb_latency_timer_ms(port_path: str) -> int | None:
    """The Linux USB-serial latency timer of a /dev/ttyUSBn port, or None when unknown."""
    try:
        name = Path(os.path.realpath(port_path)).name
        text = Path(f"/sys/bus/usb-serial/devices/{name}/latency_timer").read_text()
        return int(text.strip())
    except (OSError, ValueError):
        return None
