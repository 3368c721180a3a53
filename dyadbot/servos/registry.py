"""`vendor_for(protocol)`: the servo vendors dyadbot ships, by robot.toml's `[bus] protocol`.

The one place that lists them; an unknown protocol is an `UnknownProtocolError` (bad input:
one line, exit code 2), never a fall-back to some vendor.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from dyadbot.errors import InputError
from dyadbot.servos import dynamixel, feetech
from dyadbot.servos.base import Vendor


class UnknownProtocolError(InputError):
    """A bus protocol no shipped servo vendor speaks (the message names those that exist)."""


VENDORS: Mapping[str, Vendor] = MappingProxyType(
    {v.protocol: v for v in (dynamixel.VENDOR, feetech.VENDOR)})


def protocols() -> tuple[str, ...]:
    """The known protocol names, in the order `scan` tries them."""
    return tuple(VENDORS)


def vendor_for(protocol: str) -> Vendor:
    try:
        return VENDORS[protocol]
    except KeyError:
        raise UnknownProtocolError(
            f"unknown bus protocol {protocol!r}; use one of {', '.join(VENDORS)}") from None
