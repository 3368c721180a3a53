"""Safety timings: how soon the servos are safe when `dyadbot play` is stopped or killed.

Both shipped robots stream a 20 s sine trajectory (every joint at up to half its velocity
cap) from a real `dyadbot play` process. The buses are emulated in THIS process, so every
torque change and every Bus Watchdog trip of every servo is timestamped on the monotonic
clock the signal was sent on. A servo is safe once its torque is off or (Dynamixel) its Bus
Watchdog has tripped; a robot is safe when its last servo is. Cases, each `--runs` times:

1. SIGINT to `dyadbot play`                     (target: safe ≤ 0.5 s)
2. SIGTERM to `dyadbot play`                    (target: safe ≤ 0.5 s)
3. SIGKILL of `dyadbot play`                    (target: stopped ≤ 1 s)
4. SIGKILL of its bus process (play supervises) (target: stopped ≤ 1 s)
5. SIGKILL of both at once                      (Dynamixel: its Bus Watchdog; Feetech: nothing can)

Cases 4 and 5 need the bus process (found through the port's lock file) and are skipped on
code without one. Run it against another checkout with `PYTHONPATH=that/checkout`.

    .venv/bin/python bench/safety.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dyadbot.bus.emulator import BusEmulator
from dyadbot.robot import load_robot
from dyadbot.trajectory import RobotTrack, Trajectory

ROBOTS = ("desk-dxl", "desk-sts")
GIVE_UP_S = 3.0


def sine_trajectory(robots, seconds: float = 20.0, fps: float = 50.0) -> Trajectory:
    t = np.arange(int(seconds * fps) + 1) / fps
    tracks = []
    for robot in robots:
        cols = []
        for k, j in enumerate(robot.joints):
            amp = 0.25 * (j.upper - j.lower)
            w = min(3.0, 0.5 * j.max_velocity / amp)
            mid = float(np.clip(j.rest, j.lower + amp, j.upper - amp))
            ramp = np.minimum(t / 0.5, 1.0)
            cols.append(j.rest + (mid - j.rest) * ramp + amp * np.sin(w * t + k) * ramp)
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="bench safety sine")


def bus_process_pid(port: str) -> int | None:
    try:
        from dyadbot.bus.portlock import holder
    except ImportError:
        return None
    h = holder(port)
    return None if h is None or h.get("pid") in (None, os.getpid()) else int(h["pid"])


def safe_times(emus: dict[str, BusEmulator], since: float) -> dict[str, float | None]:
    """Per robot: seconds from `since` until its last servo was safe (None: not yet)."""
    out: dict[str, float | None] = {}
    for name, emu in emus.items():
        worst = 0.0
        for s in emu.servos.values():
            s.update()  # a Bus Watchdog trip is found when the servo's state is looked at
            times = [t for t, v in s.logs.torque if v == 0 and t >= since]
            times += [t for t in getattr(s.logs, "watchdog", []) if t >= since]
            if not times:
                worst = None
                break
            worst = max(worst, min(times) - since)
        out[name] = worst
    return out


def one_run(case: str, traj_path: Path, robots) -> dict[str, float | None] | None:
    emus = {r.name: BusEmulator.for_robot(r).start() for r in robots}
    cmd = [sys.executable, "-m", "dyadbot.cli.main", "play", str(traj_path), "--force", "--quiet",
           *[a for n, e in emus.items() for a in ("--port", f"{n}={e.path}")]]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not all(
                len(s.logs.goals) > 100 for e in emus.values() for s in e.servos.values()):
            if proc.poll() is not None:
                raise SystemExit(f"play ended before it moved: {proc.stderr.read()}")
            time.sleep(0.02)
        time.sleep(0.3)
        bus_pid = bus_process_pid(next(iter(emus.values())).path)
        if case in ("kill-bus", "kill-both") and bus_pid is None:
            return None
        t0 = time.monotonic()
        if case == "sigint":
            proc.send_signal(signal.SIGINT)
        elif case == "sigterm":
            proc.send_signal(signal.SIGTERM)
        elif case == "kill-play":
            proc.kill()
        elif case == "kill-bus":
            os.kill(bus_pid, signal.SIGKILL)
        elif case == "kill-both":
            proc.kill()
            os.kill(bus_pid, signal.SIGKILL)
        while time.monotonic() - t0 < GIVE_UP_S:
            times = safe_times(emus, t0)
            if all(v is not None for v in times.values()):
                break
            time.sleep(0.6 if case == "kill-both" else 0.05)  # a read would feed the watchdog
        return safe_times(emus, t0)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        # a bus process left running (case 3) still holds its ports: the next run's emulators
        # may get the same pty names, so wait for it to let go
        t_end = time.monotonic() + 5
        while bus_process_pid(next(iter(emus.values())).path) is not None and time.monotonic() < t_end:
            time.sleep(0.02)
        for e in emus.values():
            e.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cases", default="sigint,sigterm,kill-play,kill-bus,kill-both")
    a = ap.parse_args()
    robots = [load_robot(n) for n in ROBOTS]
    import dyadbot

    print(f"safety bench — code {Path(dyadbot.__file__).parent.parent}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}, {a.runs} runs per case")
    with tempfile.TemporaryDirectory() as tmp:
        traj = Path(tmp) / "sine.npz"
        sine_trajectory(robots).save(traj)
        for case in a.cases.split(","):
            runs = [one_run(case, traj, robots) for _ in range(a.runs)]
            if any(r is None for r in runs):
                print(f"{case:10s} skipped (no bus process in this code)")
                continue
            cells = []
            for r in robots:
                v = [x[r.name] for x in runs]
                done = [x for x in v if x is not None]
                never = len(v) - len(done)
                text = (f"median {1e3 * np.median(done):4.0f} ms, max {1e3 * max(done):4.0f} ms"
                        if done else "—")
                cells.append(f"{r.name}: {text}" + (f", {never}/{len(v)} still under torque after "
                                                    f"{GIVE_UP_S:g} s" if never else ""))
            print(f"{case:10s} " + " | ".join(cells))
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
