"""The Dynamixel Bus Watchdog (address 98) in the emulator, byte for byte through the real
dynamixel_sdk, and how the streamer uses it: armed while streaming, cleared on a normal stop,
a trip left over from a killed run cleared (torque off first) before the next start."""

from __future__ import annotations

import time

import dynamixel_sdk as dxl
import numpy as np
from bus_fixtures import emulators, fast_options, gentle_trajectory, robots, torque_states

from dyadbot.bus.emulator import BusEmulator
from dyadbot.bus.play import play_trajectory

TORQUE, WATCHDOG, PROFILE_ACC, PROFILE_VEL, GOAL, PRESENT = 64, 98, 108, 112, 116, 132


def _open(path: str):
    port = dxl.PortHandler(path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    return port, dxl.PacketHandler(2.0)


def test_watchdog_trips_refuses_goals_and_clears_byte_for_byte():
    robot = robots()[0]
    with BusEmulator.for_robot(robot) as emu:
        port, ph = _open(emu.path)
        try:
            sid = 3
            assert ph.write4ByteTxRx(port, sid, PROFILE_VEL, 50)[:2] == (dxl.COMM_SUCCESS, 0)
            assert ph.write1ByteTxRx(port, sid, TORQUE, 1) == (dxl.COMM_SUCCESS, 0)
            assert ph.write1ByteTxRx(port, sid, WATCHDOG, 5) == (dxl.COMM_SUCCESS, 0)  # 5 × 20 ms
            start = ph.read4ByteTxRx(port, sid, PRESENT)[0]
            assert ph.write4ByteTxRx(port, sid, GOAL, start + 400) == (dxl.COMM_SUCCESS, 0)
            # packets keep coming faster than 100 ms: it runs
            for _ in range(4):
                time.sleep(0.05)
                assert ph.read1ByteTxRx(port, sid, WATCHDOG) == (5, dxl.COMM_SUCCESS, 0)
            moving = ph.read4ByteTxRx(port, sid, PRESENT)[0]
            assert moving != start
            time.sleep(0.2)  # silence for longer than 100 ms
            value, result, error = ph.read1ByteTxRx(port, sid, WATCHDOG)
            assert result == dxl.COMM_SUCCESS and value == 0xFF  # -1: Bus Watchdog Error
            stopped = ph.read4ByteTxRx(port, sid, PRESENT)[0]
            assert ph.read4ByteTxRx(port, sid, PROFILE_VEL)[0] == 0  # applied as 0
            assert ph.read4ByteTxRx(port, sid, PROFILE_ACC)[0] == 0
            assert ph.read1ByteTxRx(port, sid, TORQUE)[0] == 1  # it holds, torque on
            # a goal write is refused with a Data Range Error and changes nothing
            result, error = ph.write4ByteTxRx(port, sid, GOAL, start)
            assert result == dxl.COMM_SUCCESS and error == dxl.ERRNUM_DATA_RANGE, ph.getRxPacketError(error)
            assert "range" in ph.getRxPacketError(error).lower()
            assert ph.read4ByteTxRx(port, sid, GOAL)[0] == start + 400
            time.sleep(0.05)
            assert ph.read4ByteTxRx(port, sid, PRESENT)[0] == stopped  # stopped where it was
            # so is another watchdog value; only 0 clears it
            assert ph.write1ByteTxRx(port, sid, WATCHDOG, 5)[1] == dxl.ERRNUM_DATA_RANGE
            assert ph.write1ByteTxRx(port, sid, WATCHDOG, 0) == (dxl.COMM_SUCCESS, 0)
            assert ph.read1ByteTxRx(port, sid, WATCHDOG)[0] == 0
            assert ph.write4ByteTxRx(port, sid, GOAL, start) == (dxl.COMM_SUCCESS, 0)
            assert ph.read4ByteTxRx(port, sid, GOAL)[0] == start
            # other servos never had it set: they did not trip
            assert ph.read1ByteTxRx(port, 4, WATCHDOG)[0] == 0
            assert emu.servo(sid).logs.watchdog and not emu.servo(4).logs.watchdog
        finally:
            port.closePort()


def test_watchdog_sleeps_with_torque_off_and_sync_packets_feed_it():
    robot = robots()[0]
    with BusEmulator.for_robot(robot) as emu:
        port, ph = _open(emu.path)
        try:
            ids = [1, 2]
            for i in ids:
                ph.write1ByteTxRx(port, i, WATCHDOG, 3)  # 60 ms, torque off: not running
            time.sleep(0.15)
            assert [ph.read1ByteTxRx(port, i, WATCHDOG)[0] for i in ids] == [3, 3]
            for i in ids:
                ph.write1ByteTxRx(port, i, TORQUE, 1)
            reader = dxl.GroupSyncRead(port, ph, PRESENT, 4)
            for i in ids:
                reader.addParam(i)
            for _ in range(10):  # only sync reads for 0.3 s: they are instruction packets too
                time.sleep(0.03)
                assert reader.txRxPacket() == dxl.COMM_SUCCESS
            assert [ph.read1ByteTxRx(port, i, WATCHDOG)[0] for i in ids] == [3, 3]
        finally:
            port.closePort()


def test_streaming_arms_the_watchdog_and_a_normal_stop_clears_it():
    rs = robots()
    seen: dict[int, int] = {}
    with emulators(rs) as emus:
        dxl_emu = emus["desk-dxl"]

        def armed(_):
            time.sleep(0.3)
            seen.update({i: s.regs[WATCHDOG] for i, s in dxl_emu.servos.items()})
        opts = fast_options()
        opts.on_armed = armed
        report = play_trajectory(gentle_trajectory(rs, seconds=1.0), {n: e.path for n, e in emus.items()}, rs, opts)
        assert report.ok, report.fault
        assert set(seen.values()) == {25}  # 0.5 s while streaming
        assert all(s.regs[WATCHDOG] == 0 for s in dxl_emu.servos.values())  # cleared at the end
        assert not any(s.logs.watchdog for s in dxl_emu.servos.values())
        assert not any(torque_states(dxl_emu).values())


def test_a_trip_left_over_from_a_killed_run_is_cleared_before_the_next_start():
    rs = robots()[:1]
    with emulators(rs) as emus:
        emu = emus["desk-dxl"]
        s = emu.servo(6)
        now = time.monotonic()
        s.write(TORQUE, b"\x01", now)
        s.write(WATCHDOG, b"\x01", now)
        s.update(now + 0.1)  # tripped: torque on, goals refused
        assert s.watchdog_tripped and s.torque
        report = play_trajectory(gentle_trajectory(rs, seconds=0.6), {"desk-dxl": emu.path}, rs, fast_options())
        assert report.ok, report.fault
        assert any("Bus Watchdog had stopped them" in w and "servo 6" in w for w in report.warnings), report.warnings
        goals = np.array([g for _, g in s.logs.goals])
        assert len(goals) > 50 and not s.watchdog_tripped  # it took the goals of the run
        off_then_on = [v for _, v in s.logs.torque]
        assert off_then_on[:3] == [1, 0, 1] and off_then_on[-1] == 0
