"""Wire formats, control tables, and the emulator answering the real vendor SDKs on a pty."""

from __future__ import annotations

import os
import time

import dynamixel_sdk
import numpy as np
import pytest
import scservo_sdk
from bus_fixtures import robots

from dyadbot.bus.budget import tick_bytes, wire_limit_hz
from dyadbot.bus.driver import ServoBus
from dyadbot.bus.emulator import BusEmulator
from dyadbot.servos.control_table import SIGN_MAGNITUDE, TWOS_COMPLEMENT, Register
from dyadbot.servos.dynamixel import frames as frames_dynamixel
from dyadbot.servos.feetech import frames as frames_feetech
from dyadbot.servos.registry import vendor_for

PING_ID1 = bytes.fromhex("fffffd0001030001194e")  # DESIGN.md: the SDK's ping of id 1


def test_dynamixel_crc_and_stuffing_match_the_sdk():
    assert frames_dynamixel.crc16(PING_ID1[:-2]) == 0x4E19
    ph = dynamixel_sdk.PacketHandler(2.0)
    rng = np.random.default_rng(1)
    for _ in range(300):
        body = bytes(rng.choice([0x00, 0x01, 0xFD, 0xFF], size=int(rng.integers(1, 16))).tolist())
        packet = [0xFF, 0xFF, 0xFD, 0x00, 0x01, len(body) + 2, 0x00, *body, 0, 0]
        stuffed = ph.addStuffing(list(packet))
        n = stuffed[5] | (stuffed[6] << 8)
        assert bytes(stuffed[7:7 + n - 2]) == frames_dynamixel.stuff(body)
        assert frames_dynamixel.unstuff(frames_dynamixel.stuff(body)) == body
        status = list(frames_dynamixel.status_packet(3, 0, body))
        assert ph.updateCRC(0, status, len(status) - 2) == status[-2] | (status[-1] << 8)


def test_parsers_skip_garbage_and_keep_partial_packets():
    buf = bytearray(b"\x00\xff\x13" + PING_ID1 + PING_ID1[:5])
    found = frames_dynamixel.parse_instructions(buf)
    assert [(i.servo_id, i.instruction) for i in found] == [(1, 1)]
    assert bytes(buf) == PING_ID1[:5]
    sts_ping = bytes([0xFF, 0xFF, 0x02, 0x02, 0x01, frames_feetech.checksum([0x02, 0x02, 0x01])])
    buf = bytearray(PING_ID1 + sts_ping)  # a Dynamixel packet is garbage to a Feetech bus
    assert [(i.servo_id, i.instruction) for i in frames_feetech.parse_instructions(buf)] == [(2, 1)]
    corrupt = bytearray(sts_ping)
    corrupt[-1] ^= 0x10
    assert frames_feetech.parse_instructions(corrupt) == []


def test_register_encodings():
    pos = Register(56, 2, SIGN_MAGNITUDE)
    assert pos.encode(-100) == 0x8000 | 100 and pos.decode(0x8000 | 100) == -100
    assert pos.decode(scservo_sdk.SCS_TOSCS(-1234, 15)) == -1234
    assert pos.from_bytes(pos.to_bytes(2047)) == 2047
    dxl = Register(132, 4, TWOS_COMPLEMENT)
    assert dxl.decode(0xFFFFFFFF) == -1 and dxl.from_bytes(dxl.to_bytes(-5)) == -5
    with pytest.raises(ValueError):
        Register(64, 1).encode(-1)


@pytest.mark.parametrize("protocol", ["dynamixel2", "feetech_sts"])
def test_real_sdk_pings_reads_and_syncs_through_the_emulator(protocol):
    robot = next(r for r in robots() if r.bus.protocol == protocol)
    ids = [j.id for j in robot.joints]
    with BusEmulator.for_robot(robot) as emu:
        assert os.path.exists(emu.path)
        bus = ServoBus(vendor_for(protocol), emu.path, robot.bus.baudrate, timeout_ms=3).open()
        try:
            assert [bus.ping(i) for i in ids] == [robot.servo.model_number] * len(ids)
            assert bus.ping(99, attempts=1) is None
            if protocol == "dynamixel2":
                assert bus.broadcast_ping() == {i: robot.servo.model_number for i in ids}
            goals = {i: 1500 + 10 * i for i in ids}
            assert bus.sync_write("goal_position", goals)
            bus.ping(ids[0])  # a round trip: the emulator has handled everything sent before
            assert {i: emu.servo(i).get("goal_position") for i in ids} == goals
            assert bus.write(ids[0], "torque_enable", 1) == (True, 0)
            present = bus.sync_read("present_position", ids)
            assert present is not None and set(present) == set(ids)
            value, error = bus.read(ids[0], "torque_enable")
            assert (value, error) == (1, 0)
            # a negative goal travels sign-magnitude (Feetech) or two's complement (Dynamixel)
            assert bus.sync_write("goal_position", {ids[1]: -7})
            bus.ping(ids[0])
            assert emu.servo(ids[1]).get("goal_position") == -7
        finally:
            bus.close()


