"""The bus process's status carries each robot's present positions: what the control loop's
last good read measured (no extra bus traffic), not the command; when reads fail, the last
good read with its age growing, never a value made up. On the byte-level emulator, through
the bus process, as `dyadbot live` runs it."""

from __future__ import annotations

import time

import numpy as np
import pytest
from bus_fixtures import emulators, robots

from dyadbot.bus.joints import JointMap
from dyadbot.bus.live_play import LiveBuses, RemoteFeed
from dyadbot.bus.play import PlayOptions
from dyadbot.bus.present import PresentPositions, from_status, status_fields
from dyadbot.bus.streamer import StreamSettings
from dyadbot.live.idle import IdleMotion

HELD_OFFSET = 0.3  # rad off rest: where a hand holds desk-dxl's first joint
WAIT_S = 60.0  # polling limit for a busy machine; nothing asserts how long it took


def _wait(what: str, ready) -> object:
    """Poll `ready()` until it gives something truthy; fail naming `what` after WAIT_S."""
    deadline = time.monotonic() + WAIT_S
    while True:
        got = ready()
        if got:
            return got
        assert time.monotonic() < deadline, f"never: {what}"
        time.sleep(0.05)


def test_status_fields_say_when_nothing_was_read():
    assert status_fields(None, None, 1.0) == {"present": None, "present_age_s": None}
    assert from_status({"q": [0.0], "present": None, "present_age_s": None}) is None
    p = from_status({"present": [0.1, -0.2], "present_age_s": 0.25})
    assert isinstance(p, PresentPositions) and p.q.tolist() == [0.1, -0.2]
    assert p.fresh(0.3) and not p.fresh(0.2)


def test_the_status_carries_the_servos_present_positions_not_the_command():
    dxl, sts = rs = robots()
    held = dxl.joints[0]
    at = float(np.clip(held.rest + HELD_OFFSET, held.lower, held.upper))
    # the tracking watchdog would (rightly) stop a robot whose joint is held; off here
    opts = PlayOptions(settings=StreamSettings(min_move_s=0.3, settle_s=0.2, fault_after_s=30.0, tracking=False),
                       status=False, handle_signals=False, timeout_ms=3.0)
    with emulators(rs, positions=lambda r: {held.name: at} if r is dxl else None) as emus:
        emus[dxl.name].servo(held.id).held = True  # a hand holds it where it starts
        buses = LiveBuses(rs, {n: e.path for n, e in emus.items()}, opts)
        try:
            buses.open()
            buses.start({r.name: RemoteFeed(IdleMotion(r)) for r in rs}, status_every_s=0.03)

            def settled():
                q, p = buses.positions(), buses.present()
                if set(p) != {dxl.name, sts.name} or abs(q[dxl.name][0] - held.rest) > 0.05:
                    return None  # no read yet, or the start move still on its way to the idle pose
                free = np.abs(np.concatenate([(p[dxl.name].q - q[dxl.name])[1:], p[sts.name].q - q[sts.name]]))
                return (q, p) if free.max() < 0.02 else None
            q, p = _wait("the emulated servos reached the commanded idle pose", settled)
            jm = JointMap.build(dxl)
            measured = jm.to_radians({i: emus[dxl.name].servo(i).get("present_position") for i in jm.ids})
            # the held joint: where the servo is, 0.3 rad from where it is commanded
            assert p[dxl.name].q[0] == pytest.approx(measured[0], abs=2e-3)
            assert abs(p[dxl.name].q[0] - q[dxl.name][0]) > HELD_OFFSET - 0.06
            assert p[dxl.name].age_s >= 0.0

            # desk-sts's first servo stops answering: its reads fail, its report keeps the
            # last good read and says how old it is; desk-dxl is still read
            emus[sts.name].remove_servo(sts.joints[0].id)
            first = _wait("desk-sts's present positions grew old", lambda: (
                (x := buses.present()[sts.name]).age_s > 0.3 and x))
            later = _wait("a later report of desk-sts", lambda: (
                (x := buses.present()[sts.name]).age_s > first.age_s + 0.1 and x))
            assert np.array_equal(first.q, later.q)  # nothing new was made up
            assert buses.alive(), "a failing read stopped the run (fault_after_s is 30 s here)"
        finally:
            if buses.alive():
                buses.hold_and_wait("the test is done")
            buses.close()
