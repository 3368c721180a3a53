"""The served page: a viser server, its side panel, and the loop that plays the timeline.

`Viewer(view, options).start()` checks the port (a taken port is `PortInUse`, one line:
viser itself would quietly move to the next free port), starts viser, builds the stage and
the panel, and starts one thread that ticks `tick_hz` times a second: it advances the
timeline, poses the stage, and republishes the sound's clock (`dyadbot.view.audio`).
`close()` stops that thread and the server (its threads and port are released); `Viewer`
is a context manager. Nothing process-wide is changed (no signal handlers, no stdout).
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass

from dyadbot.view.audio import audio_html, clock_html
from dyadbot.view.errors import PortInUse, ViewError
from dyadbot.view.inputs import ViewInput
from dyadbot.view.timeline import SPEEDS, Timeline

SLIDER_HZ = 10.0  # how often a playing timeline moves the slider in the page
CLOCK_PERIOD = 0.5  # s: how often a playing timeline republishes the sound's clock
STATUS_PERIOD = 0.25  # s: how often the status line is rewritten while playing


@dataclass(frozen=True)
class ServeOptions:
    """Where to listen and how often to step the timeline."""

    host: str = "127.0.0.1"
    port: int = 8080
    tick_hz: float = 30.0


def check_port(host: str, port: int) -> None:
    """`PortInUse` when nothing could listen on host:port now (port 0: any free port)."""
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise ViewError(f"--host {host}: not an address of this machine ({e.strerror}); use "
                        "127.0.0.1 (this machine only) or 0.0.0.0 (every interface)") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's server does
        try:
            s.bind(address)
        except PermissionError:
            raise ViewError(f"port {port}: not allowed to listen on it (ports below 1024 need "
                            "root); pick another with --port") from None
        except OSError as e:
            if e.errno in (98, 48, 10048):  # EADDRINUSE on Linux, macOS, Windows
                raise PortInUse(host, port) from None
            raise ViewError(f"cannot listen on {host}:{port} ({e.strerror}); check --host") from None


class Viewer:
    """The page for one `ViewInput`, served until `close()`."""

    def __init__(self, view: ViewInput, options: ServeOptions = ServeOptions()):
        self.view = view
        self.options = options
        self.server = None
        self.stage = None
        self.timeline = Timeline(view.duration)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._curves = None
        self._curve_seat = 0
        self._curve_seat_wanted = 0
        self.ticks = 0  # loop iterations, for figures
        self.failure: BaseException | None = None  # what stopped the loop, if anything
        self._shown = {"robot": True, "person": True}
        self._hidden_seat: int | None = None
        self._chosen: set[int] = set()  # pages whose camera a preset has set
        self._clock_seq = 0
        self._port = int(options.port)

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> Viewer:
        from dyadbot.view.extra import require_viser

        viser = require_viser()
        host, port = self.options.host, int(self.options.port)
        check_port(host, port)
        server = viser.ViserServer(host=host, port=port, label=f"dyadbot · {self.view.title}",
                                   verbose=False)
        if port and server.get_port() != port:  # taken between the check and viser's bind
            server.stop()
            raise PortInUse(host, port)
        self.server = server
        self._port = int(server.get_port())
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        self._thread = threading.Thread(target=self._run, name="dyadbot-view", daemon=True)
        self._thread.start()
        return self

    @property
    def port(self) -> int:
        """The port it listens (or listened) on."""
        return self._port

    @property
    def url(self) -> str:
        host = self.options.host
        shown = "localhost" if host in ("0.0.0.0", "::", "") else host
        if ":" in shown:
            shown = f"[{shown}]"
        return f"http://{shown}:{self.port}/"

    def close(self) -> None:
        """Stop the loop and the server; safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            server, self.server = self.server, None
            server.stop()

    def __enter__(self) -> Viewer:
        return self.start() if self.server is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    def wait(self) -> None:
        """Block until `close()` (or Ctrl-C, which raises KeyboardInterrupt here)."""
        while not self._stop.wait(0.2):
            pass
        if self.failure is not None:
            raise self.failure

    # --- building -----------------------------------------------------------------------------
    def _build(self) -> None:
        from dyadbot.view.cameras import presets
        from dyadbot.view.stage import Stage

        server = self.server
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/floor", width=6.0, height=6.0, cell_size=0.25, section_size=1.0,
                              plane="xy", position=(0.0, 0.5, 0.0))
        self.stage = Stage(server.scene, self.view)
        self.stage.show(0.0)
        self.presets = presets(self.stage.scene, self.stage.data, self.view.motion is not None)
        first = self.presets[-1]
        cam = server.initial_camera
        cam.position, cam.look_at, cam.fov = first.position, first.look_at, first.fov
        server.on_client_connect(lambda client: self._first_camera(client, first))
        self._build_panel()

    def _build_panel(self) -> None:
        gui = self.server.gui
        v = self.view
        # the panel docked at the right edge (the canvas beside it, not under it); no share
        # button: sharing goes through viser's relay on the internet, and this page is local
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.main_panel.dock_right()
        gui.add_markdown(f"**{_md(v.title)}** — {v.duration:.1f} s; "
                         + ", ".join(f"{'AB'[i]}: {r.name}" for i, r in enumerate(v.robots)))
        with gui.add_folder("Timeline"):
            self.play_button = gui.add_button("Play", icon=_icon("PLAYER_PLAY"))
            self.slider = gui.add_slider("time (s)", min=0.0, max=round(v.duration, 3),
                                         step=0.01, initial_value=0.0)
            self.speed = gui.add_dropdown("speed", tuple(f"{s:g}x" for s in SPEEDS),
                                          initial_value="1x")
            self.status = gui.add_markdown(self._status_text(0.0))
        self.play_button.on_click(lambda _: self.timeline.toggle())
        self.slider.on_update(self._on_slider)
        self.speed.on_update(lambda _: self.timeline.set_speed(float(self.speed.value[:-1])))
        if v.sound is not None:
            with gui.add_folder("Sound"):
                gui.add_html(audio_html(v.sound))
                self.mute = gui.add_checkbox("mute", initial_value=False)
            self.mute.on_update(lambda _: self._publish_clock(force=True))
        else:
            self.mute = None
        self.clock = gui.add_html(clock_html(0, 0.0, False, 1.0, False))
        with gui.add_folder("Camera"):
            cams = gui.add_button_group("view", tuple(p.name for p in self.presets))
        cams.on_click(self._on_camera)
        with gui.add_folder("Show", expand_by_default=False):
            for kind, label, present in (("robot", "robots", True),
                                         ("person", "people", v.motion is not None)):
                if present:
                    box = gui.add_checkbox(label, initial_value=True)
                    box.on_update(lambda e, kind=kind: self._show(kind, e.target.value))
        with gui.add_folder("Joint curves"):
            names = tuple(f"{'AB'[i]}: {r.name}" for i, r in enumerate(v.robots))
            self.curve_robot = gui.add_dropdown("robot", names, initial_value=names[0])
            self.curve_box = gui.add_folder("joints", expand_by_default=True)
        self.curve_robot.on_update(
            lambda _: setattr(self, "_curve_seat_wanted", names.index(self.curve_robot.value)))
        self._show_curves(0, 0.0)

    def _show_curves(self, seat: int, t: float) -> None:
        from dyadbot.view.curves import CurvePanel, joint_curves

        if self._curves is not None:
            self._curves.remove()
        lo = sum(len(r.joints) for r in self.view.robots[:seat])
        robot = self.view.robots[seat]
        curves = joint_curves(self.stage.times, self.stage.command[:, lo:lo + len(robot.joints)],
                              robot)
        with self.curve_box:
            self._curves = CurvePanel(self.server.gui, curves, t)
        self._curve_seat = seat

    # --- callbacks (viser's threads) ----------------------------------------------------------
    def _on_slider(self, event) -> None:
        if event.client is None:  # the loop moved it
            return
        self.timeline.seek(float(self.slider.value))

    def _on_camera(self, event) -> None:
        preset = next((p for p in self.presets if p.name == event.target.value), None)
        if preset is None or event.client is None:
            return
        self.choose_camera(event.client, preset)

    def _first_camera(self, client, preset) -> None:
        """A new page's camera: the first preset, its fov fitted to the page's window —
        unless a preset was chosen for it already (this runs on viser's thread pool)."""
        if client.client_id not in self._chosen:
            self.apply_camera(client, preset)

    def choose_camera(self, client, preset) -> None:
        """What a camera button does: that browser's camera to the preset, and the partner
        hidden while a front preset is on."""
        self._chosen.add(client.client_id)
        self._hidden_seat = preset.hides
        self._show("robot", self._shown["robot"])
        self.apply_camera(client, preset)

    def _show(self, kind: str, visible: bool) -> None:
        """The "Show" boxes, and the partner a front preset leaves out (for every browser:
        the scene is shared)."""
        self._shown[kind] = bool(visible)
        self.stage.set_visible(kind, None, bool(visible))
        if kind == "robot" and visible and self._hidden_seat is not None:
            self.stage.set_visible("robot", self._hidden_seat, False)

    @staticmethod
    def apply_camera(client, preset) -> None:
        """Move one browser's camera to a preset (its fov widened for a narrow window)."""
        cam = client.camera
        aspect = cam.image_width / cam.image_height if cam.image_height else 0.0
        with client.atomic():
            client.camera.up_direction = preset.up
            client.camera.fov = preset.fov_for(aspect)
            client.camera.position = preset.position
            client.camera.look_at = preset.look_at

    # --- the loop -----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # the page would freeze: keep it for `wait()` to raise
            self.failure = e
            self._stop.set()

    def _loop(self) -> None:
        period = 1.0 / self.options.tick_hz
        shown_t, version = None, -1
        last_slider = last_clock = last_status = last_marker = 0.0
        from dyadbot.view.curves import MARKER_HZ

        while not self._stop.is_set():
            began = time.perf_counter()
            state = self.timeline.advance()
            changed = state.version != version
            if changed or state.t != shown_t:
                with self.server.atomic():
                    self.stage.show(state.t)
                shown_t = state.t
            if changed:
                self.play_button.label = "Pause" if state.playing else "Play"
                self.play_button.icon = _icon("PLAYER_PAUSE" if state.playing else "PLAYER_PLAY")
            if changed or (state.playing and began - last_slider >= 1 / SLIDER_HZ):
                self.slider.value = round(state.t, 2)
                last_slider = began
            if changed or (state.playing and began - last_status >= STATUS_PERIOD):
                self.status.content = self._status_text(state.t)
                last_status = began
            if changed or (state.playing and began - last_clock >= CLOCK_PERIOD):
                self._publish_clock(state)
                last_clock = began
            if self._curve_seat_wanted != self._curve_seat:
                self._show_curves(self._curve_seat_wanted, state.t)
            elif changed or (state.playing and began - last_marker >= 1 / MARKER_HZ):
                self._curves.show_time(state.t)
                last_marker = began
            version = state.version
            self.ticks += 1
            self._stop.wait(max(0.0, period - (time.perf_counter() - began)))

    def _publish_clock(self, state=None, force: bool = False) -> None:
        state = state or self.timeline.state()
        self._clock_seq += 1
        muted = bool(self.mute.value) if self.mute is not None else False
        self.clock.content = clock_html(self._clock_seq, state.t, state.playing, state.speed, muted)

    def _status_text(self, t: float) -> str:
        m = self.view.motion
        text = f"t = {t:5.2f} s of {self.view.duration:.2f} s"
        if m is not None:
            f = int(min(max(round(t * m.fps), 0), m.n_frames - 1))
            talking = [m.names[p] for p in range(m.n_people) if m.speaking[p, f]]
            text += " · " + (f"**{' and '.join(talking)}** speaking" if talking else "nobody speaking")
        return text


def _icon(name: str):
    import viser

    return getattr(viser.Icon, name)


def _md(text: str) -> str:
    return "".join("\\" + c if c in "\\`*_[]<>#" else c for c in text)
