"""The bus process and the port lock, against real `dyadbot` processes: whatever happens to
dyadbot, no servo is left driving.

- SIGKILL of `dyadbot play` mid-motion (buses served by `dyadbot emulate` processes): its bus
  process holds and turns torque off; read back through the vendor SDKs within 1 s.
- SIGKILL of the bus process: `play` takes the ports over and turns torque off (Feetech too).
- SIGKILL of both: the Dynamixel Bus Watchdog stops the servos by itself.
- A second dyadbot process on a port is refused in one line naming the holder.
- SIGINT and SIGTERM: safe (torque off) within 0.5 s.
- A telemetry file that cannot be written is refused before any servo is armed.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from bus_fixtures import (
    ROBOT_NAMES,
    dyadbot_cli,
    emulate_processes,
    emulators,
    gentle_trajectory,
    robots,
    sdk_registers,
    torque_states,
)

from dyadbot.bus.portlock import holder
from dyadbot.cli.main import main
from dyadbot.robot import load_robot

REPO = Path(__file__).resolve().parents[1]
# emulators serve from threads of this process or from `dyadbot emulate` processes: a busy
# machine may starve them for longer than the 0.15 s that real buses get
TOLERANT = ("--fault-after-ms", "600")


def _ports(paths: dict[str, str]) -> list[str]:
    return [a for n, p in paths.items() for a in ("--port", f"{n}={p}")]


def _long_trajectory(tmp_path: Path, names=ROBOT_NAMES, seconds: float = 30.0) -> Path:
    path = tmp_path / "long.npz"
    gentle_trajectory([load_robot(n) for n in names], seconds=seconds, amp=0.3).save(path)
    return path


def _wait_streaming(telemetry: Path, proc, timeout: float = 60.0) -> None:
    """Until `play` has written a telemetry line (it streams, torque on, for a second)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"play ended early ({proc.returncode}): {proc.stderr.read()}")
        if telemetry.exists() and '"telemetry"' in telemetry.read_text():
            return
        time.sleep(0.05)
    pytest.fail("play did not start streaming")


def _bus_process(paths: dict[str, str], owner: int) -> int:
    infos = [holder(p) for p in paths.values()]
    assert all(i is not None for i in infos), infos
    assert {i["owner_pid"] for i in infos} == {owner}, infos  # the ports belong to play's bus process,
    pids = {i["pid"] for i in infos}
    assert len(pids) == 1 and owner not in pids, infos  # which is another process
    return pids.pop()


def _wait_free(paths: dict[str, str], since: float, limit: float) -> float:
    while any(holder(p) is not None for p in paths.values()) and time.monotonic() - since < limit:
        time.sleep(0.005)
    return time.monotonic()


def _mechanisms(paths: dict[str, str]) -> dict[str, dict[int, str]]:
    """Per robot and servo: what made it safe, read back through the vendor SDKs."""
    out: dict[str, dict[int, str]] = {}
    for name, path in paths.items():
        robot = load_robot(name)
        ids = [j.id for j in robot.joints]
        dxl = robot.bus.protocol == "dynamixel2"
        regs = sdk_registers(robot.bus.protocol, path, ids, ["torque_enable"] + (["bus_watchdog"] if dxl else []))
        out[name] = {}
        for i, r in regs.items():
            if r["torque_enable"] == 0:
                out[name][i] = "torque off"
            elif dxl and r.get("bus_watchdog") == -1:
                out[name][i] = "Bus Watchdog tripped (stopped, goals refused)"
            else:
                out[name][i] = f"UNSAFE: {r}"
    return out


