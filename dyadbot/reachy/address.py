"""`daemon://HOST[:PORT]`: where a Reachy Mini's daemon listens, as `--port` names it.

A robot is reached either on a serial port (a path) or through its daemon
(`reachy-mini-daemon`, REST and WebSocket on one HTTP port, 8000 by default). This module
parses the address (`dyadbot.serial_path.is_daemon_address` tells the two apart); it imports
nothing heavy, so the bus commands can ask it about every `--port`.
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

from dyadbot.errors import InputError
from dyadbot.serial_path import DAEMON_SCHEME as SCHEME

DEFAULT_PORT = 8000  # the daemon's default --fastapi-port


class DaemonAddressError(InputError):
    """A `daemon://` address that cannot be parsed."""


@dataclass(frozen=True)
class DaemonAddress:
    host: str
    port: int = DEFAULT_PORT

    @classmethod
    def parse(cls, text: str) -> DaemonAddress:
        """`daemon://localhost:8000` → DaemonAddress('localhost', 8000)."""
        example = f"{SCHEME}://localhost:{DEFAULT_PORT}"
        parts = urlsplit(text.strip())
        if parts.scheme != SCHEME:
            raise DaemonAddressError(f"{text!r} is not a daemon address; write it as {example}")
        if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username:
            raise DaemonAddressError(f"{text!r}: a daemon address is only a host and a port, e.g. {example}")
        try:
            port = parts.port
        except ValueError:
            raise DaemonAddressError(f"{text!r}: the port must be a number 1..65535, e.g. {example}") from None
        if not parts.hostname:
            raise DaemonAddressError(f"{text!r} names no host; write it as {example}")
        return cls(parts.hostname, DEFAULT_PORT if port is None else port)

    @property
    def http(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    @property
    def ws(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{SCHEME}://{host}:{self.port}"


def looks_like_url(where: str) -> bool:
    """An http:// or ws:// address, most likely meant as a daemon address."""
    return str(where).strip().lower().startswith(("http://", "https://", "ws://", "wss://"))
