"""What a live run shows while it runs: the MuJoCo window (`--view`) and the browser page
(`--web`), both fed from the bus's latest commanded (and present) positions."""

from __future__ import annotations

from collections.abc import Callable

from dyadbot.bus.stop import REST
from dyadbot.live.compute import Compute
from dyadbot.robot import RobotDescription


class Displays:
    """The window and the page of one run, either or both absent. Closing the window ends the
    run (ease to rest)."""

    def __init__(self, viewer=None, web=None):
        self.viewer, self.web = viewer, web

    @property
    def watched(self) -> bool:
        """Someone is looking: the bus reports its positions more often."""
        return self.viewer is not None or self.web is not None

    def show(self, buses, compute: Compute) -> None:
        if self.viewer is not None:
            if self.viewer.running:
                q = buses.positions()
                if q:
                    self.viewer.show(q)
            else:
                buses.control.request(REST, "viewer closed")
        if self.web is not None:
            q = buses.positions()
            if q:
                self.web.show(q, compute.speaker if compute.frames else None, buses.present())

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
        if self.web is not None:
            self.web.close()


def open_viewer(robots: list[RobotDescription], note: Callable[[str], None]):
    """The MuJoCo window of the robots (`--view`)."""
    from dyadbot.live.viewer import LiveViewer

    return LiveViewer.open(robots, note)


def open_web(robots: list[RobotDescription], address: tuple[str, int], note: Callable[[str], None]):
    """The `--web` page at (host, port); a taken port raises here, before anything moves."""
    from dyadbot.view.live import LiveWebView
    from dyadbot.view.server import ServeOptions

    return LiveWebView.open(robots, ServeOptions(host=address[0], port=address[1]), note)
