"""A byte-level servo bus emulator on a pseudo-terminal.

`BusEmulator` opens a pty pair and serves the master side from a background thread; any
program, the vendor SDKs included, opens the slave path exactly as it would /dev/ttyUSB0.
Virtual servos (`emulated_servo.VirtualServo`) answer Dynamixel Protocol 2.0 or Feetech
SCS/STS packets byte for byte, through the servo side of their vendor's framing and its
quirks (`dyadbot.servos`); an unknown protocol is an `UnknownProtocolError`. Servos only
answer when the port's baud rate (read from the pty's termios) matches their own, as on a
real bus.

Options: `wire_timing` delays replies by the time the bytes would take on the wire at the
port's baud rate (plus each servo's Return Delay Time), with the wire shared by requests
and replies. Replies reach the host the way a USB adapter forwards them: in packets of up
to 62 bytes, each when its last byte has arrived (the adapter's latency timer is not modelled). `FaultPlan` drops, corrupts or delays replies at random; `remove_servo`,
`trip` and `vanish` make a servo disappear, raise an overload, or close the whole port.
Every instruction packet that reaches a servo (its id, broadcast, or a sync packet listing
it) feeds its Bus Watchdog (Dynamixel, address 98: see `emulated_servo`).
"""

from __future__ import annotations

import contextlib
import fcntl
import heapq
import os
import random
import select
import struct
import threading
import time
import tty
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from dyadbot.bus.emulated_servo import VirtualServo
from dyadbot.bus.timerslack import request_realtime, tighten_timer_slack
from dyadbot.servos.base import Vendor
from dyadbot.servos.framing import BROADCAST, PING, READ, REBOOT, SYNC_READ, SYNC_WRITE, WRITE
from dyadbot.servos.registry import vendor_for

TCGETS2 = 0x802C542A  # Linux ioctl: termios2 with the actual baud rate
USB_PACKET = 62  # payload bytes an FTDI-style adapter forwards per USB packet
# Timed wake-ups of a thread come 50-100 µs late on a busy machine (more in a VM). The last
# packet of each answer is waited for by polling over this final stretch, so that it leaves
# when its last byte is off the wire: never earlier, and not later either, as hardware would.
SPIN_S = 0.0003


@dataclass
class FaultPlan:
    """Random faults applied to each reply packet, from a seeded generator."""

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    late_rate: float = 0.0
    late_s: float = 0.05
    seed: int = 0


@dataclass
class EmulatorStats:
    instructions: int = 0
    replies: int = 0
    dropped: int = 0
    corrupted: int = 0
    late: int = 0
    ignored_baud: int = 0


def port_baudrate(fd: int) -> int:
    """The baud rate last set on a pty (either side), via termios2."""
    buf = bytearray(44)
    try:
        fcntl.ioctl(fd, TCGETS2, buf)
    except OSError:
        return 0
    return struct.unpack_from("I", buf, 40)[0]  # c_ospeed


