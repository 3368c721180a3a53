"""The page of `dyadbot live --web`: the robots' commanded and present positions as they happen.

The same scene and panel pieces as `dyadbot view` (the robots as the MuJoCo scene's
geometry, `stage.RobotNodes`; the camera presets; joint curves against limits), fed by the
live loop instead of a timeline: `show(positions, speaker, present)` takes the latest
commanded position of each robot (`LiveBuses.positions()`, what the bus process last sent),
who speaks (the live generator's speaker) and the present positions the control loops last
read back from the servos (`LiveBuses.present()`, or what a Reachy Mini daemon pushed), poses
the scene from the commanded positions, labels the robots "speaking" or "listening", and
keeps the last `HISTORY_S` seconds of every joint, commanded and present, for the curves,
which are redrawn `CURVE_HZ` times a second. A present read older than `PRESENT_STALE_S`
when it was reported is not drawn (a gap in the curve, and the panel says so): the servos
were not read meanwhile, and the page does not repeat an old read as if it were new. There
is no sound and no timeline: it is live. Nothing moves the robots from the page; it only
looks.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np

from dyadbot.bus.present import PresentPositions
from dyadbot.seats import seat_keys
from dyadbot.view.server import ServeOptions, check_port

HISTORY_S = 10.0  # s of positions (commanded and present) the curves show
CURVE_HZ = 2.0
POSE_HZ = 20.0  # the scene is posed at most this often (the live loop calls show() ~33 Hz)
SAMPLE_HZ = 20.0  # history samples kept per second
PRESENT_STALE_S = 0.1  # s: a present read older than this when reported is not drawn


class LiveWebView:
    """A viser page showing the live robots; the same interface as `dyadbot.live.viewer`'s
    MuJoCo viewer (`show`, `running`, `close`), plus who speaks."""

    def __init__(self, robots, options: ServeOptions, people: tuple[str, ...] = ("A", "B")):
        from dyadbot.view.cameras import presets
        from dyadbot.view.extra import require_viser
        from dyadbot.view.stage import RobotNodes

        viser = require_viser()
        check_port(options.host, options.port)
        self.server = viser.ViserServer(host=options.host, port=options.port,
                                        label="dyadbot live", verbose=False)
        try:
            if options.port and self.server.get_port() != options.port:
                from dyadbot.view.errors import PortInUse

                raise PortInUse(options.host, options.port)
            self.options = options
            self.server.scene.set_up_direction("+z")
            self.server.scene.add_grid("/floor", width=3.0, height=3.0, cell_size=0.25,
                                       section_size=1.0, plane="xy")
            self.nodes = RobotNodes(self.server.scene, robots, people[:len(robots)])
            # keyed as the live buses key their positions: the name, or NAME@SEAT where two
            # robots share a name (dyadbot.seats)
            seats = self.nodes.scene.seats
            self.seats = dict(zip(seat_keys([s.robot.name for s in seats]), seats, strict=True))
            self.q = self.nodes.rest.copy()
            self.present = np.full(len(self.q), np.nan)  # NaN: no fresh measurement
            self.present_age: dict[int, float] = {}  # seat → age of its last present read
            self.offsets = np.cumsum([0] + [len(r.joints) for r in robots])
            self.presets = presets(self.nodes.scene, self.nodes.data, people=False)
            first = self.presets[0]
            cam = self.server.initial_camera
            cam.position, cam.look_at, cam.fov = first.position, first.look_at, first.fov
            self._build_panel(robots, people)
        except BaseException:
            self.server.stop()
            raise
        # (s since the page started, commanded, present; every robot's joints side by side)
        self.history: deque[tuple[float, np.ndarray, np.ndarray]] = deque(maxlen=int(HISTORY_S * SAMPLE_HZ))
        self._t0 = time.monotonic()
        self._last_sample = self._last_curves = self._last_pose = 0.0
        self._speaker: int | None = None
        self._last_latency: dict | None = None  # the last telemetry line that had a latency
        self.shown = 0  # show() calls, for figures

    @classmethod
    def open(cls, robots, options: ServeOptions, note: Callable[[str], None]) -> LiveWebView:
        """Start the page and say where it is (one note line)."""
        view = cls(robots, options)
        note(f"--web: {view.url} shows the robots' commanded and present positions and who speaks")
        return view

    def _build_panel(self, robots, people) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.main_panel.dock_right()
        gui.add_markdown("**live** — " + ", ".join(f"{people[i]}: {r.name}" for i, r in enumerate(robots)))
        self.status = gui.add_markdown("waiting for the first commands")
        self.telemetry = gui.add_markdown("latency: no window sent yet")
        with gui.add_folder("Camera"):
            cams = gui.add_button_group("view", tuple(p.name for p in self.presets))

        @cams.on_click
        def _(event) -> None:
            preset = next(p for p in self.presets if p.name == event.target.value)
            if event.client is not None:
                from dyadbot.view.server import Viewer

                self.nodes.set_visible(None, True)
                if preset.hides is not None:
                    self.nodes.set_visible(preset.hides, False)
                Viewer.apply_camera(event.client, preset)

        with gui.add_folder("Joint curves (last 10 s)"):
            names = tuple(f"{people[i]}: {r.name}" for i, r in enumerate(robots))
            self.curve_robot = gui.add_dropdown("robot", names, initial_value=names[0])
            self.curve_note = gui.add_markdown(present_note(None))
            self.curve_box = gui.add_folder("joints", expand_by_default=True)
        self._curve_names = names
        self._curves = None
        self._curve_seat = -1

    def show_telemetry(self, line: dict) -> None:
        """The live loop's telemetry line (`dyadbot.live.loop`, once a second): the latency
        from a sound to its servo command with its parts (p50 of the last second), each
        robot's control rate, and which robots are idle (compute fell behind, blending to
        the idle motion) with their idle gaps so far."""
        if line.get("latency_ms"):
            self._last_latency = line
        self.telemetry.content = telemetry_markdown(line, self._last_latency)

    @property
    def url(self) -> str:
        host = self.options.host
        shown = "localhost" if host in ("0.0.0.0", "::", "") else host
        return f"http://{shown}:{self.server.get_port()}/"

    @property
    def running(self) -> bool:
        """Always: closing a browser tab does not stop the robots (Ctrl-C does)."""
        return True

    def show(self, positions: Mapping[str, np.ndarray], speaker: int | None = None,
             present: Mapping[str, PresentPositions] | None = None) -> None:
        """Pose the robots at their latest commanded positions; label who speaks; keep the
        commanded and the `present` (measured) positions for the curves. At most POSE_HZ
        times a second: it shares the live process with the generator."""
        now = time.monotonic()
        if now - self._last_pose < 1 / POSE_HZ and speaker == self._speaker:
            return
        self._last_pose = now
        for name, q in positions.items():
            seat = self.seats.get(name)
            if seat is not None and q is not None and len(q) == len(seat.joint_names):
                lo = self.offsets[seat.index]
                self.q[lo:lo + len(q)] = q
        self._take_present(present or {})
        with self.server.atomic():
            self.nodes.pose(self.q)
            if speaker != self._speaker:
                n = len(self.nodes.robots)
                self.nodes.set_labels(tuple(None if speaker is None else i == speaker for i in range(n)))
                self.status.content = ("nobody speaking" if speaker is None
                                       else f"**{'AB'[speaker]}** speaking")
                self._speaker = speaker
        if now - self._last_sample >= 1 / SAMPLE_HZ:
            self.history.append((now - self._t0, self.q.copy(), self.present.copy()))
            self._last_sample = now
        if now - self._last_curves >= 1 / CURVE_HZ and len(self.history) >= 2:
            self._draw_curves()
            self._last_curves = now
        self.shown += 1

    def _take_present(self, present: Mapping[str, PresentPositions]) -> None:
        """The present positions of every robot that has a fresh read; NaN for the others
        (no read yet, reads failing, or not reported), so that nothing old is drawn as new."""
        self.present[:] = np.nan
        self.present_age = {}
        for name, p in present.items():
            seat = self.seats.get(name)
            if seat is None or len(p.q) != len(seat.joint_names):
                continue
            self.present_age[seat.index] = p.age_s
            if p.fresh(PRESENT_STALE_S):
                lo = self.offsets[seat.index]
                self.present[lo:lo + len(p.q)] = p.q

    def _draw_curves(self) -> None:
        from dyadbot.view.curves import CurvePanel, joint_curves

        seat = self._curve_names.index(self.curve_robot.value)
        robot = self.nodes.robots[seat]
        cols = slice(self.offsets[seat], self.offsets[seat + 1])
        t = np.array([h[0] for h in self.history])
        q = np.array([h[1] for h in self.history])[:, cols]
        present = np.array([h[2] for h in self.history])[:, cols]
        curves = joint_curves(t, q, robot, present=present)
        self.curve_note.content = present_note(self.present_age.get(seat))
        if seat != self._curve_seat or self._curves is None:
            if self._curves is not None:
                self._curves.remove()
            with self.curve_box:
                self._curves = CurvePanel(self.server.gui, curves, float(t[-1]))
            self._curve_seat = seat
        else:
            self._curves.curves = curves
            self._curves.show_time(float(t[-1]))

    def close(self) -> None:
        self.server.stop()


def present_note(age_s: float | None) -> str:
    """The line over the curves: what the two series are, or that the present positions
    are missing (`age_s` of the last read; None: none reported for this robot yet)."""
    if age_s is None:
        return "blue: commanded · present (orange): none measured yet"
    if age_s > PRESENT_STALE_S:
        return f"blue: commanded · present (orange): **none measured for {age_s:.1f} s**"
    return "blue: commanded · orange: present (measured)"


def telemetry_markdown(line: dict, last: dict | None = None) -> str:
    """Markdown of one live telemetry line (see `LiveWebView.show_telemetry`). A second in
    which no window was sent shows the `last` line's latency, marked as such: windows were
    sent before, compute is behind now."""
    lat = line.get("latency_ms") or {}
    parts = line.get("latency_parts_ms") or {}
    stale = not lat and bool(last and last.get("latency_ms"))
    if stale:
        lat, parts = last["latency_ms"], last.get("latency_parts_ms") or {}
    head = (f"latency p50 **{lat['p50']:.0f} ms** (p95 {lat['p95']:.0f})" if lat
            else "latency: no window sent yet")
    if stale:
        head += " — **none sent in the last second** (compute behind)"
    split = ", ".join(f"{k.replace('_', ' ')} {v:.0f}" for k, v in parts.items())
    rows = []
    for name, r in (line.get("robots") or {}).items():
        rate = r.get("rate_hz")
        state = "**IDLE**" if r.get("idle") else "moving"
        gaps = r.get("idle_episodes")
        rows.append(f"{name}: {state}, {rate:.0f} Hz" if rate is not None else f"{name}: {state}")
        if gaps:
            rows[-1] += f", {gaps} idle gap(s)"
    return "  \n".join(filter(None, [head, f"ms: {split}" if split else "", *rows]))
