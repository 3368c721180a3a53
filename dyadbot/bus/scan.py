"""`scan_port`: find which servos answer on a port, with which protocol, baud rate and model."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from dyadbot.bus.driver import ServoBus
from dyadbot.bus.errors import BusLost
from dyadbot.servos.registry import protocols as known_protocols
from dyadbot.servos.registry import vendor_for


@dataclass(frozen=True)
class FoundServo:
    protocol: str
    baudrate: int
    servo_id: int
    model_number: int
    model: str

    def format(self) -> str:
        return (f"{self.protocol:12s} {self.baudrate:>8d} baud  id {self.servo_id:3d}  "
                f"model {self.model_number} ({self.model})")


def scan_port(port: str, protocols: Sequence[str] = known_protocols(), baudrates: Iterable[int] | None = None,
              ids: Iterable[int] = range(0, 253), timeout_ms: float = 3.0,
              progress: Callable[[str], None] | None = None) -> list[FoundServo]:
    """Every (protocol, baud, id) that answers (by default over every vendor's protocol).
    Where the SDK has a broadcast ping (Dynamixel) one per baud rate finds every id; else
    (Feetech) each id is pinged in turn."""
    found: list[FoundServo] = []
    id_list = list(ids)
    bauds = list(baudrates) if baudrates is not None else None
    for protocol in protocols:
        vendor = vendor_for(protocol)
        rates = bauds or sorted(vendor.table.baud_codes.values(), reverse=True)
        bus = ServoBus(vendor, port, rates[0], timeout_ms=timeout_ms, retries=0)
        bus.open()
        try:
            for baud in rates:
                if not bus.set_baudrate(baud):
                    continue
                if progress:
                    progress(f"{protocol} at {baud} baud")
                hits = bus.broadcast_ping()
                if hits is None:
                    hits = {}
                    for i in id_list:
                        model = bus.ping(i, attempts=1)
                        if model is not None:
                            hits[i] = model
                for i, model in sorted(hits.items()):
                    if i in id_list:
                        found.append(FoundServo(protocol, baud, i, model, vendor.table.model_name(model)))
        except BusLost:
            raise
        finally:
            bus.close()
    return found
