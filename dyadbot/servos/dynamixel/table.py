"""Dynamixel X series control table (Protocol 2.0) and its Hardware Error Status bits."""

from __future__ import annotations

import math

from dyadbot.servos.control_table import TWOS_COMPLEMENT, ControlTable, Register

RPM = 2 * math.pi / 60.0

TABLE = ControlTable(
    family="Dynamixel X",
    protocol="dynamixel2",
    registers={
        "model_number": Register(0, 2, eeprom=True),
        "firmware": Register(6, 1, eeprom=True),
        "id": Register(7, 1, eeprom=True),
        "baud_rate": Register(8, 1, eeprom=True),
        "return_delay": Register(9, 1, eeprom=True),
        "torque_enable": Register(64, 1),
        "hardware_error": Register(70, 1),
        "bus_watchdog": Register(98, 1, TWOS_COMPLEMENT),  # 20 ms units; -1: it tripped
        "acceleration_cap": Register(108, 4),  # Profile Acceleration
        "velocity_cap": Register(112, 4),  # Profile Velocity
        "goal_position": Register(116, 4, TWOS_COMPLEMENT),
        "present_velocity": Register(128, 4, TWOS_COMPLEMENT),
        "present_position": Register(132, 4, TWOS_COMPLEMENT),
        "present_temperature": Register(146, 1),
    },
    baud_codes={0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
                6: 4_000_000},
    # XC330-M288 (1240, Reachy Mini's body servo): the X-series layout above, register for
    # register (model number 0, ID 7, baud rate 8 with codes 0-6, return delay 9, torque 64,
    # hardware error 70, Bus Watchdog 98, profile acceleration 108 / velocity 112 in the same
    # units, goal position 116, present velocity 128 / position 132, temperature 146): ROBOTIS
    # e-Manual, XC330-M288-T control table, https://emanual.robotis.com/docs/en/dxl/x/xc330-m288/
    models={1060: "XL430-W250", 1020: "XM430-W350", 1030: "XM430-W210", 1190: "XL330-M077",
            1200: "XL330-M288", 1240: "XC330-M288"},
    velocity_unit=0.229 * RPM,  # Profile Velocity: 0.229 rev/min per unit
    acceleration_unit=214.577 * 2 * math.pi / 3600.0,  # Profile Acceleration: 214.577 rev/min²
    velocity_cap_max=32767,
    acceleration_cap_max=32767,
    # rad/s, no-load speed at the highest rated voltage (e-Manual); robot.toml is checked against it
    extra={"no_load_speed": {1060: 61 * RPM, 1020: 46 * RPM, 1030: 77 * RPM, 1190: 383 * RPM,
                             1200: 103 * RPM, 1240: 97 * RPM}},  # XC330-M288: 97 rev/min at 6.0 V
)

# Hardware Error Status (70) bits, Dynamixel X e-Manual.
ERROR_BITS = {0x01: "input voltage error", 0x04: "overheating", 0x08: "motor encoder error",
              0x10: "electrical shock", 0x20: "overload"}
