"""Feetech STS3215 control table (SCS/STS protocol) and its status error bits.

Positions use sign-magnitude with the sign in bit 15.
"""

from __future__ import annotations

import math

from dyadbot.servos.control_table import SIGN_MAGNITUDE, ControlTable, Register

STEP = 2 * math.pi / 4096  # rad per encoder step

TABLE = ControlTable(
    family="Feetech STS",
    protocol="feetech_sts",
    registers={
        "firmware": Register(0, 1, eeprom=True),
        "model_number": Register(3, 2, eeprom=True),
        "id": Register(5, 1, eeprom=True),
        "baud_rate": Register(6, 1, eeprom=True),
        "return_delay": Register(7, 1, eeprom=True),
        "torque_enable": Register(40, 1),
        "acceleration_cap": Register(41, 1),  # Acceleration, 100 step/s² per unit
        "goal_position": Register(42, 2, SIGN_MAGNITUDE),
        "goal_time": Register(44, 2),
        "velocity_cap": Register(46, 2),  # Goal Speed, step/s
        "lock": Register(55, 1),
        "present_position": Register(56, 2, SIGN_MAGNITUDE),
        "present_velocity": Register(58, 2, SIGN_MAGNITUDE),
        "present_load": Register(60, 2, SIGN_MAGNITUDE),
        "present_voltage": Register(62, 1),
        "present_temperature": Register(63, 1),
        "status": Register(65, 1),
    },
    baud_codes={0: 1_000_000, 1: 500_000, 2: 250_000, 3: 128_000, 4: 115_200, 6: 57_600,
                7: 38_400},
    models={777: "STS3215"},
    velocity_unit=STEP,
    acceleration_unit=100 * STEP,
    velocity_cap_max=32767,
    acceleration_cap_max=254,
    extra={"no_load_speed": {777: (math.pi / 3) / 0.222}},  # rad/s: 0.222 s per 60° (data sheet)
)

# Status error byte / Status register (65) bits.
ERROR_BITS = {0x01: "input voltage error", 0x02: "angle sensor error", 0x04: "overheating",
              0x08: "over-current", 0x20: "overload"}
