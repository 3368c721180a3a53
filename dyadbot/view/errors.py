"""Errors of the viewer. Each is an `InputError`: the CLI prints it as one line, exit code 2."""

from __future__ import annotations

from dyadbot.errors import InputError


class ViewError(InputError):
    """Something the viewer cannot show or serve; the message says what and how to fix it."""


class ViewerExtraMissing(ViewError):
    """viser (the `view` extra) is not installed."""

    def __init__(self, missing: str = "viser"):
        super().__init__(f"the web viewer needs the optional extra 'view' ({missing} is not "
                         "installed): pip install 'dyadbot[view]'")


class PortInUse(ViewError):
    """The port the viewer should listen on is taken."""

    def __init__(self, host: str, port: int):
        self.host, self.port = host, port
        super().__init__(f"port {port} on {host} is already in use (another viewer?); stop "
                         f"that program or pick a free port with --port")
