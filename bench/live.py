"""Live latency and CPU: a conversation with distinct onsets played through the live loop.

The recording (default: the bundled example conversation) gets a short loud voiced burst
("onset") every 0.9–1.5 s at a random phase, alternately in A's and B's channel; it is
played through the file source in real time, through the causal generator, the streaming
retarget and the goal feeds, to two emulated buses, each served by `dyadbot emulate` in its
own process (as real buses are served by their own hardware), so the CPU figures are those
of the live process and of its bus process (the control loops) alone. For every onset: the time from the sound reaching the input to the
first servo command of the first motion window made from audio that contained it, split
into audio buffering, feature look-ahead, model step, retarget and bus (docs/live.md).
Then, with `--soak-minutes`, the same file looped for that long: memory (RSS) over the run.

    .venv/bin/python bench/live.py [--seconds 40] [--soak-minutes 10] [--input FILE]

Targets (DESIGN/issue 6): onset → servo command p95 ≤ 200 ms; CPU ≤ 1.5 cores.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dyadbot.audio import load_audio  # noqa: E402
from dyadbot.bus.play import PlayOptions  # noqa: E402
from dyadbot.bus.streamer import StreamSettings  # noqa: E402
from dyadbot.generator import load_model  # noqa: E402
from dyadbot.live.file_source import FileSource  # noqa: E402
from dyadbot.live.latency import PARTS, summary  # noqa: E402
from dyadbot.live.loop import LiveOptions, run_live  # noqa: E402
from dyadbot.robot import load_robot  # noqa: E402

SR = 16000


REALTIME = False  # --realtime: control threads and emulators at SCHED_FIFO (root / CAP_SYS_NICE)


def emulator(name: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([str(ROOT / ".venv/bin/dyadbot"), "emulate", "--robot", name,
                          *(["--realtime"] if REALTIME else [])],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    path = p.stdout.readline().strip()
    time.sleep(0.5)  # let the fresh process finish its imports before the first ping
    return p, path


def with_onsets(x: np.ndarray, seed: int = 0) -> tuple[np.ndarray, list[int]]:
    rng = np.random.default_rng(seed)
    x = x.copy()
    onsets, t = [], 1.5
    while t < x.shape[1] / SR - 1.0:
        n = int(t * SR)
        k = np.arange(int(0.08 * SR))
        burst = 0.6 * np.sin(2 * np.pi * 180 * k / SR) * np.exp(-k / (0.03 * SR))
        x[len(onsets) % x.shape[0], n:n + k.size] += burst.astype(np.float32)
        onsets.append(n)
        t += rng.uniform(0.9, 1.5)
    return x, onsets


def run(source, model, robots, ports, onsets=(), telemetry=None):
    opts = LiveOptions(play=PlayOptions(settings=StreamSettings(realtime=REALTIME), status=False,
                                        handle_signals=True), onsets=tuple(onsets),
                       status=False, telemetry_path=telemetry, note=lambda m: None)
    return run_live(source, model, robots, ports, options=opts)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--input", default=str(ROOT / "dyadbot/examples/conversation.wav"))
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--soak-minutes", type=float, default=0.0)
    ap.add_argument("--model", default=str(ROOT / "dyadbot/models/live"))
    ap.add_argument("--realtime", action="store_true",
                    help="control threads and emulators at real-time priority (as `live --realtime`)")
    a = ap.parse_args()
    global REALTIME
    REALTIME = a.realtime
    model = load_model(a.model)
    robots = [load_robot("desk-dxl"), load_robot("desk-sts")]
    procs = [emulator(r.name) for r in robots]
    ports = {r.name: path for r, (_, path) in zip(robots, procs, strict=True)}
    load0 = os.getloadavg()[0]
    try:
        y, sr = load_audio(a.input, sr=SR, channel="all")
        reps = int(np.ceil(a.seconds * SR / y.shape[1]))
        x = np.tile(y, (1, reps))[:, : int(a.seconds * SR)].astype(np.float32)
        x, onsets = with_onsets(x)
        kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        rep = run(FileSource(samples=x, sr=SR), model, robots, ports, onsets)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)  # the bus process, reaped at the end
        bus_cpu = (kids.ru_utime + kids.ru_stime) - (kids0.ru_utime + kids0.ru_stime)
        parts = [p for _, p in rep.onsets if p is not None]
        print(f"input: {a.input}, {a.seconds:g} s, {len(onsets)} onsets ({len(parts)} answered); "
              f"load average {load0:.1f} → {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
              f"control threads {'SCHED_FIFO' if REALTIME else 'normal priority'}; "
              f"ended: {rep.stop_reason or 'end of recording'} ({rep.fault or 'no fault'})")
        s = summary(parts)
        print(f"onset → first servo command: p50 {s['total']['p50']:.0f} ms, p95 {s['total']['p95']:.0f} ms "
              "(target p95 ≤ 200 ms)")
        for k in PARTS:
            print(f"  {k:18s} p50 {s[k]['p50']:6.1f} ms   p95 {s[k]['p95']:6.1f} ms")
        w = summary(rep.latency)["total"]
        d = np.array(rep.delays_s) * 1e3
        st = np.array(rep.step_s) * 1e3
        print(f"newest sound of each window → its first command: p50 {w['p50']:.0f} ms, p95 {w['p95']:.0f} ms")
        print(f"playout delay: median {np.median(d):.0f} ms, range {d.min():.0f}–{d.max():.0f} ms; "
              f"generator step p50 {np.percentile(st, 50):.0f} ms p99 {np.percentile(st, 99):.0f} ms")
        print(f"CPU of the live process: {rep.cpu_cores:.2f} cores over {rep.wall_s:.1f} s (target ≤ 1.5); "
              f"of its bus process: {bus_cpu / max(rep.wall_s, 1e-9):.2f} cores")
        for n, f in rep.feeds.items():
            print(f"{n}: {f['goals_played']} goals played, {f['goals_late']} late, {f['goals_repeated']} repeated, "
                  f"{f['idle_episodes']} idle gaps ({f['idle_ticks']} ticks, {f['idle_announced']} announced)")
        for n, r in rep.robots.items():
            print(f"{n}: {r.telemetry.get('rate_hz', 0):.1f} Hz, jitter p99 {r.telemetry.get('jitter_p99_ms', 0):.2f} ms, "
                  f"torque off {len(r.torque_off)}/{len(r.torque_off) + len(r.unanswered)}")
        if a.soak_minutes > 0:
            loops = int(np.ceil(a.soak_minutes * 60 * SR / y.shape[1]))
            src = FileSource(a.input, loops=loops)
            t0 = time.time()
            rep = run(src, model, robots, ports, telemetry="/tmp/dyadbot_live_soak.jsonl")
            rss = np.array(rep.rss_mb)
            after = rss[rss[:, 0] >= 30]
            slope = np.polyfit(after[:, 0] / 60, after[:, 1], 1)[0] if len(after) > 2 else float("nan")
            print(f"soak: {src.duration_s / 60:.1f} min of audio in {(time.time() - t0) / 60:.1f} min; RSS "
                  f"{rss[0, 1]:.0f} MB at start, {after[0, 1]:.0f} MB after 30 s, max {rss[:, 1].max():.0f} MB, "
                  f"{rss[-1, 1]:.0f} MB at the end ({slope:+.2f} MB/min after 30 s); CPU {rep.cpu_cores:.2f} "
                  f"cores; {sum(f['idle_announced'] for f in rep.feeds.values())} idle events; exit "
                  f"{rep.exit_code} ({rep.stop_reason or 'end of recording'}; {rep.fault or rep.audio_error or 'no fault'})")
    finally:
        for p, _ in procs:
            p.terminate()
            p.wait(5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
