"""`RobotStreamer`: the control loop of one robot on one bus.

Lifecycle: `read_start_pose` (two agreeing reads, inside the limits) → `arm` (servo-side
caps, goal = present, torque on, then the servos' own Bus Watchdog where they have one) →
`run(clock, plan)`: every tick take the planned target (a whole `Plan`, or a
`dyadbot.bus.feed.GoalFeed` filled while it runs),
pass it through the `Limiter`, sync-write the goals, sync-read the present positions (with
retries while the tick has time), check one servo's health, check that every joint follows
its command (`tracking.TrackingWatchdog`), and watch for persistent faults. Every way out of
`run` — the plan's end, a stop request, a fault, a lost port, an exception — goes through a
soft stop (ease to rest, or brake and hold) and torque off (and the Bus Watchdog cleared).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from dyadbot.bus import watchdog
from dyadbot.bus.clock import DeadlineClock
from dyadbot.bus.connect import RobotBus
from dyadbot.bus.errors import BusError, BusFault, BusLost
from dyadbot.bus.limiter import Limiter
from dyadbot.bus.present import PresentRead
from dyadbot.bus.profile import min_jerk, min_jerk_duration
from dyadbot.bus.stop import HOLD, REST, StopControl, escalates
from dyadbot.bus.telemetry import TickStats
from dyadbot.bus.ticklink import TickLink
from dyadbot.bus.timerslack import request_realtime, tighten_timer_slack
from dyadbot.bus.tracking import TrackingWatchdog, tracking_limits

FAULT_MIN_READS = 3  # a persistent read fault also needs this many failed ticks in a row
DIAGNOSIS_ATTEMPTS = 5  # reads of a faulted servo's state before its cause is called unknown


@dataclass(frozen=True)
class StreamSettings:
    rate_hz: float = 100.0
    move_fraction: float = 0.5  # startup and ease-to-rest moves use this share of the caps
    min_move_s: float = 0.5  # shortest startup / ease-to-rest move
    fault_after_s: float = 0.15  # no valid read for this long = persistent fault
    health_every: int = 0  # ticks between extra round-robin health reads (0 = none; reply error bytes are always checked)
    servo_cap_margin: float = 1.25  # servo-side velocity/acceleration caps, × robot.toml caps
    settle_s: float = 0.5  # wait at most this long for the rest pose before torque off
    settle_tol: float = 0.03  # rad
    max_step: float | None = None  # rad per tick; default max_velocity / rate
    keep_commands: bool = False  # keep every commanded position in the result (tests)
    sdk_tick: bool = False  # per-tick goal write and position read through the SDKs' group classes (slower)
    skip_missed: bool = True  # a loop that falls behind skips ticks; False runs every tick, late
    realtime: bool = False  # ask for SCHED_FIFO for the control threads (root / CAP_SYS_NICE)
    bus_watchdog_s: float = 0.5  # servo-side Bus Watchdog while streaming (Dynamixel; 0 = off)
    tracking: bool = True  # stop when a joint stays far from its command (`tracking`)
    tracking_persist_s: float = 0.2  # ... for this long

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class Plan:
    """Targets per tick: (N, J) positions and velocities; the trajectory starts at `start`."""

    positions: np.ndarray
    velocities: np.ndarray
    start: int

    @classmethod
    def build(cls, q_start: np.ndarray, startup_s: float, trajectory: np.ndarray, dt: float) -> Plan:
        n0 = max(1, int(math.ceil(startup_s / dt)))
        startup = min_jerk(q_start, trajectory[0], n0 * dt, np.arange(n0) * dt)
        pos = np.vstack([startup, trajectory])
        vel = np.vstack([np.zeros((1, pos.shape[1])), np.diff(pos, axis=0) / dt])
        return cls(pos, vel, n0)

    # what the control loop asks of a plan (`dyadbot.bus.feed.GoalFeed` answers the same)
    @property
    def n_ticks(self) -> int | None:
        """Ticks in the plan (None: not known in advance)."""
        return len(self.positions)

    def ended(self, k: int) -> bool:
        return k >= len(self.positions)

    def target(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Target position and velocity of tick k (asked again for the same k: same answer)."""
        return self.positions[k], self.velocities[k]

    def sent(self, k: int, at: float) -> None:
        """Tick k's goals left at `at` (monotonic seconds)."""