def test_dynamixel_eeprom_needs_torque_off():
    robot = robots()[0]
    with BusEmulator.for_robot(robot) as emu:
        bus = ServoBus(vendor_for("dynamixel2"), emu.path, 1_000_000, timeout_ms=3).open()
        try:
            bus.write(1, "torque_enable", 1)
            ok, error = bus.write(1, "return_delay", 0)
            assert ok and error == 7  # access error, as the real servo answers
            bus.write(1, "torque_enable", 0)
            assert bus.write_eeprom(1, "return_delay", 0)
            assert emu.servo(1).get("return_delay") == 0
        finally:
            bus.close()


def test_servos_ignore_a_port_at_another_baud_rate():
    robot = robots()[1]
    with BusEmulator.for_robot(robot) as emu:
        bus = ServoBus(vendor_for("feetech_sts"), emu.path, 500_000, timeout_ms=3).open()
        try:
            assert bus.ping(1, attempts=1) is None
            assert bus.set_baudrate(1_000_000) and bus.ping(1) == 777
        finally:
            bus.close()
        assert emu.stats.ignored_baud >= 1


def test_emulator_wire_timing_delays_replies_by_their_bytes():
    robot = robots()[0]
    ids = [j.id for j in robot.joints]
    wire_time = (14 + len(ids) + len(ids) * 15) * 10 / 57_600
    for wire in (False, True):
        with BusEmulator.for_robot(robot, wire_timing=wire) as emu:
            bus = ServoBus(vendor_for("dynamixel2"), emu.path, 57_600, timeout_ms=20)
            for s in emu.servos.values():
                s.regs[8] = 1  # servos at 57600 baud
                s.regs[9] = 0  # no return delay
            bus.open()
            try:
                reads = []
                for _ in range(10):
                    t0 = time.perf_counter()
                    assert bus.sync_read("present_position", ids) is not None
                    reads.append(time.perf_counter() - t0)
            finally:
                bus.close()  # a failed assert must not leave the port locked for later tests
        # the fastest read: a busy machine only ever makes reads slower
        if wire:
            assert min(reads) >= 0.95 * wire_time
        else:
            assert min(reads) < wire_time


def test_wire_budget_from_packet_sizes():
    dxl, sts = vendor_for("dynamixel2"), vendor_for("feetech_sts")
    # Dynamixel, 11 servos: sync write 14 + 11·(1+4), sync read 14 + 11, 11 replies of 11 + 4
    assert tick_bytes(dxl, 11) == 69 + 25 + 165
    assert tick_bytes(dxl, 11, health_every=2) == 69 + 25 + 165 + (14 + 12) / 2
    # Feetech, 8 servos: sync write 8 + 8·(1+2), sync read 8 + 8, 8 replies of 6 + 2
    assert tick_bytes(sts, 8) == 32 + 16 + 64
    assert wire_limit_hz(dxl, 11, 1_000_000) == pytest.approx(1e6 / 10 / 259)


def test_the_xc330_m288_is_known_by_its_model_number():
    """Reachy Mini's body servo (model number 1240) has the X-series layout: `scan` names it,
    and a robot.toml that declares it is held to its data sheet's no-load speed."""
    from dataclasses import replace

    from dyadbot.bus.scan import scan_port
    from dyadbot.errors import RobotDescriptionError
    from dyadbot.robot import load_robot
    from dyadbot.robot_servo import check_servo
    from dyadbot.servos.dynamixel.table import RPM, TABLE

    assert TABLE.model_name(1240) == "XC330-M288"
    robot = load_robot("desk-dxl")
    with BusEmulator.for_robot(robot, model_number=1240, missing_ids=[j.id for j in robot.joints[1:]]) as emu:
        found = scan_port(emu.path, ("dynamixel2",), [robot.bus.baudrate])
    assert [(f.servo_id, f.model_number, f.model) for f in found] == [(robot.joints[0].id, 1240, "XC330-M288")]
    xc330 = replace(robot.servo, model="XC330-M288", model_number=1240, no_load_speed=97 * RPM)
    check_servo(replace(robot, servo=xc330))  # the data sheet's figure: fine
    with pytest.raises(RobotDescriptionError, match="above the XC330-M288 data sheet's 10.16 rad/s"):
        check_servo(replace(robot, servo=replace(xc330, no_load_speed=12.0)))
