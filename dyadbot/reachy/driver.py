"""`DaemonRobot`: one Reachy Mini driven through its daemon, on the servo buses' rules.

Lifecycle, so that bad input never moves anything: `open` (the daemon answers and runs,
the robot's present pose is read, the SDK stream opens) → `arm` (no move of the daemon's
own running, its automatic body yaw, wobbling and head tracking off, motors on: the daemon
then holds the present pose, nothing snaps) → `start_move` (the daemon's own minimum-jerk
move to the first frame, as long as dyadbot's caps at `move_fraction` ask: the robot may
start outside dyadbot's limits, asleep with its antennas folded, and only a move planned
from where it really is can bring it in without a jump) → `run(clock, plan)`: every tick
the plan's targets pass dyadbot's limiters — `TaskLimiter` on the seven task-space targets
(caps, limits, the stage's reach), the bus `Limiter` on the two antennas — and go out as
one `set_full_target`, never waiting on the network. The daemon limits nothing itself.

Every way out of `run` — the plan's end (ease to rest), a stop request (ease to rest),
Ctrl-C, SIGTERM, a fault, an exception (brake to a standstill within the caps: hold) — ends
with the motors off, read back. A daemon that closes the stream or stops pushing the
robot's state is a fault; its motors are then asked off for a moment, and if they cannot
be, the result says so.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from dyadbot.bus.clock import DeadlineClock
from dyadbot.bus.errors import BusFault
from dyadbot.bus.limiter import Limiter
from dyadbot.bus.profile import min_jerk, min_jerk_duration
from dyadbot.bus.stop import HOLD, REST, StopControl, escalates
from dyadbot.bus.streamer import RobotResult, StreamSettings
from dyadbot.bus.telemetry import TickStats
from dyadbot.bus.timerslack import tighten_timer_slack
from dyadbot.reachy.address import DaemonAddress
from dyadbot.reachy.daemon_client import MOTORS_OFF, MOTORS_ON, DaemonClient, TargetStream
from dyadbot.reachy.errors import DaemonError, DaemonLost
from dyadbot.reachy.targets import ReachyLayout, daemon_target, from_state, head_pose
from dyadbot.robot import RobotDescription
from retarget.task_limiter import TaskLimiter

DAEMON_RATE_HZ = 50.0  # the daemon's control loop (robot and simulated backends alike)
SILENCE_S = 0.5  # the daemon pushes joint positions at 50 Hz: none for this long is a fault
STUCK_SEND_S = 0.5  # a target not out after this long: the daemon stopped taking them
BUSY_WAIT_S = 10.0  # a move of the daemon's own (its wake-up) may run this long before dyadbot starts
START_SLACK_S = 2.0  # the start move may end this much later than asked before it is a fault
START_TOL = 0.05  # rad: after the start move each head joint and antenna is this near the first frame
FOLLOW_LIMIT = 0.35  # rad: the daemon's joints this far from every recent command ...
FOLLOW_PERSIST_S = 0.5  # ... for this long: it does not follow (another client, a move of its own)
STOP_REQUEST_S = 0.5  # request timeout while stopping (a lost daemon must not hold the stop up)
MOTORS_OFF_S = 1.0  # keep asking for motors off this long


def _ids(robot: RobotDescription) -> list[int]:
    return [j.id for j in robot.joints]


@dataclass
class TaskPlan:
    """`play`: per tick the seven task-space targets and the two antennas (MJCF sign)."""

    targets: np.ndarray  # (N, 7)
    antennas: np.ndarray  # (N, 2)

    @property
    def n_ticks(self) -> int:
        return len(self.targets)

    def first(self) -> tuple[np.ndarray, np.ndarray]:
        return self.targets[0], self.antennas[0]

    def ended(self, k: int) -> bool:
        return k >= len(self.targets)

    def target(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.targets[k], self.antennas[k]

    def sent(self, k: int, at: float) -> None:
        """The control loop tells when tick k's target left (a feed answers on it)."""