def test_sigkill_of_play_mid_motion_leaves_no_servo_driving(tmp_path):
    traj, tele = _long_trajectory(tmp_path), tmp_path / "run.jsonl"
    with emulate_processes(ROBOT_NAMES, "--realtime") as paths:
        play = dyadbot_cli("play", str(traj), "--force", "--quiet", *TOLERANT, "--telemetry", str(tele),
                           *_ports(paths))
        try:
            _wait_streaming(tele, play)
            bus_pid = _bus_process(paths, play.pid)
            t_kill = time.monotonic()
            play.kill()  # SIGKILL: no handler, no cleanup in play itself
            play.wait()
            t_free = _wait_free(paths, t_kill, 1.0)  # its bus process stopped the robots and left
            mechanisms = _mechanisms(paths)
            t_read = time.monotonic()
        finally:
            if play.poll() is None:
                play.kill()
        _, err = play.communicate(timeout=10)  # the bus process writes to play's stderr
    print(f"\nSIGKILL of play: ports free after {t_free - t_kill:.3f} s, read back by "
          f"{t_read - t_kill:.3f} s (bus process pid {bus_pid})")
    for name, per_servo in mechanisms.items():
        for i, how in per_servo.items():
            print(f"  {name} servo {i:2d}: {how}")
    assert t_free - t_kill < 1.0, f"the bus process still held the ports {t_free - t_kill:.2f} s after SIGKILL"
    for name, per_servo in mechanisms.items():
        robot = load_robot(name)
        assert len(per_servo) == len(robot.joints)
        bad = {i: h for i, h in per_servo.items() if h.startswith("UNSAFE")}
        assert not bad, f"{name}: {bad}"
        if robot.bus.protocol == "feetech_sts":
            assert set(per_servo.values()) == {"torque off"}  # Feetech has no watchdog: only torque off
    assert f"the process that fed it (pid {play.pid}) closed its connection" in err, err
    assert "desk-dxl: stopped (hold), torque off on 11/11 servos" in err, err
    assert "desk-sts: stopped (hold), torque off on 8/8 servos" in err, err