class BusEmulator:
    def __init__(self, protocol: str, servos: Iterable[VirtualServo], *, wire_timing: bool = False,
                 faults: FaultPlan | None = None, realtime: bool = False):
        self.vendor: Vendor = vendor_for(protocol)
        self.framing = self.vendor.framing
        self.servos: dict[int, VirtualServo] = {s.id: s for s in servos}
        self.wire_timing = wire_timing
        self.realtime = realtime  # serve at SCHED_FIFO, as hardware answers regardless of host load
        self.faults = faults or FaultPlan()
        self.stats = EmulatorStats()
        self._rng = random.Random(self.faults.seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._buffer = bytearray()
        self._pending: list[tuple[float, int, bytes, bool]] = []  # (send at, seq, bytes, on time)
        self._seq = 0
        self._wire_free = 0.0
        self._running = False
        self._vanish = False
        self._thread: threading.Thread | None = None
        self.vanished_at: float | None = None

    # --- construction helpers ----------------------------------------------------------------
    @classmethod
    def for_robot(cls, robot, *, positions: Mapping[str, float] | None = None, wire_timing: bool = False,
                  faults: FaultPlan | None = None, missing_ids: Iterable[int] = (),
                  model_number: int | None = None, baudrate: int | None = None,
                  realtime: bool = False) -> BusEmulator:
        """An emulator with one virtual servo per joint of a RobotDescription.

        `positions` (radians by joint name, default the rest pose) uses robot.toml's zero
        ticks and directions, i.e. an uncalibrated robot."""
        vendor = vendor_for(robot.bus.protocol)
        missing = set(missing_ids)
        servos = []
        for j in robot.joints:
            if j.id in missing:
                continue
            q = (positions or {}).get(j.name, j.rest)
            servos.append(VirtualServo(
                vendor, j.id, robot.servo.model_number if model_number is None else model_number,
                baudrate=baudrate or robot.bus.baudrate, position=j.to_ticks(q, robot.servo.ticks_per_rev),
                top_speed=robot.servo.no_load_speed))
        return cls(robot.bus.protocol, servos, wire_timing=wire_timing, faults=faults, realtime=realtime)

    def servo(self, servo_id: int) -> VirtualServo:
        return self.servos[servo_id]

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> BusEmulator:
        self._running = True
        self._thread = threading.Thread(target=self._serve, name=f"emulator {self.path}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_fds()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> BusEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- fault injection ----------------------------------------------------------------------
    def remove_servo(self, servo_id: int) -> None:
        """The servo stops answering (cable pulled, power lost)."""
        self.servos[servo_id].online = False

    def trip(self, servo_id: int, bits: int = 0x20) -> None:
        """Raise an alarm on a servo (default: overload); it drops torque."""
        self.servos[servo_id].trip(bits)

    def vanish(self) -> None:
        """Close the pseudo-terminal's master: the whole port disappears (its /dev/pts node
        goes and the player's reads fail with EIO, as for an unplugged USB adapter).

        The slave end stays open until stop(): while any end is open the kernel does not
        give the pty's number to a new pty, so a player that still holds the port's lock and
        tries to reopen the path cannot meet another program's pty under the same name (as
        tests running in parallel processes would otherwise)."""
        self._vanish = True
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # --- serving -------------------------------------------------------------------------------
    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def _close_fds(self) -> None:
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
                setattr(self, name, None)

    def _serve(self) -> None:
        tighten_timer_slack()
        if self.realtime:
            request_realtime(20)
        while self._running:
            if self._vanish:
                if self._master is not None:
                    with contextlib.suppress(OSError):
                        os.close(self._master)
                    self._master = None
                self.vanished_at = time.monotonic()
                return
            now = time.monotonic()
            if self._pending:
                at, _, _, on_time = self._pending[0]
                wait = max(0.0, at - now - (SPIN_S if on_time else 0.0))
            else:
                wait = 0.2
            try:
                readable, _, _ = select.select([self._master, self._wake_r], [], [], wait)
            except (OSError, ValueError):
                return
            if self._wake_r in readable:
                os.read(self._wake_r, 64)
            if self._master in readable:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
                if data:
                    self._buffer.extend(data)
                    self._handle(time.monotonic())
            self._flush_due()

    def _flush_due(self) -> None:
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now:
            data = heapq.heappop(self._pending)[2]
            with contextlib.suppress(OSError):
                os.write(self._master, data)

    def _send(self, at: float, data: bytes, on_time: bool = False) -> None:
        """Queue `data` to reach the host at `at`; `on_time` polls for the moment instead of
        trusting a timed wake-up (for the packet that completes an answer)."""
        self._seq += 1
        heapq.heappush(self._pending, (at, self._seq, data, on_time))

    def _handle(self, arrived: float) -> None:
        baud = port_baudrate(self._master)
        byte_time = 10.0 / baud if baud else 0.0
        for ins in self.framing.parse_instructions(self._buffer):
            self.stats.instructions += 1
            wire_end = max(arrived, self._wire_free) + ins.size * byte_time if self.wire_timing else arrived
            replies = self._execute(ins, baud, arrived)
            t = wire_end
            chunk, chunk_at = b"", t
            chunks: list[tuple[float, bytes]] = []  # as the adapter forwards them
            for servo, packet in replies:
                if self.wire_timing:
                    t += servo.return_delay_s + len(packet) * byte_time
                out = self._fault(t, packet)
                if out is None:
                    continue
                at, packet = out
                if at > t:  # a late reply travels on its own
                    self._send(at, packet)
                    continue
                chunk, chunk_at = chunk + packet, at
                if len(chunk) >= USB_PACKET:
                    chunks.append((chunk_at, chunk))
                    chunk = b""
            if chunk:
                chunks.append((chunk_at, chunk))
            for n, (at, data) in enumerate(chunks, 1):
                self._send(at, data, on_time=self.wire_timing and n == len(chunks))
            self._wire_free = t if self.wire_timing else arrived

    def _fault(self, at: float, packet: bytes) -> tuple[float, bytes] | None:
        """Apply the fault plan to one reply: None (dropped) or (when to send, bytes)."""
        f, rng = self.faults, self._rng
        self.stats.replies += 1
        if f.drop_rate and rng.random() < f.drop_rate:
            self.stats.dropped += 1
            return None
        if f.corrupt_rate and rng.random() < f.corrupt_rate:
            self.stats.corrupted += 1
            data = bytearray(packet)
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            packet = bytes(data)
        if f.late_rate and rng.random() < f.late_rate:
            self.stats.late += 1
            at += f.late_s
        return at, packet

    # --- instructions --------------------------------------------------------------------------
    def _answering(self, servo_id: int, baud: int, now: float) -> VirtualServo | None:
        """The servo an instruction packet reaches (None: absent or at another baud rate);
        the packet feeds its Bus Watchdog."""
        servo = self.servos.get(servo_id)
        if servo is None or not servo.online:
            return None
        if servo.baudrate != baud:
            self.stats.ignored_baud += 1
            return None
        servo.instruction(now)
        return servo

    def _status(self, servo: VirtualServo, error: int = 0, params: bytes = b"") -> tuple[VirtualServo, bytes]:
        return servo, self.framing.status_packet(servo.id, error | servo.error_byte(), params)

    def _execute(self, ins, baud: int, now: float) -> list[tuple[VirtualServo, bytes]]:
        p = ins.params
        out: list[tuple[VirtualServo, bytes]] = []
        if ins.instruction in (SYNC_READ, SYNC_WRITE):
            (addr, length), rest = self.framing.split(p, 2)
            if ins.instruction == SYNC_READ:
                for servo_id in rest:
                    servo = self._answering(servo_id, baud, now)
                    if servo is not None:
                        out.append(self._status(servo, 0, servo.read(addr, length, now)))
            else:
                step = 1 + length
                for k in range(0, len(rest) - step + 1, step):
                    servo = self._answering(rest[k], baud, now)
                    if servo is not None:
                        servo.write(addr, bytes(rest[k + 1: k + step]), now)
            return out
        targets = sorted(self.servos) if ins.servo_id == BROADCAST else [ins.servo_id]
        for servo_id in targets:
            servo = self._answering(servo_id, baud, now)
            if servo is None:
                continue
            reply = self._single(servo, ins.instruction, p, now)
            if reply is not None and (ins.servo_id != BROADCAST or ins.instruction == PING):
                out.append(reply)
        return out

    def _single(self, servo: VirtualServo, instruction: int, p: bytes, now: float):
        quirks = self.vendor.servo
        if instruction == PING:
            return self._status(servo, 0, b"".join(servo.raw(name) for name in quirks.ping_reply))
        if instruction == READ:
            (addr, length), _ = self.framing.split(p, 2)
            return self._status(servo, 0, servo.read(addr, length, now))
        if instruction == WRITE:
            (addr,), data = self.framing.split(p, 1)
            return self._status(servo, servo.write(addr, bytes(data), now))
        if instruction == REBOOT and quirks.reboot:
            servo.reboot(now)
            return self._status(servo)
        return self._status(servo, quirks.instruction_error)
