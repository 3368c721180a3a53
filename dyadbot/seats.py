"""Seats: which robot of a run a `--port` (or any per-robot setting) means.

A trajectory's tracks are its seats, numbered in order from 0 (decision 5). A robot whose
name only one seat carries is keyed by that name (`desk-dxl`), as it always was; where two
seats carry the same name (two Reachy Minis facing each other) each is keyed `NAME@SEAT`
(`reachy-mini@0`, `reachy-mini@1`). `NAME@SEAT` is also accepted for a name that is unique.
Every per-robot table of a run (ports, settings, results, telemetry lines) uses these keys.
"""

from __future__ import annotations

from collections.abc import Sequence

SEAT_SEPARATOR = "@"  # robot names never contain it (dyadbot.robot_names)


def seat_keys(names: Sequence[str]) -> tuple[str, ...]:
    """The key of each seat: its robot's name, or `NAME@SEAT` where the name repeats."""
    names = [str(n) for n in names]
    return tuple(n if names.count(n) == 1 else f"{n}{SEAT_SEPARATOR}{i}" for i, n in enumerate(names))


def split_key(key: str) -> tuple[str, int | None]:
    """`reachy-mini@1` → ('reachy-mini', 1); `desk-dxl` → ('desk-dxl', None).

    Raises ValueError when the part after the separator is not a seat number."""
    name, sep, seat = key.partition(SEAT_SEPARATOR)
    if not sep:
        return key, None
    if not seat.isdigit():
        raise ValueError(f"{key!r}: the seat after {SEAT_SEPARATOR!r} must be a number (0 for the "
                         "first robot, 1 for the second)")
    return name, int(seat)


def seat_of(key: str, names: Sequence[str]) -> int:
    """The seat that `key` (a name or NAME@SEAT) names among `names`; ValueError, with the
    keys there are, when it names none or could mean two."""
    names = [str(n) for n in names]
    keys = seat_keys(names)
    if key in keys:
        return keys.index(key)
    name, seat = split_key(key)
    listing = ", ".join(f"{k} (seat {i})" for i, k in enumerate(keys))
    if seat is not None:
        if 0 <= seat < len(names) and names[seat] == name:
            return seat
        raise ValueError(f"{key!r} names no seat of this run; its seats are {listing}")
    if names.count(name) > 1:
        raise ValueError(f"{name!r} sits at seats {', '.join(str(i) for i, n in enumerate(names) if n == name)}; "
                         f"say which: {', '.join(k for k in keys if split_key(k)[0] == name)}")
    raise ValueError(f"{key!r} names no robot of this run; its seats are {listing}")
