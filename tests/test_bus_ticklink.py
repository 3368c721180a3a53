"""The control tick's fast path (`TickLink`) against the real SDKs: the same bytes out, the
same verdict on every reply, and streams that end the same way through either."""

from __future__ import annotations

import contextlib
import os
import select
import tty

import numpy as np
import pytest
from bus_fixtures import (
    assert_goals_safe,
    emulators,
    fast_options,
    gentle_trajectory,
    goal_ticks,
    robots,
)

from dyadbot.bus.driver import ServoBus
from dyadbot.bus.joints import JointMap
from dyadbot.bus.play import play_trajectory
from dyadbot.bus.ticklink import TickLink
from dyadbot.servos.dynamixel import frames as frames_dynamixel
from dyadbot.servos.registry import protocols, vendor_for

PROTOCOLS = protocols()  # every shipped vendor


@contextlib.contextmanager
def raw_bus(protocol: str):
    """A ServoBus on a bare pty: whatever it writes is read back from the master side."""
    master, slave = os.openpty()
    tty.setraw(slave)
    bus = ServoBus(vendor_for(protocol), os.ttyname(slave), 1_000_000, timeout_ms=2.0).open()
    try:
        yield bus, master
    finally:
        bus.close()
        os.close(master)
        os.close(slave)


def written(master: int) -> bytes:
    out = b""
    while select.select([master], [], [], 0.05)[0]:
        out += os.read(master, 4096)
    return out


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_tick_packets_are_the_sdks_bytes(protocol):
    ids = [1, 2, 3, 7, 11]
    rng = np.random.default_rng(3)
    values = [list(rng.integers(0, 4096, len(ids))) for _ in range(20)] + [[-5, 0, 4095, -2048, 17]]
    with raw_bus(protocol) as (bus, master):
        link = TickLink(bus, ids)
        for v in values:
            bus.sync_write("goal_position", dict(zip(ids, (int(x) for x in v), strict=True)))
            assert written(master) == link.goal_packet([int(x) for x in v])
        assert bus.sync_read("present_position", ids) is None  # nobody answers
        assert written(master) == link.read_request
        if protocol == "dynamixel2":
            # FF FF FD inside the parameters (never from real positions, which stay within
            # 0..4095): TickLink stuffs them as Protocol 2.0 says; dynamixel_sdk 3.x drops the
            # result of its own addStuffing and sends them unstuffed. Both carry the same values.
            v = [0x00FDFFFF, 0x0000FFFF, 0xFD, -3, 0x00FDFFFF]
            bus.sync_write("goal_position", dict(zip(ids, v, strict=True)))
            sdk = frames_dynamixel.parse_instructions(bytearray(written(master)))
            fast = frames_dynamixel.parse_instructions(bytearray(link.goal_packet(v)))
            assert len(sdk) == len(fast) == 1 and sdk[0].params == fast[0].params
            assert fast[0].size == sdk[0].size + 2  # two stuffed bytes


def _reply(protocol: str, servo_id: int, value: int, error: int = 0) -> bytes:
    vendor = vendor_for(protocol)
    reg = vendor.table["present_position"]
    return vendor.framing.status_packet(servo_id, error, bytes(reg.to_bytes(value)))


def _scenarios(protocol: str, ids: list[int]) -> dict[str, bytes]:
    good = [_reply(protocol, i, 1000 + 10 * i) for i in ids]
    flagged = [_reply(protocol, i, 1000 + 10 * i, 0x20 if k == 1 else 0) for k, i in enumerate(ids)]
    corrupt = bytearray(good[1])
    corrupt[-2] ^= 0x10
    return {
        "good": b"".join(good),
        "negative": b"".join(_reply(protocol, i, -7 * i) for i in ids),
        "alarm": b"".join(flagged),
        "garbage first": b"\x00\x13\xff" + b"".join(good),
        "another id between": good[0] + _reply(protocol, 9, 5) + b"".join(good[1:]),
        "corrupt": b"".join(good[:1]) + bytes(corrupt) + b"".join(good[2:]),
        "missing": b"".join(good[:1] + good[2:]),
        "short": good[0] + good[1][:-3],
        "silent": b"",
    } | ({"stuffed": b"".join(_reply(protocol, i, 0x00FDFFFF) for i in ids)}
         if protocol == "dynamixel2" else {})


def _verdicts(bus) -> np.ndarray:
    return np.array([bus.counters.timeouts, bus.counters.corrupt])


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_tick_replies_get_the_sdks_verdict(protocol):
    ids = [1, 2, 3]
    with raw_bus(protocol) as (bus, master):
        link = TickLink(bus, ids)
        for name, replies in _scenarios(protocol, ids).items():
            def answer(replies=replies):
                os.write(master, replies)
            before = _verdicts(bus)
            sdk = bus.sync_read("present_position", ids, answer)
            sdk_errors = dict(bus.last_errors) if sdk is not None else None
            sdk_counted = _verdicts(bus) - before
            written(master)
            sent = link.send(link.read_request)
            answer()
            fast = link.receive(sent)
            written(master)
            assert (None if fast is None else dict(zip(ids, fast, strict=True))) == sdk, name
            # a missing reply is a timeout and a mangled one corrupt, on both paths
            assert (_verdicts(bus) - before - sdk_counted).tolist() == sdk_counted.tolist(), name
            if sdk is not None:
                assert link.errors == sdk_errors, name
        assert bus.counters.transactions > 0


@pytest.mark.parametrize("sdk_tick", [False, True])
def test_streams_end_alike_through_the_sdk_or_the_fast_path(sdk_tick):
    rs = robots()
    rate = 200.0
    with emulators(rs) as emus:
        report = play_trajectory(gentle_trajectory(rs), {n: e.path for n, e in emus.items()}, rs,
                                 fast_options(rate, keep_commands=True, sdk_tick=sdk_tick))
        assert report.ok, report.fault
        for r in rs:
            res, jm = report.robots[r.name], JointMap.build(r)
            goals = goal_ticks(emus[r.name], r)
            assert_goals_safe(goals, r, rate)
            # every goal that arrived is exactly the commanded position in ticks
            expected = np.array([list(jm.to_ticks(c).values()) for c in res.commands])
            np.testing.assert_array_equal(goals[1:], expected)
            assert res.completed and sorted(res.torque_off) == sorted(j.id for j in r.joints)
