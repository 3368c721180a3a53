"""Feetech STS3215 (SCS/STS protocol, `scservo_sdk` from feetech-servo-sdk): the vendor as
dyadbot sees it.

The PyPI SDK offers `PacketHandler(0)` (0 = little-endian words, as the STS series uses)
and the group sync classes, but no `sms_sts` convenience class, so everything goes through
the generic packet handler.
"""

from __future__ import annotations

from dyadbot.servos.base import PacketSizes, ServoQuirks, Vendor
from dyadbot.servos.feetech.frames import FRAMING
from dyadbot.servos.feetech.table import ERROR_BITS, TABLE

VENDOR = Vendor(
    protocol=TABLE.protocol,
    table=TABLE,
    framing=FRAMING,
    sdk_module="scservo_sdk",
    packet_handler_arg=0,
    # FF FF ID LEN INST ... CHK = 6; status FF FF ID LEN ERR ... CHK = 6.
    packets=PacketSizes(instruction_overhead=6, status_overhead=6, sync_header=2),
    broadcast_ping=False,
    health_register="status",
    error_bits=ERROR_BITS,
    alert_bit=0,
    eeprom_lock_register="lock",
    # a ping's reply carries nothing, writes are always acknowledged with 0, no Reboot
    servo=ServoQuirks(factory_return_delay=0),
)
