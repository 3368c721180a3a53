"""`record_trajectory`: torque off, sample present positions on a deadline schedule, return a
Trajectory that `play` and `check` accept (clipped to the joint limits, with sample times)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from dyadbot.bus.clock import DeadlineClock
from dyadbot.bus.connect import RobotBus
from dyadbot.bus.errors import BusError, BusFault
from dyadbot.trajectory import RobotTrack, Trajectory


def torque_off_all(rb: RobotBus) -> list[int]:
    """Torque off on every servo; returns the ids that did not confirm it."""
    ids = list(rb.joints.ids)
    rb.bus.sync_write("torque_enable", {i: 0 for i in ids})
    unconfirmed = []
    for i in ids:
        value, _ = rb.bus.read(i, "torque_enable", attempts=3)
        if value != 0 and not rb.bus.write(i, "torque_enable", 0, attempts=3)[0]:
            unconfirmed.append(i)
    return unconfirmed


def record_trajectory(rb: RobotBus, *, fps: float = 50.0, duration: float | None = None,
                      stop_event: threading.Event | None = None, fault_after_s: float = 0.5,
                      on_sample: Callable[[int, float], None] | None = None) -> tuple[Trajectory, int]:
    """Record until `duration` passes, `stop_event` is set or Ctrl-C; returns (trajectory,
    number of samples clipped into the joint limits)."""
    if fps <= 0 or fps > 1000:
        raise BusError(f"--fps {fps:g} is outside 0..1000")
    unconfirmed = torque_off_all(rb)
    if unconfirmed:
        raise BusFault(f"{rb.joints.labels(unconfirmed)} of {rb.robot.name} did not confirm torque off; "
                       "recording needs every joint free to move by hand")
    ids, jm = list(rb.joints.ids), rb.joints
    clock = DeadlineClock.starting_in(0.01, 1.0 / fps)
    times, rows = [], []
    last_ok = time.monotonic()
    k = 0
    try:
        while duration is None or k * clock.dt <= duration + 1e-9:
            if stop_event is not None and stop_event.is_set():
                break
            k, now = clock.wait(k)
            r = rb.bus.sync_read("present_position", ids)
            if r is None and rb.bus.retries:
                r = rb.bus.sync_read("present_position", ids)
            if r is not None:
                done = time.monotonic()
                times.append((now + done) / 2 - clock.t0)
                rows.append(jm.to_radians(r))
                last_ok = done
                if on_sample:
                    on_sample(len(rows), times[-1])
            elif time.monotonic() - last_ok > fault_after_s:
                raise BusFault(f"present-position reads of {rb.robot.name} on {rb.port} failed for "
                               f"{fault_after_s:.1f} s; check the servos' power and cable")
            k += 1
    except KeyboardInterrupt:
        pass  # Ctrl-C ends a recording; what was recorded is kept
    if len(rows) < 2:
        raise BusError(f"recorded only {len(rows)} sample(s) of {rb.robot.name}; record for longer")
    q = np.array(rows)
    clipped = np.clip(q, jm.lower, jm.upper)
    n_clipped = int(np.count_nonzero(np.any(clipped != q, axis=1)))
    t = np.array(times) - times[0]
    track = RobotTrack(rb.robot.name, jm.names, clipped)
    return Trajectory(fps, (track,), source=f"recorded from {rb.robot.name} on {rb.port}", t=t), n_clipped
