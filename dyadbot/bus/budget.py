"""Wire-time budget of one control tick, from packet sizes (8N1: 10 bits per byte).

Per tick the streamer sends one sync write of Goal Position and one sync read of Present
Position (request plus one status reply per servo; alarms ride on the replies' error bytes)
and, when `health_every` is set, one single-register health read every that many ticks.
Each reply also waits the servo's Return Delay Time.
"""

from __future__ import annotations

from dyadbot.servos.base import Vendor


def tick_bytes(vendor: Vendor, n_servos: int, health_every: int = 0) -> float:
    p, t = vendor.packets, vendor.table
    goal, present = t["goal_position"].size, t["present_position"].size
    health = t[vendor.health_register].size
    per_tick = p.sync_write(n_servos, goal) + p.sync_read_request(n_servos) + n_servos * p.status(present)
    if health_every:
        per_tick += (p.read_request() + p.status(health)) / health_every
    return per_tick


def wire_limit_hz(vendor: Vendor, n_servos: int, baudrate: int, health_every: int = 0,
                  return_delay_us: float = 0.0) -> float:
    """The highest tick rate the wire itself allows (no host or USB latency)."""
    replies = n_servos + (1.0 / health_every if health_every else 0.0)
    seconds = tick_bytes(vendor, n_servos, health_every) * 10.0 / baudrate + replies * return_delay_us * 1e-6
    return 1.0 / seconds
