"""`ServoBus`: one serial port speaking one servo protocol through its vendor SDK.

The driver talks ticks and raw register values; radians live in `joints.JointMap`. Every
SDK call goes through `_call`, which turns a failing port (OSError, SerialException) into
`BusLost` and never leaves the SDK's port marked busy. Failed replies are counted, never
raised: one bad packet never kills a control loop. `open` first takes the port's lock
(`portlock`): a port another dyadbot process holds is refused, naming that process.
"""

from __future__ import annotations

import os
import select
import termios
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass

import serial

from dyadbot.bus import portlock
from dyadbot.bus.errors import BusError, BusLost, PortNotFoundError
from dyadbot.bus.port import tuned_port_class, usb_latency_timer_ms
from dyadbot.servos.base import Vendor


@dataclass
class BusCounters:
    """Running totals of one bus; `retries` counts repeated attempts, `failed` gave up."""

    transactions: int = 0
    timeouts: int = 0
    corrupt: int = 0
    retries: int = 0
    failed: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class ServoBus:
    def __init__(self, vendor: Vendor, port: str, baudrate: int, *, timeout_ms: float = 4.0,
                 retries: int = 1):
        self.vendor, self.table, self.path, self.baudrate = vendor, vendor.table, str(port), int(baudrate)
        self.retries = int(retries)
        self.counters = BusCounters()
        self.warnings: list[str] = []
        self.port = tuned_port_class(vendor.sdk.PortHandler)(self.path)
        self.port.timeout_ms = float(timeout_ms)
        self.ph = vendor.make_packet_handler()
        self._sync_reads: dict[tuple[str, tuple[int, ...]], object] = {}
        self._sync_writes: dict[str, object] = {}
        self.last_errors: dict[int, int] = {}  # status error byte per servo of the last sync read
        self._ok = vendor.sdk.COMM_SUCCESS
        self._timeout = vendor.sdk.COMM_RX_TIMEOUT
        self.lock: portlock.PortLock | None = None

    # --- port -----------------------------------------------------------------------------
    def open(self) -> ServoBus:
        if not os.path.exists(self.path):
            raise PortNotFoundError(
                f"serial port {self.path} does not exist; plug in the USB adapter and check the "
                "name (`ls /dev/ttyUSB* /dev/ttyACM*`), or try the emulator: `dyadbot emulate --robot NAME`"
            )
        if self.port.getCFlagBaud(self.baudrate) <= 0:
            raise BusError(f"baud rate {self.baudrate} is not supported by the {self.table.family} SDK; "
                           f"use one of {', '.join(str(b) for b in sorted(self.table.baud_codes.values()))}")
        fresh = self.lock is None  # a reopen (`close(keep_lock=True)`) still holds it
        if fresh:
            self.lock = portlock.PortLock.acquire(self.path)
        try:
            try:
                self.port.setBaudRate(self.baudrate)  # opens the port at this rate (openPort() would use 1 Mbps)
            except (OSError, serial.SerialException) as e:
                hint = ("add your user to the 'dialout' group (then log in again)" if "ermission" in str(e)
                        else "it is not a serial port; give the USB adapter's port, e.g. /dev/ttyUSB0"
                        if "Inappropriate ioctl" in str(e) else "is another program using it?")
                raise PortNotFoundError(f"cannot open serial port {self.path}: {e}; {hint}") from None
            portlock.exclusive(self.port.ser.fileno(), self.path)
        except BaseException:
            if fresh:
                self._release_lock()
            raise
        latency = usb_latency_timer_ms(self.path)
        if latency is not None and latency > 1:
            self.port.timeout_ms = max(self.port.timeout_ms, 2.0 * latency + 2.0)
            self.warnings.append(
                f"{self.path}: USB latency timer is {latency} ms, which slows every reply; set it to 1 "
                f"(echo 1 | sudo tee /sys/bus/usb-serial/devices/{os.path.basename(os.path.realpath(self.path))}/latency_timer)"
            )
        return self

    def close(self, keep_lock: bool = False) -> None:
        try:
            if self.port.is_open:
                portlock.not_exclusive(self.port.ser.fileno())
                self.port.closePort()
        except (OSError, serial.SerialException, termios.error):
            pass
        if not keep_lock:
            self._release_lock()

    def _release_lock(self) -> None:
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def set_baudrate(self, baudrate: int) -> bool:
        """Switch the port's baud rate (for scanning); False when the SDK does not offer it."""
        if self.port.getCFlagBaud(baudrate) <= 0:
            return False
        self._call(self.port.setBaudRate, baudrate)
        self.baudrate = int(baudrate)
        return True

    def __enter__(self) -> ServoBus:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def byte_time(self) -> float:
        """Seconds per byte on the wire (8N1: 10 bits per byte)."""
        return 10.0 / self.baudrate

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except (OSError, serial.SerialException, termios.error) as e:
            raise BusLost(f"lost the serial port {self.path} ({e}); is the USB adapter unplugged?") from None
        except (IndexError, TypeError, ValueError):
            return None  # the SDK choked on a mangled reply: count it as corrupt
        finally:
            self.port.is_using = False

    def drain(self, quiet_s: float | None = None) -> int:
        """After a failed transaction, let the line fall quiet (the other servos of a sync
        read may still be answering) and discard what arrives; returns the bytes dropped."""
        quiet = min(self.port.timeout_ms / 1000.0, 0.0005) if quiet_s is None else quiet_s
        fd, dropped = self.port.ser.fileno(), 0
        try:
            while select.select([fd], [], [], quiet)[0]:
                chunk = os.read(fd, 4096)
                if not chunk:
                    break
                dropped += len(chunk)
        except BlockingIOError:
            pass
        except (OSError, ValueError, termios.error) as e:
            raise BusLost(f"lost the serial port {self.path} ({e}); is the USB adapter unplugged?") from None
        return dropped

    def _count(self, result) -> bool:
        self.counters.transactions += 1
        if result == self._ok:
            return True
        if result == self._timeout:
            self.counters.timeouts += 1
        else:
            self.counters.corrupt += 1
        return False

    def _attempts(self, attempts: int | None) -> int:
        return 1 + self.retries if attempts is None else max(1, attempts)

    # --- single-servo transactions ----------------------------------------------------------
    def ping(self, servo_id: int, attempts: int | None = None) -> int | None:
        """Model number of `servo_id`, or None when it does not answer."""
        for k in range(self._attempts(attempts)):
            if k:
                self.counters.retries += 1
            out = self._call(self.ph.ping, self.port, servo_id)
            if out is not None and self._count(out[1]):
                return int(out[0])
        self.counters.failed += 1
        return None

    def broadcast_ping(self) -> dict[int, int] | None:
        """id → model number for every servo (Dynamixel only; None where unsupported)."""
        if not self.vendor.broadcast_ping:
            return None
        out = self._call(self.ph.broadcastPing, self.port)
        if out is None:
            return {}
        data, result = out
        self._count(result)
        return {int(i): int(v[0]) for i, v in data.items()}

    def read(self, servo_id: int, name: str, attempts: int | None = None) -> tuple[int | None, int]:
        """(value, status error byte) of one register; value is None when no valid reply came."""
        reg = self.table[name]
        for k in range(self._attempts(attempts)):
            if k:
                self.counters.retries += 1
            out = self._call(self.ph.readTxRx, self.port, servo_id, reg.address, reg.size)
            if out is None:
                self.counters.corrupt += 1
                self.drain()
                continue
            data, result, error = out
            if self._count(result):
                if len(data) >= reg.size:
                    return reg.from_bytes(data), int(error)
                self.counters.corrupt += 1
            self.drain()
        self.counters.failed += 1
        return None, 0

    def write(self, servo_id: int, name: str, value: int, attempts: int | None = None) -> tuple[bool, int]:
        """Write one register and wait for the status reply: (acknowledged, error byte)."""
        reg = self.table[name]
        data = reg.to_bytes(value)
        for k in range(self._attempts(attempts)):
            if k:
                self.counters.retries += 1
            out = self._call(self.ph.writeTxRx, self.port, servo_id, reg.address, reg.size, data)
            if out is not None and self._count(out[0]):
                return True, int(out[1])
        self.counters.failed += 1
        return False, 0

    def write_eeprom(self, servo_id: int, name: str, value: int) -> bool:
        """Write an EEPROM register (torque must be off), unlocking it where the family needs."""
        lock = self.vendor.eeprom_lock_register
        if lock:
            self.write(servo_id, lock, 0)
        ok, error = self.write(servo_id, name, value)
        if lock:
            self.write(servo_id, lock, 1)
        return ok and not (error & 0x7F)

    # --- group transactions ------------------------------------------------------------------
    def sync_write(self, name: str, values: Mapping[int, int], *, hold: bool = False) -> bool:
        """One broadcast packet setting `name` on every servo in `values` (no replies).

        `hold` keeps the packet back until the next transaction (or `flush`), so that both
        leave in one write."""
        reg = self.table[name]
        group = self._sync_writes.get(name)
        if group is None:
            group = self.vendor.sdk.GroupSyncWrite(self.port, self.ph, reg.address, reg.size)
            self._sync_writes[name] = group
        group.clearParam()
        for servo_id, value in values.items():
            group.addParam(int(servo_id), reg.to_bytes(value))
        if hold:
            self.port.hold_next_write()
        result = self._call(group.txPacket)
        return result == self._ok

    def flush(self) -> None:
        """Send a packet kept back by `sync_write(..., hold=True)`."""
        self._call(self.port.flush_held)

    def sync_read(self, name: str, ids: Iterable[int], while_waiting=None) -> dict[int, int] | None:
        """One sync-read of `name` from every id: id → value, or None if any reply failed.

        `while_waiting()`, if given, runs after the request is sent and before the replies
        are read (they queue up meanwhile), so the caller's work overlaps the wire time."""
        reg = self.table[name]
        key = (name, tuple(int(i) for i in ids))
        group = self._sync_reads.get(key)
        if group is None:
            group = _error_keeping(self.vendor.sdk.GroupSyncRead)(self.port, self.ph, reg.address, reg.size)
            for servo_id in key[1]:
                group.addParam(servo_id)
            self._sync_reads[key] = group
        result = self._call(group.txPacket)
        if result == self._ok:
            if while_waiting is not None:
                while_waiting()
            result = self._call(group.rxPacket)
        if result is None:
            self.counters.transactions += 1
            self.counters.corrupt += 1
            self.drain()
            return None
        if not self._count(result):
            self.drain()
            return None
        out: dict[int, int] = {}
        for servo_id in key[1]:
            data = group.data_dict.get(servo_id) or []
            if len(data) < reg.size:
                self.counters.corrupt += 1
                return None
            out[servo_id] = reg.from_bytes(data)
        self.last_errors = dict(group.errors)
        return out

    def read_positions_confirmed(self, ids: Iterable[int], tolerance: int = 3,
                                 attempts: int = 8) -> dict[int, int] | None:
        """Present positions from two sync reads in a row that agree within `tolerance` ticks
        (one stray or stale reply can never pass as a pose), or None."""
        ids = list(ids)
        previous = None
        for _ in range(attempts):
            r = self.sync_read("present_position", ids)
            if r is None:
                continue
            if previous is not None and all(abs(r[i] - previous[i]) <= tolerance for i in ids):
                return r
            previous = r
        return None


_GROUPS: dict[type, type] = {}


def _error_keeping(base: type) -> type:
    """The SDK's GroupSyncRead, keeping each reply's status error byte (the SDK drops it).

    Servos flag an alarm (overload, overheating, ...) in the error byte of every reply, so
    the per-tick position read doubles as a health check at no extra wire time."""
    if base not in _GROUPS:
        class ErrorKeepingSyncRead(base):  # type: ignore[misc, valid-type]
            def rxPacket(self):  # noqa: N802 - SDK API
                self.errors = {}
                self.last_result = False
                result = None
                for servo_id in self.data_dict:
                    self.data_dict[servo_id], result, error = self.ph.readRx(self.port, servo_id, self.data_length)
                    if result != 0:  # COMM_SUCCESS is 0 in both SDKs
                        return result
                    self.errors[servo_id] = error
                self.last_result = True
                return result

        _GROUPS[base] = ErrorKeepingSyncRead
    return _GROUPS[base]