def test_sigkill_of_the_bus_process_makes_play_turn_torque_off_itself(tmp_path):
    traj, tele = _long_trajectory(tmp_path), tmp_path / "run.jsonl"
    with emulate_processes(ROBOT_NAMES, "--realtime") as paths:
        play = dyadbot_cli("play", str(traj), "--force", "--quiet", *TOLERANT, "--telemetry", str(tele),
                           *_ports(paths))
        try:
            _wait_streaming(tele, play)
            bus_pid = _bus_process(paths, play.pid)
            t_kill = time.monotonic()
            os.kill(bus_pid, signal.SIGKILL)
            _, err = play.communicate(timeout=30)
            t_exit = time.monotonic()
        finally:
            if play.poll() is None:
                play.kill()
        mechanisms = _mechanisms(paths)
        watchdogs = sdk_registers("dynamixel2", paths["desk-dxl"], range(1, 12), ["bus_watchdog"])
    assert play.returncode == 1, err
    lines = [x for x in err.strip().splitlines() if x.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert (f"the bus process (pid {bus_pid}) was killed by SIGKILL; this process took over the ports and "
            "turned torque off (desk-dxl 11/11, desk-sts 8/8 servos confirmed)") in lines[0]
    # play had turned every servo off before it even exited (Feetech included: no watchdog there)
    assert t_exit - t_kill < 1.0, f"play exited {t_exit - t_kill:.2f} s after its bus process was killed"
    for name, per_servo in mechanisms.items():
        assert set(per_servo.values()) == {"torque off"}, (name, per_servo)
    assert {r["bus_watchdog"] for r in watchdogs.values()} == {0}  # cleared, as after a normal stop


def test_sigkill_of_both_processes_trips_the_dynamixel_bus_watchdog(tmp_path):
    """Nothing of dyadbot is left: the servos stop on their own (Dynamixel only — Feetech STS
    has no such register; docs/hardware.md says what that leaves unprotected)."""
    traj, tele = _long_trajectory(tmp_path, ("desk-dxl",)), tmp_path / "run.jsonl"
    with emulate_processes(["desk-dxl"], "--realtime") as paths:
        path = paths["desk-dxl"]
        play = dyadbot_cli("play", str(traj), "--force", "--quiet", *TOLERANT, "--telemetry", str(tele),
                           *_ports(paths))
        try:
            _wait_streaming(tele, play)
            bus_pid = _bus_process(paths, play.pid)
            t_kill = time.monotonic()
            os.kill(bus_pid, signal.SIGKILL)
            play.kill()
            play.wait()
            _wait_free(paths, t_kill, 1.0)
        finally:
            if play.poll() is None:
                play.kill()
        # any packet before the watchdog's 0.5 s would feed it: look at 0.7 s
        time.sleep(max(0.0, t_kill + 0.7 - time.monotonic()))
        ids = list(range(1, 12))
        first = sdk_registers("dynamixel2", path, ids, ["bus_watchdog", "torque_enable", "present_position"])
        t_read = time.monotonic()
        time.sleep(0.1)
        again = sdk_registers("dynamixel2", path, ids, ["present_position", "goal_position"])
        import dynamixel_sdk as dxl

        port, ph = dxl.PortHandler(path), dxl.PacketHandler(2.0)
        assert port.openPort() and port.setBaudRate(1_000_000)
        try:
            result, error = ph.write4ByteTxRx(port, 6, 116, again[6]["goal_position"] + 300)
        finally:
            port.closePort()
    print(f"\nSIGKILL of play and its bus process: read back {t_read - t_kill:.3f} s later")
    for i in ids:
        print(f"  desk-dxl servo {i:2d}: register 98 = {first[i]['bus_watchdog']}, torque "
              f"{first[i]['torque_enable']} — Bus Watchdog tripped (stopped, goals refused)")
    assert t_read - t_kill < 1.0
    assert all(r["bus_watchdog"] == -1 for r in first.values()), first
    assert all(first[i]["present_position"] == again[i]["present_position"] for i in ids)  # stopped
    assert result == dxl.COMM_SUCCESS and error == dxl.ERRNUM_DATA_RANGE  # and refuses new goals


def test_a_second_process_on_a_port_is_refused_naming_the_holder(tmp_path):
    rs = robots()
    traj = _long_trajectory(tmp_path, seconds=60.0)
    wav = REPO / "dyadbot" / "examples" / "conversation.wav"
    with emulators(rs) as emus:
        paths = {n: e.path for n, e in emus.items()}
        play = dyadbot_cli("play", str(traj), "--force", "--quiet", *TOLERANT, *_ports(paths))
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not all(
                    len(s.logs.goals) > 20 for e in emus.values() for s in e.servos.values()):
                time.sleep(0.05)
            bus_pid = _bus_process(paths, play.pid)
            dxl, sts = paths["desk-dxl"], paths["desk-sts"]
            others = {
                "play": dyadbot_cli("play", str(traj), "--force", "--quiet", *_ports(paths)),
                "scan": dyadbot_cli("scan", "--port", sts, "--ids", "1-3", "--quiet"),
                "record": dyadbot_cli("record", "--robot", "desk-sts", "--port", sts, "-o",
                                      str(tmp_path / "rec.npz"), "--duration", "1", "--quiet"),
                "calibrate": dyadbot_cli("calibrate", "--robot", "desk-dxl", "--port", dxl, "--yes",
                                         "--output", str(tmp_path / "cal.json")),
                "live": dyadbot_cli("live", "--input-file", str(wav), "--quiet", "--duration", "1",
                                    *_ports(paths)),
            }
            outcomes = {k: (p.wait(timeout=120), p.stderr.read()) for k, p in others.items()}
            assert play.poll() is None  # still playing, untouched
            play.send_signal(signal.SIGINT)
            rc = play.wait(timeout=60)
            _, play_err = play.communicate()
        finally:
            for p in [play, *locals().get("others", {}).values()]:
                if p.poll() is None:
                    p.kill()
        for name, emu in emus.items():
            assert not any(torque_states(emu).values()), name
    for what, (code, err) in outcomes.items():
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "Traceback" not in err, (what, code, err)
        assert lines[0].startswith("error: serial port /dev/") and "is in use by `dyadbot play" in lines[0], lines
        assert f"(pid {play.pid}, its bus process pid {bus_pid})" in lines[0], lines
        assert f"kill {play.pid}" in lines[0]
    assert not (tmp_path / "rec.npz").exists() and not (tmp_path / "cal.json").exists()
    # the first play never noticed: nothing else reached its buses, no fault, until Ctrl-C
    assert rc == 130 and play_err.strip().splitlines()[-1].startswith("stopped: interrupted (Ctrl-C)"), play_err


@pytest.mark.parametrize("sig, line", [(signal.SIGINT, "stopped: interrupted (Ctrl-C); torque is off"),
                                       (signal.SIGTERM, "stopped: terminated (SIGTERM); torque is off")])
def test_sigint_and_sigterm_make_every_servo_safe_within_half_a_second(tmp_path, sig, line):
    rs = robots()
    traj = _long_trajectory(tmp_path, seconds=10.0)
    with emulators(rs) as emus:
        play = dyadbot_cli("play", str(traj), "--force", "--quiet", *TOLERANT,
                           *_ports({n: e.path for n, e in emus.items()}))
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not all(
                    len(s.logs.goals) > 100 for e in emus.values() for s in e.servos.values()):
                time.sleep(0.02)
            t_sig = time.monotonic()
            play.send_signal(sig)
            _, err = play.communicate(timeout=30)
        finally:
            if play.poll() is None:
                play.kill()
        offs = {name: max(min(t for t, v in s.logs.torque if v == 0 and t >= t_sig) for s in e.servos.values())
                for name, e in emus.items()}
    print(f"\n{sig.name} → torque off on every servo: " + ", ".join(f"{n} {v - t_sig:.3f} s" for n, v in offs.items()))
    assert play.returncode == 130, err
    assert err.strip().splitlines()[-1] == line, err
    for name, t in offs.items():
        assert t - t_sig <= 0.5, f"{name}: torque off {t - t_sig:.3f} s after {sig.name} (target ≤ 0.5 s)"


@pytest.mark.parametrize("where", ["a folder", "a read-only place"])
def test_a_telemetry_file_that_cannot_be_written_is_refused_before_arming(tmp_path, capsys, where):
    robot = load_robot("desk-dxl")
    traj = tmp_path / "t.npz"
    gentle_trajectory([robot], seconds=0.5).save(traj)
    bad = str(tmp_path) if where == "a folder" else "/sys/dyadbot-telemetry.jsonl"
    with emulators([robot]) as emus:
        emu = emus["desk-dxl"]
        rc = main(["play", str(traj), "--port", f"desk-dxl={emu.path}", "--force", "--telemetry", bad])
        for s in emu.servos.values():  # no servo was ever armed, or even given a goal
            assert not s.logs.goals and not s.logs.torque and not s.torque, s.id
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: --telemetry {bad}: cannot write it"), err


def test_lock_file_names_the_holder_and_is_free_when_it_dies(tmp_path):
    """The lock is the kernel's (flock): a holder that dies leaves nothing stale behind."""
    import subprocess
    import sys

    with emulators([load_robot("desk-sts")]) as emus:
        path = emus["desk-sts"].path
        code = ("import sys, time\nfrom dyadbot.bus.portlock import PortLock\nPortLock.acquire(sys.argv[1])\n"
                "print('locked', flush=True)\ntime.sleep(60)")
        p = subprocess.Popen([sys.executable, "-c", code, path], stdout=subprocess.PIPE, text=True, cwd=REPO)
        try:
            assert p.stdout.readline().strip() == "locked"
            info = holder(path)
            assert info["pid"] == p.pid and info["port"] == path and "python" in info["command"]
            json.dumps(info)
        finally:
            p.kill()
            p.wait()
        assert holder(path) is None
