"""A standalone page: the animated scene in one HTML file that opens without Python.

viser records the scene messages a server sends (`ViserServer.get_scene_serializer`) and
writes them, zstd-compressed, into a copy of its own built web client
(`StateSerializer.as_html`): the file plays the recording with viser's playback bar (play,
pause, scrub, speed) and needs no server and no network. Here a server on a free loopback
port (no browser ever connects) gets the same stage as the live page, posed at `fps`
frames a second over the whole timeline, with a sleep of 1/fps between frames.

The side panel is not recorded (viser leaves GUI messages out of recordings), so the file
has no joint curves and no camera buttons; the people's colours and labels still say who
speaks. The sound is added to the file: an `<audio>` element (inline FLAC) that a small
script keeps on the playback bar's position (the bar's slider publishes it as
`aria-valuenow`; when the position moves the sound plays, when it stops the sound pauses,
a jump of more than `SEEK_TOLERANCE` s seeks). Browsers only start sound after a click,
so a "sound" button does that.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dyadbot.atomic import atomic_output
from dyadbot.view.audio import AUDIO_ID, SEEK_TOLERANCE, SoundTrack
from dyadbot.view.errors import ViewError
from dyadbot.view.inputs import ViewInput

DEFAULT_FPS = 15.0
MAX_FPS = 60.0
BUTTON_ID = "dyadbot-sound-button"


@dataclass(frozen=True)
class ExportResult:
    path: Path
    frames: int
    fps: float
    bytes: int
    sound: bool


def export_html(view: ViewInput, out: str | Path, fps: float = DEFAULT_FPS) -> ExportResult:
    """Write the standalone page of `view` to `out` (.html), atomically."""
    from dyadbot.view.cameras import presets
    from dyadbot.view.extra import require_viser
    from dyadbot.view.stage import Stage

    out = Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ViewError(f"{out}: the standalone page is HTML; give a file name ending in .html")
    if not 1.0 <= float(fps) <= MAX_FPS:
        raise ViewError(f"--export-fps {fps:g} is outside 1..{MAX_FPS:g} frames per second")
    viser = require_viser()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/floor", width=6.0, height=6.0, cell_size=0.25, section_size=1.0,
                              plane="xy", position=(0.0, 0.5, 0.0))
        stage = Stage(server.scene, view)
        stage.show(0.0)
        first = presets(stage.scene, stage.data, view.motion is not None)[-1]
        cam = server.initial_camera
        cam.position, cam.look_at, cam.fov = first.position, first.look_at, first.fov
        recording = server.get_scene_serializer()
        n = max(1, int(round(view.duration * fps)))
        for k in range(1, n + 1):
            recording.insert_sleep(1.0 / fps)
            stage.show(min(k / fps, view.duration))
        html = recording.as_html()
    finally:
        server.stop()
    if view.sound is not None:
        html = with_sound(html, view.sound)
    html = html.replace("<title>", f"<title>dyadbot · {_escape(view.title)} — ", 1)
    with atomic_output(out) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return ExportResult(out, n, float(fps), out.stat().st_size, view.sound is not None)


def _sync_script() -> str:
    return (
        "(function(){var last=null,lastAt=0,moving=false,on=false;"
        f"var a=document.getElementById('{AUDIO_ID}'),b=document.getElementById('{BUTTON_ID}');"
        "b.addEventListener('click',function(){on=!on;b.textContent=on?'\u266a sound: on':"
        "'\u266a sound: off';if(!on)a.pause();});"
        "setInterval(function(){var s=document.querySelector('[role=slider][aria-valuenow]');"
        "if(!s)return;var t=parseFloat(s.getAttribute('aria-valuenow')),now=performance.now();"
        "if(last===null||t!==last){moving=last!==null&&t>last&&t-last<1;lastAt=now;"
        "if(last!==null&&t<last)a.currentTime=t;last=t;}"
        "else if(now-lastAt>150){moving=false;}"
        "var sp=document.querySelector('input[value$=\"x\"]');"
        "var rate=sp?parseFloat(sp.value)||1:1;if(a.playbackRate!==rate)a.playbackRate=rate;"
        "a.dataset.target=t.toFixed(3);"
        f"if(on&&moving&&t<a.duration){{if(Math.abs(a.currentTime-t)>{SEEK_TOLERANCE})"
        "a.currentTime=t;if(a.paused){var p=a.play();if(p&&p.catch)p.catch(function(){});}}"
        "else{if(!a.paused)a.pause();if(!moving&&Math.abs(a.currentTime-t)>0.04&&t<a.duration)"
        "a.currentTime=t;}},50);})();"
    )


def with_sound(html: str, sound: SoundTrack) -> str:
    """The exported page with the sound track and its sync script added before </body>."""
    block = (f'<audio id="{AUDIO_ID}" preload="auto" src="{sound.data_uri}"></audio>'
             f'<button id="{BUTTON_ID}" title="{_escape(sound.describe())}" '
             'style="position:fixed;right:12px;top:12px;z-index:1000;padding:4px 10px;'
             'font:14px sans-serif;border:1px solid #888;border-radius:4px;background:#fff;'
             'cursor:pointer">\u266a sound: off</button>'
             f"<script>{_sync_script()}</script>")
    end = html.rfind("</body>")
    if end < 0:
        return html + block
    return html[:end] + block + html[end:]


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
