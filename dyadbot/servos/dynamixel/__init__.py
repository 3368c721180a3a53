"""Dynamixel X series over Protocol 2.0 (`dynamixel_sdk`): the vendor as dyadbot sees it."""

from __future__ import annotations

from dyadbot.servos.base import PacketSizes, ServoQuirks, Vendor
from dyadbot.servos.dynamixel.frames import FRAMING
from dyadbot.servos.dynamixel.table import ERROR_BITS, TABLE

ACCESS_ERROR = 7  # Protocol 2.0 error number: access error (e.g. EEPROM with torque on)
DATA_RANGE_ERROR = 4  # Protocol 2.0 error number: data range error
INSTRUCTION_ERROR = 2  # Protocol 2.0 error number: instruction error

VENDOR = Vendor(
    protocol=TABLE.protocol,
    table=TABLE,
    framing=FRAMING,
    sdk_module="dynamixel_sdk",
    packet_handler_arg=2.0,
    # FF FF FD 00 ID LEN_L LEN_H INST ... CRC_L CRC_H = 10; status adds the error byte.
    packets=PacketSizes(instruction_overhead=10, status_overhead=11, sync_header=4),
    broadcast_ping=True,
    health_register="hardware_error",
    error_bits=ERROR_BITS,
    alert_bit=0x80,
    eeprom_lock_register=None,
    servo=ServoQuirks(
        factory_return_delay=250,  # 500 µs out of the box
        ping_reply=("model_number", "firmware"),
        reboot=True,
        instruction_error=INSTRUCTION_ERROR,
        eeprom_torque_error=ACCESS_ERROR,
        # Goal PWM/Current/Velocity 100-107 and Goal Position 116-119 (e-Manual, Bus Watchdog)
        watchdog_goal_ranges=((100, 108), (116, 120)),
        watchdog_error=DATA_RANGE_ERROR,
    ),
    bus_watchdog="bus_watchdog",
)