@dataclass
class RobotResult:
    robot: str
    port: str
    ticks: int = 0
    trajectory_start: int = 0
    trajectory_ticks: int = 0
    completed: bool = False
    stop_mode: str | None = None
    stop_reason: str = ""
    fault: str | None = None
    fault_time: float | None = None
    stop_time: float | None = None  # when torque off was sent
    torque_off: list[int] = field(default_factory=list)
    unanswered: list[int] = field(default_factory=list)
    commands: list[list[float]] = field(default_factory=list)
    telemetry: dict = field(default_factory=dict)
    bus: dict = field(default_factory=dict)
    error: BaseException | None = None
    warnings: list[str] = field(default_factory=list)


@dataclass(slots=True)
class _LoopState:
    """What the control loop carries from tick to tick."""

    k: int = 0  # this tick
    ahead: tuple | None = None  # (tick, limiter state before it, command, goals): the next tick's, early
    # the stop in progress: REST or HOLD, the tick it began, its move, when a rest stops settling
    stop_mode: str | None = None
    stop_k0: int = 0
    stop_pos: np.ndarray | None = None
    stop_vel: np.ndarray | None = None
    settle_until: float | None = None
    # the replies: the last good read, failed reads in a row, a fault found, round-robin health
    last_ok: float = 0.0
    failed_in_a_row: int = 0
    faulted: bool = False
    health_k: int = 0


