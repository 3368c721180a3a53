"""Helpers for the bus tests: trajectories, emulators and checks of what the servos received.

Everything goes through the real vendor SDKs and the byte-level emulator on a pty; nothing
of the SDKs is mocked.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dyadbot.bus.emulator import BusEmulator, FaultPlan
from dyadbot.bus.joints import JointMap
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.streamer import StreamSettings
from dyadbot.robot import RobotDescription, load_robot
from dyadbot.trajectory import RobotTrack, Trajectory

ROBOT_NAMES = ("desk-dxl", "desk-sts")


def robots() -> list[RobotDescription]:
    return [load_robot(n) for n in ROBOT_NAMES]


def wild_trajectory(robot_list, seconds: float = 1.5, fps: float = 30.0) -> Trajectory:
    """Motion that breaks every rule: beyond the limits, faster than the caps, with a jump."""
    t = np.arange(int(seconds * fps) + 1) / fps
    tracks = []
    for robot in robot_list:
        cols = []
        for k, j in enumerate(robot.joints):
            mid, half = (j.upper + j.lower) / 2, (j.upper - j.lower) / 2
            q = mid + 1.3 * half * np.sin(2 * math.pi * 0.5 * t + k)
            q[len(q) // 2:] += 0.5 * half * (-1) ** k  # a jump
            cols.append(q)
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="test: wild")


def gentle_trajectory(robot_list, seconds: float = 1.0, fps: float = 50.0, amp: float = 0.15) -> Trajectory:
    """Smooth, feasible motion around the rest pose, starting and ending at rest."""
    t = np.arange(int(seconds * fps) + 1) / fps
    s = 0.5 * (1 - np.cos(2 * math.pi * t / seconds))
    tracks = []
    for robot in robot_list:
        cols = [np.clip(j.rest + amp * s * (1 if k % 2 else -1), j.lower, j.upper)
                for k, j in enumerate(robot.joints)]
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="test: gentle")


def off_rest_positions(robot: RobotDescription, fraction: float = 0.4) -> dict[str, float]:
    """A start pose well away from rest, so that the startup move has work to do."""
    return {j.name: j.rest + fraction * ((j.upper if k % 2 else j.lower) - j.rest)
            for k, j in enumerate(robot.joints)}


@contextlib.contextmanager
def emulators(robot_list, **kwargs) -> Iterator[dict[str, BusEmulator]]:
    """One started emulator per robot (keyword arguments go to BusEmulator.for_robot;
    `positions` may be a callable robot → positions).

    The control loops run in a bus process of their own, so these emulators (threads of the
    test process) answer them across processes, as hardware does: at real-time priority where
    the system grants it, so that other jobs on a busy machine cannot starve them into
    timeouts no real bus has (`realtime=False` to opt out)."""
    started: dict[str, BusEmulator] = {}
    kwargs.setdefault("realtime", True)
    try:
        for r in robot_list:
            kw = dict(kwargs)
            if callable(kw.get("positions")):
                kw["positions"] = kw["positions"](r)
            started[r.name] = BusEmulator.for_robot(r, **kw).start()
        yield started
    finally:
        for e in started.values():
            e.stop()


def fast_options(rate_hz: float = 100.0, **settings) -> PlayOptions:
    settings.setdefault("min_move_s", 0.3)
    settings.setdefault("settle_s", 0.2)
    return PlayOptions(settings=StreamSettings(rate_hz=rate_hz, **settings), status=False,
                       handle_signals=False, timeout_ms=3.0)


def goal_ticks(emu: BusEmulator, robot: RobotDescription) -> np.ndarray:
    """(writes, joints) goals the emulator accepted, one row per sync write, robot.toml order."""
    logs = [np.array([g for _, g in emu.servo(j.id).logs.goals]) for j in robot.joints]
    n = min(len(g) for g in logs)
    return np.column_stack([g[:n] for g in logs])


def assert_goals_safe(goals: np.ndarray, robot: RobotDescription, rate_hz: float,
                      jm: JointMap | None = None) -> None:
    """Every goal inside the limits; every step within the velocity cap (and the acceleration
    cap) of one tick, allowing one encoder tick of rounding."""
    jm = jm or JointMap.build(robot)
    dt = 1.0 / rate_hz
    q = jm.direction * (goals - jm.zero) / jm.scale
    tick = 1.0 / jm.scale
    lo, hi = jm.lower - tick, jm.upper + tick
    bad = np.argwhere((q < lo) | (q > hi))
    assert not len(bad), f"goal outside limits at write {bad[0][0]}, joint {jm.names[bad[0][1]]}"
    steps = np.abs(np.diff(q, axis=0))
    over = steps - (jm.vmax * dt + 1.01 * tick)
    assert over.max(initial=-1) <= 0, (
        f"step over the velocity cap: joint {jm.names[int(np.argmax(over.max(axis=0)))]}, "
        f"{steps.max():.5f} rad per tick")
    acc = np.abs(np.diff(q, n=2, axis=0))
    over_a = acc - (jm.amax * dt * dt + 2.02 * tick)
    assert over_a.max(initial=-1) <= 0, "second difference over the acceleration cap"


def torque_states(emu: BusEmulator) -> dict[int, bool]:
    return {i: s.torque for i, s in emu.servos.items() if s.online}


def copy_robot(robot: RobotDescription, folder: Path, **bus_changes) -> Path:
    """A copy of a shipped robot.toml (with its MJCF) with [bus] fields changed."""
    folder.mkdir(parents=True, exist_ok=True)
    text = robot.path.read_text(encoding="utf-8")
    for key, value in bus_changes.items():
        lines = text.splitlines()
        start = lines.index("[bus]")
        for i in range(start + 1, len(lines)):
            if lines[i].startswith(f"{key} ="):
                lines[i] = f"{key} = {value}"
                break
        else:
            lines.insert(start + 1, f"{key} = {value}")
        text = "\n".join(lines) + "\n"
    (folder / "robot.toml").write_text(text, encoding="utf-8")
    shutil.copy(robot.mjcf, folder / robot.mjcf.name)
    return folder / "robot.toml"


@contextlib.contextmanager
def emulate_processes(names, *extra: str) -> Iterator[dict[str, str]]:
    """`dyadbot emulate --robot NAME` in processes of their own (as real buses are served by
    their own hardware): robot name → port path."""
    procs, paths = [], {}
    try:
        for name in names:
            p = subprocess.Popen([sys.executable, "-m", "dyadbot.cli.main", "emulate", "--robot", name, *extra],
                                 stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            procs.append(p)
            paths[name] = p.stdout.readline().strip()
            assert paths[name].startswith("/dev/"), f"dyadbot emulate --robot {name} did not start"
        yield paths
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def sdk_registers(protocol: str, path: str, ids, names) -> dict[int, dict[str, int | None]]:
    """Registers read straight through the vendor's SDK (no dyadbot code, no port lock):
    servo id → register name → value (None: no answer)."""
    from dyadbot.servos.registry import vendor_for

    vendor = vendor_for(protocol)
    sdk = vendor.sdk
    port, ph = sdk.PortHandler(path), vendor.make_packet_handler()
    assert port.openPort() and port.setBaudRate(1_000_000)
    out: dict[int, dict[str, int | None]] = {}
    try:
        for i in ids:
            out[i] = {}
            for name in names:
                reg = vendor.table[name]
                for _ in range(3):
                    if reg.size == 1:
                        value, result, _ = ph.read1ByteTxRx(port, i, reg.address)
                    else:
                        value, result, _ = ph.read4ByteTxRx(port, i, reg.address)
                    if result == sdk.COMM_SUCCESS:
                        out[i][name] = reg.decode(value)
                        break
                else:
                    out[i][name] = None
    finally:
        port.closePort()
    return out


def dyadbot_cli(*args: str, **kw) -> subprocess.Popen:
    """A real `dyadbot` process (the console command's module) on this checkout."""
    return subprocess.Popen([sys.executable, "-m", "dyadbot.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


__all__ = ["FaultPlan", "ROBOT_NAMES"]