class DaemonRobot:
    def __init__(self, key: str, robot: RobotDescription, address: DaemonAddress,
                 settings: StreamSettings, control: StopControl):
        self.name, self.robot, self.address = key, robot, address
        self.settings, self.control = settings, control
        self.layout = ReachyLayout.of(robot, key)
        self.client = DaemonClient(address)
        self.stream: TargetStream | None = None
        self.result = RobotResult(key, str(address))
        self.stats = TickStats(settings.dt)
        self.task = TaskLimiter(robot.kinematics, settings.rate_hz)
        lim = self.layout.antenna_limits()
        self.antennas = Limiter(lim["lower"], lim["upper"], lim["vmax"], lim["amax"], settings.dt)
        self.start: tuple[np.ndarray, np.ndarray] | None = None  # (targets, antennas) as read
        self.first: tuple[np.ndarray, np.ndarray] | None = None
        self.armed = False
        self.total_s = 0.0
        self._lost = False
        self._commands: deque = deque(maxlen=4)  # (head joints, antennas) of the last targets sent
        self._off_since: float | None = None

    # --- before anything moves -------------------------------------------------------------------
    def open(self) -> tuple[np.ndarray, np.ndarray]:
        """Reach the daemon, check that it runs, read the robot's pose, open the stream."""
        self.client.status()
        self.start = from_state(self.client.state())
        self.stream = TargetStream(self.address)
        return self.start

    def startup_duration(self, first: tuple[np.ndarray, np.ndarray]) -> float:
        """The start move's length: dyadbot's caps at `move_fraction`, from where the robot is."""
        kin, lim, s = self.robot.kinematics, self.layout.antenna_limits(), self.settings
        return max(min_jerk_duration(self.start[0], first[0], kin.array("max_velocity"), kin.array("max_acceleration"),
                                     s.move_fraction, s.min_move_s),
                   min_jerk_duration(self.start[1], first[1], lim["vmax"], lim["amax"], s.move_fraction, s.min_move_s))

    def arm(self) -> None:
        """No move of the daemon's own running, its own head motion off, motors on."""
        end = time.monotonic() + BUSY_WAIT_S
        while self.client.busy():
            if time.monotonic() > end:
                raise DaemonError(f"the Reachy Mini daemon at {self.address} kept running a move of its own "
                                  f"for {BUSY_WAIT_S:g} s (it ignores targets meanwhile); wait for it to end, "
                                  "or stop the app that drives the robot")
            time.sleep(0.05)
        for enabled in ({"type": "set_automatic_body_yaw", "enabled": False},
                        {"type": "set_wobbling", "enabled": False},
                        {"type": "set_head_tracking", "enabled": False}):
            self.stream.command(enabled)
        if not self.stream.flush(1.0):
            self.stream.check()
            raise DaemonError(f"the Reachy Mini daemon at {self.address} did not take commands on its SDK "
                              "stream within 1 s; restart it")
        if self.client.motor_mode() != MOTORS_ON:
            self.client.set_motor_mode(MOTORS_ON)  # the daemon holds the present pose: no snap
            self.armed = True
            mode = self.client.motor_mode()
            if mode != MOTORS_ON:
                raise DaemonError(f"the Reachy Mini daemon at {self.address} did not turn the motors on "
                                  f"(they are {mode!r}); check the robot's power and the daemon's log")
        self.armed = True

    def start_move(self, first: tuple[np.ndarray, np.ndarray], duration: float) -> str:
        """The daemon's minimum-jerk move to the first frame (passed through the limiters)."""
        x, a = (np.asarray(v, dtype=float) for v in first)
        self.task.reset(x)
        x0 = self.task.run(x[None])[0][0]
        self.task.reset(x0)
        self.antennas.reset(a)
        self.first = (x0, self.antennas.q.copy())
        return self.client.goto(head_pose(x0), -self.first[1], x0[6], duration)

    def wait_started(self, move: str, until: float, control: StopControl | None = None) -> None:
        """Until the start move is over, then check that the robot is at the first frame.
        Returns early, unchecked, once `control` asks for a stop (the caller stops the move)."""
        while move in self.client.running():
            if control is not None and control.mode is not None:
                return
            if time.monotonic() > until:
                raise BusFault(f"the start move of {self.name} on {self.address} did not end in time; the "
                               "robots were stopped")
            time.sleep(0.02)
        state = self.client.state()
        want = self.robot.kinematics.stage.solve(self.first[0][None])[0]
        off = max(float(np.max(np.abs(state.head_joints - want))),
                  float(np.max(np.abs(-state.antennas - self.first[1]))))
        if off > START_TOL:
            raise BusFault(f"{self.name} on {self.address} is {off:.2f} rad from the first frame after the "
                           "start move (the daemon did not carry it out: another app drives the robot?); "
                           "the robots were stopped")

    # --- the loop ------------------------------------------------------------------------------------
    def run(self, clock: DeadlineClock, plan) -> RobotResult:
        res = self.result
        n = plan.n_ticks
        res.trajectory_ticks = 0 if n is None else n
        self.total_s = 0.0 if n is None else n * clock.dt
        tighten_timer_slack()
        try:
            self._loop(clock, plan)
        except DaemonLost as e:
            self._lost = True
            self._fault(f"{e}; {self.name} was stopped where it was")
        except BaseException as e:  # a bug: stop safely, then let the caller re-raise it
            res.error = e
            self._fault(f"internal error in the {self.name} control loop: {e!r}")
            # no new target: the daemon holds the last one (as the buses' emergency hold), then motors off
            res.stop_mode, res.stop_reason = HOLD, res.stop_reason or "internal error"
        finally:
            self._finish()
        return res

    def _loop(self, clock: DeadlineClock, plan) -> None:
        s, res = self.settings, self.result
        stop_mode: str | None = None
        stop_x = stop_a = None
        stop_k0 = 0
        settle_until = None
        faulted = False
        a_prev = self.antennas.q.copy()  # the antennas' last target (its velocity feeds the limiter forward)
        k = 0
        while True:
            k = self.stats.wait_tick(clock, k)
            self.stream.check()

            wanted = self.control.mode if not faulted else HOLD
            if stop_mode is None and wanted is None and plan.ended(k):
                res.completed = True
                wanted = REST
                res.stop_reason = "end of trajectory"
            if escalates(stop_mode, wanted):
                stop_mode, stop_k0 = wanted, k
                res.stop_mode = stop_mode
                res.stop_reason = res.stop_reason or self.control.reason or "stop requested"
                stop_x, stop_a = self._stop_plan(stop_mode)
                settle_until = None
            if stop_mode is None:
                x, a = plan.target(k)
            else:
                i = min(k - stop_k0, len(stop_x) - 1)
                x, a = stop_x[i], stop_a[i]
                if stop_mode == HOLD:
                    self.task.hold(x)
            x_cmd, q_head = self.task.run(np.asarray(x, dtype=float)[None])
            a = np.asarray(a, dtype=float)
            a_cmd = self.antennas.step(a, None if stop_mode == HOLD else (a - a_prev) / s.dt)
            a_prev = a
            self.stream.post(daemon_target(x_cmd[0], a_cmd))
            if stop_mode is None:
                plan.sent(k, time.monotonic())
            self._commands.append((q_head[0], a_cmd.copy()))
            if s.keep_commands:
                res.commands.append([*x_cmd[0].tolist(), *a_cmd.tolist()])
            res.ticks += 1

            if stop_mode is not None and k - stop_k0 >= len(stop_x) - 1 and self.task.at_rest and self.antennas.at_rest:
                if settle_until is None:
                    settle_until = time.monotonic() + s.settle_s
                if stop_mode == HOLD or time.monotonic() >= settle_until or self._settled():
                    return
            if not faulted:
                problem = self._health()
                if problem:
                    faulted = True
                    self._fault(problem)
            k += 1

    def _stop_plan(self, mode: str) -> tuple[np.ndarray, np.ndarray]:
        """HOLD: the point each target and antenna brakes to. REST: the minimum-jerk move to rest."""
        if mode == HOLD:
            return self.task.stopping_point()[None], self.antennas.stopping_point()[None]
        s, kin, lim = self.settings, self.robot.kinematics, self.layout.antenna_limits()
        x0, a0 = self.task.position, self.antennas.q.copy()
        x1, a1 = self.layout.rest
        duration = max(min_jerk_duration(x0, x1, kin.array("max_velocity"), kin.array("max_acceleration"),
                                         s.move_fraction, s.min_move_s),
                       min_jerk_duration(a0, a1, lim["vmax"], lim["amax"], s.move_fraction, s.min_move_s))
        n = max(2, int(math.ceil(duration / s.dt)) + 1)
        t = np.arange(n) * s.dt
        return min_jerk(x0, x1, (n - 1) * s.dt, t), min_jerk(a0, a1, (n - 1) * s.dt, t)

    def _settled(self) -> bool:
        pushed = self.stream.pushed
        if pushed is None or not self._commands:
            return False
        q, a = self._commands[-1]
        return bool(max(np.max(np.abs(pushed.head_joints - q)), np.max(np.abs(-pushed.antennas - a)))
                    < self.settings.settle_tol)

    def _health(self) -> str | None:
        """A daemon that stops pushing its state, stops taking targets, or does not follow them."""
        now = time.monotonic()
        pushed = self.stream.pushed
        if self.stream.pending_s() > STUCK_SEND_S:
            return (f"the Reachy Mini daemon at {self.address} took no target for {STUCK_SEND_S:g} s; the robots "
                    "were stopped — check the network and the daemon")
        if pushed is None or now - pushed.at > SILENCE_S:
            return (f"the Reachy Mini daemon at {self.address} sent no state of {self.name} for {SILENCE_S:g} s; "
                    "the robots were stopped — check the network and the daemon")
        errors = [max(float(np.max(np.abs(pushed.head_joints - q))), float(np.max(np.abs(-pushed.antennas - a))))
                  for q, a in self._commands]
        error = min(errors)
        self.stats.errors.append(error)
        if error <= FOLLOW_LIMIT:
            self._off_since = None
        elif self._off_since is None:
            self._off_since = now
        elif now - self._off_since > FOLLOW_PERSIST_S:
            return (f"{self.name} on {self.address} stayed {error:.2f} rad from its targets for "
                    f"{FOLLOW_PERSIST_S:g} s (limit {FOLLOW_LIMIT:g} rad): the daemon does not follow them "
                    "(a move of its own, another app, or its motors off); the robots were stopped")
        return None

    # --- stopping -------------------------------------------------------------------------------------
    def _fault(self, message: str) -> None:
        self.control.robot_fault(self.name, message, self.result)

    def _finish(self) -> None:
        res = self.result
        if self.stream is not None and not self._lost:
            self.stream.flush(0.1)
        if not self.motors_off():
            why = (f"the motors of {self.name} could not be turned off through the daemon at {self.address} — "
                   "they may hold their last position: switch the robot off, or restart its daemon")
            res.fault = f"{res.fault}; {why}" if res.fault else why
            self.control.faults[self.name] = res.fault  # the run's verdict names it
            self.control.request(HOLD, why)
        res.telemetry = self.stats.window()
        res.bus = self.counters()

    def motors_off(self) -> bool:
        """Motors off, read back (asked again for up to MOTORS_OFF_S); records the verdict."""
        res = self.result
        self.client.timeout_s = STOP_REQUEST_S
        end = time.monotonic() + MOTORS_OFF_S
        confirmed = False
        while not confirmed:
            try:
                self.client.set_motor_mode(MOTORS_OFF)
                res.stop_time = time.monotonic()
                confirmed = self.client.motor_mode() == MOTORS_OFF
            except DaemonError:
                pass
            if confirmed or time.monotonic() > end:
                break
            time.sleep(0.05)
        ids = _ids(self.robot)
        res.torque_off, res.unanswered = (ids, []) if confirmed else ([], ids)
        if confirmed and self.stream is not None and not self.stream.lost:
            self.stream.command({"type": "set_automatic_body_yaw", "enabled": True})  # the daemon's default
            self.stream.flush(0.2)
        return confirmed

    @property
    def commanded(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The stage's joints and the antennas (MJCF sign) of the last target sent."""
        return self._commands[-1] if self._commands else None

    @property
    def present(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The stage's joints, the antennas (MJCF sign) and when they came (time.monotonic()),
        as the daemon last pushed them on its stream; None before the first push."""
        pushed = self.stream.pushed if self.stream is not None else None
        if pushed is None:
            return None
        return pushed.head_joints, -pushed.antennas, pushed.at

    def counters(self) -> dict:
        st = self.stream
        if st is None:
            return {}
        send_ms = np.array(st.send_s, dtype=float) * 1e3
        span = self.stats.starts[-1] - self.stats.starts[0] if len(self.stats.starts) > 1 else 0.0
        return {"targets_sent": st.sent, "targets_replaced": st.replaced,
                "send_rate_hz": round(st.sent / span, 2) if span > 0 else 0.0,
                "send_p99_ms": round(float(np.percentile(send_ms, 99)), 3) if send_ms.size else 0.0,
                "send_max_ms": round(float(send_ms.max()), 3) if send_ms.size else 0.0}

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
        self.client.close()