class RobotStreamer:
    def __init__(self, rb: RobotBus, settings: StreamSettings, control: StopControl, name: str | None = None):
        self.rb, self.settings, self.control = rb, settings, control
        self.name = name or rb.robot.name  # its seat key (dyadbot.seats): the robot's name unless two share it
        self.bus, self.jm = rb.bus, rb.joints
        self.ids = list(self.jm.ids)
        self.stats = TickStats(settings.dt)
        self.result = RobotResult(self.name, rb.port)
        self.limiter = Limiter(self.jm.lower, self.jm.upper, self.jm.vmax, self.jm.amax, settings.dt,
                               settings.max_step)
        self.present_ticks: dict[int, int] = {}
        self.last_read: PresentRead | None = None  # the run's last good read (the status shows it)
        self.total_s = 0.0
        self._lost = False
        self._last_cmd: list[float] | None = None
        self._flagged: list[int] = []
        p, t = self.bus.vendor.packets, self.bus.table
        wire_bytes = p.sync_read_request(len(self.ids)) + len(self.ids) * p.status(t["present_position"].size)
        self._read_time = wire_bytes * self.bus.byte_time + 0.001  # a good sync read, with margin
        # the per-tick transactions, without the SDKs' per-byte Python (`ticklink`)
        self.link = None if settings.sdk_tick else TickLink(self.bus, self.ids)
        self._tick_conv = [(float(z), float(d), self.jm.scale) for z, d in zip(self.jm.zero, self.jm.direction, strict=True)]
        self.tracking = (TrackingWatchdog(tracking_limits(rb.robot, self.jm.vmax, settings.dt),
                                          settings.tracking_persist_s) if settings.tracking else None)
        self._off_track: tuple[int, float] | None = None  # (joint, error) the tracking watchdog flagged

    # --- before the run ------------------------------------------------------------------------
    def read_start_pose(self) -> np.ndarray:
        """Present positions (rad) from two agreeing sync reads; refuses a pose outside limits."""
        r = self.bus.read_positions_confirmed(self.ids)
        if r is not None:
            self.present_ticks = r
            q = self.jm.to_radians(r)
            self._check_inside_limits(q)
            return q
        raise BusError(f"could not read the present positions of {self.name} on {self.rb.port} "
                       "reliably; check the cable, or raise [bus] timeout_ms in robot.toml")

    def _check_inside_limits(self, q: np.ndarray) -> None:
        tol = np.maximum(self.jm.vmax * self.settings.dt, 0.02)
        for k, name in enumerate(self.jm.names):
            if q[k] < self.jm.lower[k] - tol[k] or q[k] > self.jm.upper[k] + tol[k]:
                raise BusError(
                    f"{self.name} joint {name!r} is at {q[k]:+.3f} rad, outside its limits "
                    f"[{self.jm.lower[k]:+.3f}, {self.jm.upper[k]:+.3f}]; move it into range by hand "
                    f"(torque is off) or recalibrate with `dyadbot calibrate --robot {self.name}`"
                )

    def check_alarms(self) -> None:
        """Refuse to start on a servo that still reports an alarm (e.g. an earlier overload)."""
        vendor = self.bus.vendor
        for i in self.ids:
            value, error = self.bus.read(i, vendor.health_register, attempts=3)
            alarm = vendor.describe_alarm(error, value)
            if alarm:
                raise BusError(f"{self.jm.joint_label(i)} of {self.name} reports {alarm} from before; "
                               "remove the cause and power-cycle it (Dynamixel: or reboot it), then try again")

    def arm(self) -> None:
        """Servo-side caps as a backstop, goal = present (acknowledged, so nothing can snap to
        an old goal), then torque on, read back on every servo, then the Bus Watchdog."""
        s, t, bus = self.settings, self.bus.table, self.bus
        stale = watchdog.clear_tripped(bus, self.ids)  # a goal write would be refused
        if stale:
            self.result.warnings.append(
                f"{self.jm.labels(stale)} of {self.name}: the Bus Watchdog had stopped them (an earlier "
                "run ended without its stop); cleared, torque went off and on again")
        bus.sync_write("velocity_cap", {i: t.velocity_raw(v * s.servo_cap_margin)
                                        for i, v in zip(self.ids, self.jm.vmax, strict=True)})
        bus.sync_write("acceleration_cap", {
            i: 0 if a * s.servo_cap_margin > t.acceleration_cap_max * t.acceleration_unit
            else t.acceleration_raw(a * s.servo_cap_margin) for i, a in zip(self.ids, self.jm.amax, strict=True)})
        replies = {i: bus.write(i, "goal_position", self.present_ticks[i], attempts=3) for i in self.ids}
        silent = [i for i, (ok, _) in replies.items() if not ok]
        if silent:
            raise BusFault(f"{self.jm.labels(silent)} of {self.name} did not acknowledge the start goal; "
                           "torque was not turned on — check those servos' cables")
        refusals = {i: e & 0x7F for i, (_, e) in replies.items() if e & 0x7F}
        if refusals:
            raise BusFault(f"{self.jm.labels(refusals)} of {self.name} refused the start goal (error number "
                           f"{', '.join(str(e) for e in sorted(set(refusals.values())))} in the reply; a data "
                           "range error (4) means the servo's own position limits exclude its present position, "
                           "or its Bus Watchdog stopped it); torque was not turned on — check those servos' "
                           "limits with the vendor's tool, or power-cycle them")
        for i in self.ids:
            bus.write(i, "torque_enable", 1, attempts=3)
        refused = [i for i in self.ids if bus.read(i, "torque_enable", attempts=3)[0] != 1]
        if refused:
            self.torque_off()
            raise BusFault(f"{self.jm.labels(refused)} of {self.name} did not turn torque on; torque is off "
                           "again — check those servos' power, cables and alarms")
        unarmed = watchdog.arm(bus, self.ids, s.bus_watchdog_s)
        if unarmed:
            self.torque_off()
            raise BusFault(f"{self.jm.labels(unarmed)} of {self.name} did not take the Bus Watchdog setting "
                           "(address 98, firmware v38 or newer); torque is off again — update their firmware "
                           "with Dynamixel Wizard")

    def startup_duration(self, q_start: np.ndarray, first: np.ndarray) -> float:
        return startup_duration(self.jm, self.settings, q_start, first)

    def limiter_clamp(self, q) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.jm.lower, self.jm.upper)

    # --- the loop --------------------------------------------------------------------------------
    def run(self, clock: DeadlineClock, plan: Plan, q_start: np.ndarray) -> RobotResult:
        res = self.result
        res.trajectory_start = plan.start
        n = plan.n_ticks
        res.trajectory_ticks = 0 if n is None else n - plan.start
        self.total_s = 0.0 if n is None else n * clock.dt
        tighten_timer_slack()
        if self.settings.realtime and not request_realtime():
            self.result.warnings.append("no real-time priority granted (needs root or CAP_SYS_NICE)")
        try:
            self._loop(clock, plan, q_start)
        except BusLost as e:
            self._lost = True
            self._fault(str(e))
        except BaseException as e:  # a bug: stop safely, then let the caller re-raise it
            res.error = e
            self._fault(f"internal error in the {self.name} control loop: {e!r}")
            self._emergency_hold()
        finally:
            self._finish()
        return res

    def _loop(self, clock: DeadlineClock, plan: Plan, q_start: np.ndarray) -> None:
        """One tick per period until the stop is done: wait for the tick, aim, command, write
        (goals and read request together), then read the replies and check for faults."""
        self.limiter.reset(q_start)
        st = _LoopState(last_ok=time.monotonic())
        step_ahead = functools.partial(self._step_ahead, plan, st)
        while True:
            self._wait_tick(clock, st)
            early = self._aim(plan, st)
            target, velocity = self._target(plan, st)
            # the early command (and its packet) was made last tick while the replies were on the wire
            if early is not None:
                cmd, goals = early[2], early[3]
            else:
                cmd = self.limiter.step(target, velocity)
                goals = self._goals(cmd)
            if self.settings.keep_commands:
                self.result.commands.append(cmd)
            self.result.ticks += 1

            done = self._stop_done(st)
            # goals and the read request leave together, in one write
            sent_at = self._write_goals(goals, read=not (st.faulted or done))
            if st.stop_mode is None:
                plan.sent(st.k, sent_at)
            if done:
                return
            if not st.faulted:
                self._check_replies(clock, st, step_ahead, sent_at)
            self._last_cmd = cmd
            st.k += 1

    def _wait_tick(self, clock: DeadlineClock, st: _LoopState) -> None:
        """Wait for tick `st.k` (or the one the clock has reached: skipped ticks are missed)."""
        st.k = self.stats.wait_tick(clock, st.k)

    def _aim(self, plan: Plan, st: _LoopState):
        """What this tick aims at: keeps last tick's early command if it still holds (else
        undoes its limiter step), and starts or escalates a stop (requested, a fault, the
        plan's end). Returns the early (tick, state, command, goals), or None."""
        res = self.result
        wanted = self.control.mode if not st.faulted else HOLD
        ahead = st.ahead
        early = ahead if ahead is not None and ahead[0] == st.k and st.stop_mode is None and wanted is None else None
        if ahead is not None and early is None:
            self.limiter.restore(ahead[1])  # the early command is void: undo its step
        st.ahead = None
        if st.stop_mode is None and wanted is None and plan.ended(st.k):
            res.completed = True
            wanted = REST
            res.stop_reason = "end of trajectory"
        if escalates(st.stop_mode, wanted):
            st.stop_mode, st.stop_k0 = wanted, st.k
            res.stop_mode = st.stop_mode
            res.stop_reason = res.stop_reason or self.control.reason or "stop requested"
            st.stop_pos, st.stop_vel = self._stop_plan(st.stop_mode)
            st.settle_until = None
        return early

    @staticmethod
    def _target(plan: Plan, st: _LoopState) -> tuple[np.ndarray, np.ndarray | None]:
        """The plan's target, or the stop move's point (its last one held once it is over)."""
        if st.stop_mode is None:
            return plan.target(st.k)
        if st.k - st.stop_k0 < len(st.stop_pos):
            return st.stop_pos[st.k - st.stop_k0], st.stop_vel[st.k - st.stop_k0]
        return st.stop_pos[-1], None  # the stop move is over: hold its last point

    def _stop_done(self, st: _LoopState) -> bool:
        """The stop is done: its move is over and the limiter at rest, and then a hold at
        once, a rest once settled (or after `settle_s`)."""
        if st.stop_mode is not None and st.k - st.stop_k0 >= len(st.stop_pos) - 1 and self.limiter.at_rest:
            if st.settle_until is None:
                st.settle_until = time.monotonic() + self.settings.settle_s
            return st.stop_mode == HOLD or time.monotonic() >= st.settle_until or self._settled(st.stop_pos[-1])
        return False

    def _step_ahead(self, plan: Plan, st: _LoopState) -> None:
        """While the replies are on the wire: the next tick's command and packet, early."""
        nxt = st.k + 1
        if st.stop_mode is None and self.control.mode is None and not plan.ended(nxt):
            state = self.limiter.state()
            cmd = self.limiter.step(*plan.target(nxt))
            st.ahead = (nxt, state, cmd, self._goals(cmd))

    def _check_replies(self, clock: DeadlineClock, st: _LoopState, step_ahead, sent_at: float) -> None:
        """Read the present positions; a joint off track, a persistent read fault or a
        servo's alarm is a fault."""
        s = self.settings
        if self._read_present(clock, st.k, step_ahead, sent_at):
            st.last_ok, st.failed_in_a_row = time.monotonic(), 0
            if self._off_track is not None:
                st.faulted = True
                self._fault(self._tracking_fault(*self._off_track))
        else:
            st.failed_in_a_row += 1
            # persistent: for fault_after_s and on several ticks (a host that stalled
            # this process, then one unlucky read, is not a bus fault)
            if st.failed_in_a_row >= FAULT_MIN_READS and time.monotonic() - st.last_ok > s.fault_after_s:
                st.faulted = True
                self._fault(self._diagnose())
        # alarms ride on every reply's error byte; a flagged servo is confirmed by a
        # direct read (which also names the alarm); `health_every` adds round-robin reads
        suspects = self._flagged[:1]
        if not suspects and s.health_every and st.k % s.health_every == 0:
            suspects = [self.ids[st.health_k % len(self.ids)]]
            st.health_k += 1
        for sid in suspects if not st.faulted else ():
            alarm = self._check_health(sid)
            if alarm:
                st.faulted = True
                self._fault(alarm)
        self._flagged = []

    def _stop_plan(self, mode: str) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        if mode == HOLD:
            p = np.array([self.limiter.stopping_point()])
            return p, np.zeros_like(p)
        q = np.array(self.limiter.q)
        duration = min_jerk_duration(q, self.jm.rest, self.jm.vmax, self.jm.amax, s.move_fraction, s.min_move_s)
        n = max(2, int(math.ceil(duration / s.dt)) + 1)
        pos = min_jerk(q, self.jm.rest, (n - 1) * s.dt, np.arange(n) * s.dt)
        vel = np.vstack([np.zeros((1, pos.shape[1])), np.diff(pos, axis=0) / s.dt])
        return pos, vel

    def _settled(self, rest: np.ndarray) -> bool:
        if not self.present_ticks:
            return False
        return bool(np.max(np.abs(self.jm.to_radians(self.present_ticks) - rest)) < self.settings.settle_tol)

    def _goals(self, cmd) -> object:
        """What `_write_goals` sends for the command `cmd` (rad): the sync-write packet."""
        if self.link is None:
            return self.jm.to_ticks(cmd)
        # JointMap.to_ticks in Python floats (same operations, same rounding: half to even)
        return self.link.goal_packet([round(z + d * q * sc)
                                      for (z, d, sc), q in zip(self._tick_conv, cmd.tolist(), strict=True)])

    def _write_goals(self, goals, read: bool) -> float:
        """Send the goals; with `read`, the present-position read request leaves with them
        (one write). Returns when they left."""
        if self.link is None:
            # held back when a read follows, so that goals and read request leave together
            self.bus.sync_write("goal_position", goals, hold=read)
            return time.monotonic()
        return self.link.send(goals + self.link.read_request if read else goals)

    def _read_present(self, clock: DeadlineClock, k: int, while_waiting=None, sent_at: float = 0.0) -> bool:
        """Replies to the read request sent with the goals at `sent_at`, read again while
        the tick still has time; updates telemetry. `while_waiting` runs once while the first
        read's replies are on the wire."""
        bus, link, ids = self.bus, self.link, self.ids
        budget_end = clock.deadline(k + 1)
        attempt = 0
        while True:
            if link is None:
                r = bus.sync_read("present_position", ids, while_waiting if attempt == 0 else None)
                errors = bus.last_errors
            else:
                if attempt:
                    sent_at = link.send(link.read_request)
                elif while_waiting is not None:
                    while_waiting()
                values = link.receive(sent_at)
                r = None if values is None else dict(zip(ids, values, strict=True))
                errors = link.errors
            if r is not None:
                now = time.monotonic()
                self.present_ticks = r
                self.last_read = PresentRead(k, now, r)
                if any(errors.values()):
                    self._flagged = [i for i, e in errors.items() if bus.vendor.describe_alarm(e, None)]
                if self._last_cmd is not None:
                    errors = [abs(d * (r[i] - z) / sc - c)
                              for i, (z, d, sc), c in zip(ids, self._tick_conv, self._last_cmd.tolist(), strict=True)]
                    self.stats.errors.append(max(errors))
                    if self.tracking is not None and self._off_track is None:
                        j = self.tracking.check(errors, now)
                        if j is not None:
                            self._off_track = (j, errors[j])
                return True
            attempt += 1
            # retry when a good read would still end before the next tick is due
            if attempt > bus.retries or time.monotonic() + self._read_time > budget_end:
                self.stats.reads_failed += 1
                return False
            self.stats.read_retries += 1
            bus.counters.retries += 1

    def _check_health(self, servo_id: int) -> str | None:
        vendor = self.bus.vendor
        for _ in range(2):  # an alarm must be seen twice in a row (a stray late reply is not one)
            value, error = self.bus.read(servo_id, vendor.health_register, attempts=1)
            if value is None:
                return None
            alarm = vendor.describe_alarm(error, value)
            if not alarm:
                return None
        return (f"{self.jm.joint_label(servo_id)} of {self.name} reports {alarm}; the robots were "
                "stopped — remove the cause (a jam, a heavy load, low supply voltage), then power-cycle the servo")

    def _tracking_fault(self, j: int, error: float) -> str:
        """The tracking watchdog's verdict on joint `j`, with the likely cause read from it."""
        sid = self.ids[j]
        # a diagnosis, not a tick: worth a few tries on a bus that a busy host answers late
        torque, _ = self.bus.read(sid, "torque_enable", attempts=DIAGNOSIS_ATTEMPTS)
        if watchdog.read(self.bus, sid) == watchdog.TRIPPED:
            cause = (f"its Bus Watchdog stopped it: no instruction reached it for "
                     f"{self.settings.bus_watchdog_s:g} s (this machine starved the control loop?)")
        elif torque == 0:
            cause = "its torque is off (turned off by another program on the bus, or its power dipped)"
        elif torque is None:
            cause = ("it did not answer a read of its torque state (its power dipped, or another "
                     "program is using the bus)")
        else:
            cause = "it is held, blocked or overloaded, or another program is moving it"
        return (f"{self.name} joint {self.jm.names[j]!r} (servo {sid}) stayed {error:.2f} rad from its "
                f"commanded position for {self.tracking.persist_s:g} s (limit {self.tracking.limits[j]:.2f} "
                f"rad): {cause}; the robots were stopped")

    def _diagnose(self) -> str:
        """Which servos stopped answering (after reads failed for fault_after_s)."""
        missing = [i for i in self.ids if self.bus.ping(i, attempts=2) is None]
        port = self.rb.port
        if missing and len(missing) < len(self.ids):
            return (f"{self.jm.labels(missing)} of {self.name} stopped answering on {port}; the robots "
                    "were stopped — check that servo's cable and power")
        if missing:
            return (f"no servo of {self.name} answers on {port} any more; the robots were stopped — "
                    "check the bus power and the cable to the USB adapter")
        return (f"present-position reads of {self.name} on {port} kept failing for "
                f"{self.settings.fault_after_s:.2f} s although every servo answers pings; the robots were "
                "stopped — check for a loose connector or electrical noise, or raise [bus] timeout_ms")

    # --- stopping -----------------------------------------------------------------------------------
    def _fault(self, message: str) -> None:
        self.control.robot_fault(self.name, message, self.result)

    def _emergency_hold(self) -> None:
        """After an exception: hold the last goal (no new motion) before torque goes off."""
        if self._last_cmd is not None and not self._lost:
            try:
                self.bus.sync_write("goal_position", self.jm.to_ticks(self._last_cmd))
            except BusLost:
                self._lost = True

    def _finish(self) -> None:
        res = self.result
        if self._lost:
            self._reopen()
        if not self._lost:
            try:
                self.torque_off()
            except BusLost as e:
                self._lost = True
                self._fault(str(e))
            except Exception as e:  # never leave the thread without a verdict
                res.error = res.error or e
                self._fault(f"torque off failed on {self.name}: {e!r}")
        if self._lost:
            res.unanswered = list(self.ids)
            if res.fault and "torque" not in res.fault:
                res.fault += ("; the servos could not be reached to turn torque off — they hold their "
                              "last position: switch their power off")
        window = self.stats.window()
        res.telemetry = window
        res.bus = self.bus.counters.as_dict()

    def _reopen(self) -> None:
        """A vanished port may come back (USB glitch): try for a moment to turn torque off."""
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            self.bus.close(keep_lock=True)
            try:
                self.bus.open()
                self._lost = False
                return
            except BusError:
                time.sleep(0.05)

    def torque_off(self) -> None:
        """Torque off on every servo that answers; records which confirmed and which did not."""
        bus, res = self.bus, self.result
        off = {i: 0 for i in self.ids}
        for _ in range(2):
            bus.sync_write("torque_enable", off)
        res.stop_time = time.monotonic()
        res.torque_off, res.unanswered = [], []
        for i in self.ids:
            value, _ = bus.read(i, "torque_enable", attempts=2)
            if value != 0:  # still on, or no answer: once more, acknowledged (an ack confirms it)
                ok, _ = bus.write(i, "torque_enable", 0, attempts=3)
                value = 0 if ok else None
            (res.torque_off if value == 0 else res.unanswered).append(i)
        watchdog.clear(bus, self.ids)  # torque is off: it is idle; 0 leaves the servos as found


def startup_duration(jm, settings: StreamSettings, q_start, first) -> float:
    """Length of the minimum-jerk move from `q_start` to `first` (both clamped into the limits)."""
    q0 = np.clip(np.asarray(q_start, dtype=float), jm.lower, jm.upper)
    q1 = np.clip(np.asarray(first, dtype=float), jm.lower, jm.upper)
    return min_jerk_duration(q0, q1, jm.vmax, jm.amax, settings.move_fraction, settings.min_move_s)
