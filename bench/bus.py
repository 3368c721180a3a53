"""Bus streaming with both shipped robots at once, against emulators with 1 Mbps wire timing.

Each robot's bus is served by `dyadbot emulate --robot NAME --wire-timing` in its own
process (as a real bus is served by its own hardware); the streamers run in `play`'s bus
process, one thread per bus, through the real vendor SDKs.

1. Both buses at 100 Hz for 10 s: achieved rate, period jitter p50/p99 (target p99 ≤ 2 ms),
   missed deadlines and the CPU use of this process.
2. The wire-time limit of each bus, from the packet sizes of one tick for its number of
   servos, and the highest rate each bus sustains while both stream together (swept as a
   share of each bus's own limit; sustained = achieved ≥ 99 % of the target with ≤ 1 % of the
   ticks skipped; "late" counts ticks that started over half a period late). Target: ≥ 80 %
   of the wire-time limit.

On a shared machine, run it at a higher priority so that other work does not decide the
figures: `sudo nice -n -10 .venv/bin/python bench/bus.py`.

    .venv/bin/python bench/bus.py [--seconds 10] [--sweep-seconds 3]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time

import numpy as np

from dyadbot.bus.budget import tick_bytes, wire_limit_hz
from dyadbot.bus.play import PlayOptions, play_trajectory
from dyadbot.bus.streamer import StreamSettings
from dyadbot.robot import load_robot
from dyadbot.servos.registry import vendor_for
from dyadbot.trajectory import RobotTrack, Trajectory

ROBOTS = ("desk-dxl", "desk-sts")
REALTIME = False  # --realtime: control threads at SCHED_FIFO (as `dyadbot play --realtime`)
SDK_TICK = False  # --sdk-tick: per-tick transactions through the SDKs' group classes (the old path)


def sine_trajectory(robots, seconds: float, fps: float = 100.0) -> Trajectory:
    """Every joint swings around its rest pose at up to 40 % of its velocity cap."""
    t = np.arange(int(seconds * fps) + 1) / fps
    tracks = []
    for robot in robots:
        cols = []
        for k, j in enumerate(robot.joints):
            amp = 0.2 * (j.upper - j.lower)
            w = min(2.0, 0.4 * j.max_velocity / amp)
            mid = float(np.clip(j.rest, j.lower + amp, j.upper - amp))
            cols.append(mid + amp * np.sin(w * t + k) * np.minimum(t / 0.5, 1.0))
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), "bench sine")


def start_emulator(name: str) -> tuple[subprocess.Popen, str]:
    cmd = [sys.executable, "-m", "dyadbot.cli.main", "emulate", "--robot", name, "--wire-timing"]
    proc = subprocess.Popen(cmd + (["--realtime"] if REALTIME else []), stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    path = proc.stdout.readline().strip()
    if not path:
        raise SystemExit(f"the emulator for {name} did not start")
    return proc, path


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of another process (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def play_both(robots, ports, rates: dict[str, float], seconds: float) -> tuple[dict, float, float]:
    """Both robots in one run (shared start, each bus at its own rate); returns telemetry per
    robot, wall seconds and CPU seconds of the bus process that streamed them."""
    opts = PlayOptions(settings=StreamSettings(min_move_s=0.3, realtime=REALTIME, sdk_tick=SDK_TICK), rates=rates,
                       status=False, handle_signals=False)
    wall0, cpu0 = time.monotonic(), _children_cpu_s()
    rep = play_trajectory(sine_trajectory(robots, seconds), ports, robots, opts)
    wall, cpu = time.monotonic() - wall0, _children_cpu_s() - cpu0  # the bus process, reaped by now
    return {n: {**r.telemetry, "fault": r.fault} for n, r in rep.robots.items()}, wall, cpu


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--sweep-seconds", type=float, default=3.0)
    ap.add_argument("--realtime", action="store_true", help="control threads at real-time priority")
    ap.add_argument("--sdk-tick", action="store_true",
                    help="per-tick goal write and position read through the SDKs (for comparison)")
    args = ap.parse_args()
    global REALTIME, SDK_TICK
    REALTIME, SDK_TICK = args.realtime, args.sdk_tick

    robots = [load_robot(n) for n in ROBOTS]
    procs, ports = [], {}
    for r in robots:
        proc, path = start_emulator(r.name)
        procs.append(proc)
        ports[r.name] = path
    try:
        print(f"bus streaming bench — {os.cpu_count()} CPU(s), load average before start "
              f"{os.getloadavg()[0]:.2f}, emulators with 1 Mbps wire timing, both buses at once, "
              f"control threads {'SCHED_FIFO' if REALTIME else 'normal priority'}, per-tick transactions "
              f"{'through the SDKs' if SDK_TICK else 'by TickLink'}\n")
        emu_cpu0 = sum(process_cpu_s(p.pid) for p in procs)
        res, wall, cpu = play_both(robots, ports, {r.name: 100.0 for r in robots}, args.seconds)
        emu_cpu = sum(process_cpu_s(p.pid) for p in procs) - emu_cpu0
        print(f"1) both buses at 100 Hz for {args.seconds:g} s (+ startup and ease-to-rest moves)")
        for name, t in res.items():
            print(f"   {name:9s} achieved {t['rate_hz']:7.2f} Hz  jitter p50 {t['jitter_p50_ms']:.3f} ms  "
                  f"p99 {t['jitter_p99_ms']:.3f} ms  max {t['jitter_max_ms']:.2f} ms  missed {t['missed_deadlines']}  "
                  f"retries {t['read_retries']}  fault {t['fault']}")
        print(f"   CPU use of the bus process (the streaming): {100 * cpu / wall:.1f} % of one core "
              f"({cpu:.2f} s CPU over {wall:.2f} s); the two emulator processes: {100 * emu_cpu / wall:.1f} %\n")

        limits = {}
        for r in robots:
            v = vendor_for(r.bus.protocol)
            n = len(r.joints)
            limits[r.name] = wire_limit_hz(v, n, r.bus.baudrate)
            print(f"2) {r.name}: {n} servos, {tick_bytes(v, n):.1f} bytes per tick at {r.bus.baudrate} baud "
                  f"→ wire-time limit {limits[r.name]:.0f} Hz")
        best = {r.name: 0.0 for r in robots}
        for share in (0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95):
            rates = {n: share * lim for n, lim in limits.items()}
            res, _, _ = play_both(robots, ports, rates, args.sweep_seconds)
            cells = []
            for name, t in res.items():
                ok = (t["fault"] is None and t["rate_hz"] >= 0.99 * rates[name]
                      and t["skipped_ticks"] <= 0.01 * t["ticks"])
                if ok:
                    best[name] = max(best[name], rates[name])
                cells.append(f"{name} {rates[name]:4.0f} Hz → {t['rate_hz']:6.1f} Hz, late {t['missed_deadlines']:4d}"
                             f" skipped {t['skipped_ticks']:4d} of {t['ticks']:4d} {'ok' if ok else 'NOT sustained'}")
            print(f"   {share:4.0%} of limit: " + " | ".join(cells))
        print()
        for name, lim in limits.items():
            print(f"   {name:9s} highest sustained rate {best[name]:.0f} Hz = {100 * best[name] / lim:.0f} % "
                  f"of its {lim:.0f} Hz wire-time limit (target ≥ 80 %)")
        print(f"   load average after the run {os.getloadavg()[0]:.2f}")
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=5)


if __name__ == "__main__":
    main()
