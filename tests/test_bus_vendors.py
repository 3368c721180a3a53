"""The servo-vendor registry: it lists exactly the shipped vendors, and an unknown protocol is
an error on the host side and in the emulator, never some vendor's branch."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pytest

import dyadbot.bus
from dyadbot.bus.connect import open_robot
from dyadbot.bus.emulator import BusEmulator
from dyadbot.bus.scan import scan_port
from dyadbot.errors import InputError
from dyadbot.robot import load_robot
from dyadbot.robot_servo import servo_table
from dyadbot.servos.registry import VENDORS, UnknownProtocolError, protocols, vendor_for

SHIPPED = ("dynamixel2", "feetech_sts")
KNOWN = f"use one of {', '.join(SHIPPED)}$"


def _can_robot():
    robot = load_robot("desk-sts")
    return replace(robot, bus=replace(robot.bus, protocol="can"))


def test_the_registry_lists_exactly_the_shipped_vendors():
    assert protocols() == tuple(VENDORS) == SHIPPED
    for name in SHIPPED:
        vendor = vendor_for(name)
        assert vendor.protocol == vendor.table.protocol == name
        assert vendor.health_register in vendor.table.registers
        assert vendor.sdk.COMM_SUCCESS == 0  # its SDK imports on first use


def test_an_unknown_protocol_is_bad_input_naming_the_known_ones():
    with pytest.raises(UnknownProtocolError, match=r"unknown bus protocol 'can'; " + KNOWN):
        vendor_for("can")
    assert issubclass(UnknownProtocolError, InputError)  # bad input: one line, exit code 2


def test_the_host_side_refuses_an_unknown_protocol_before_opening_a_port():
    with pytest.raises(UnknownProtocolError, match=KNOWN):
        open_robot(_can_robot(), "/dev/no-such-port", calibration=None)
    with pytest.raises(UnknownProtocolError, match=KNOWN):
        scan_port("/dev/no-such-port", ("dynamixel3",))
    with pytest.raises(UnknownProtocolError, match=KNOWN):
        servo_table("can")


def test_the_emulator_refuses_an_unknown_protocol():
    with pytest.raises(UnknownProtocolError, match=KNOWN):
        BusEmulator("can", [])
    with pytest.raises(UnknownProtocolError, match=KNOWN):
        BusEmulator.for_robot(_can_robot())


def test_only_the_vendor_packages_name_a_protocol():
    """No `protocol == ...` branch in the bus: it asks the registry (`dyadbot/servos/`)."""
    bus = Path(dyadbot.bus.__file__).parent
    for path in sorted(bus.rglob("*.py")):
        text = path.read_text()
        assert not [p for p in SHIPPED if f'"{p}"' in text or f"'{p}'" in text], path


def test_scan_offers_every_shipped_protocol():
    """The CLI's choices are the registry's (dyadbot.servos, already loaded with the robot
    descriptions; building the parser imports no bus code)."""
    from dyadbot.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    option = next(a for a in sub.choices["scan"]._actions if a.dest == "protocol")
    assert tuple(option.choices) == ("all", *protocols())
