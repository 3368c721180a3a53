"""`dyadbot view`: look at motion, a trajectory or a run's folder in a web browser.

Needs the optional extra `view` (viser): without it, one line says how to install it (exit
code 2). Bad input — a file the importers refuse, a port in use — is one line and exit
code 2, and nothing is served. Ctrl-C stops the server (exit code 130); with `--export`
the standalone page is written and nothing is served.
"""

from __future__ import annotations

import contextlib
import io
import sys

from dyadbot.cli.common import command, output_path, rate_arg, robots_arg
from dyadbot.errors import InputError

DEFAULT_PORT = 8080


def _port(value: str) -> int:
    try:
        port = int(value)
    except ValueError:
        raise InputError(f"--port takes a number from 0 to 65535, got {value!r}") from None
    if not 0 <= port <= 65535:
        raise InputError(f"--port {port} is outside 0..65535 (0: any free port)")
    return port


@contextlib.contextmanager
def _quiet():
    """viser prints a banner when it starts and a line when it stops; the command prints
    its own URL line instead."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def cmd_view(args) -> int:
    from dyadbot.view.extra import require_viser
    from dyadbot.view.inputs import gather

    port = _port(args.port)
    export = output_path(args.export, (".html", ".htm"), "page") if args.export else None
    robots = robots_arg(args.robots) if args.robots else None
    require_viser()
    view = gather(args.files, robots, mirror=args.mirror, sound=args.sound, fps=args.fps,
                  rate=rate_arg(args.rate))
    for n in view.notes:
        print(f"note: {n}", file=sys.stderr)
    if export is not None:
        from dyadbot.view.export import export_html

        with _quiet():
            result = export_html(view, export, fps=args.export_fps)
        print(f"wrote {result.path} ({result.bytes / 1e6:.1f} MB: {result.frames} frames at "
              f"{result.fps:g} fps{', with sound' if result.sound else ''}); open it in a browser")
        return 0
    from dyadbot.view.server import ServeOptions, Viewer

    viewer = Viewer(view, ServeOptions(host=args.host, port=port))
    with _quiet():
        viewer.start()
    try:
        what = ", ".join(filter(None, (
            f"{view.motion.n_people} people" if view.motion is not None else None,
            " and ".join(r.name for r in view.robots),
            "sound" if view.sound is not None else "no sound")))
        print(f"view: {viewer.url} ({view.title}: {view.duration:.1f} s; {what}); Ctrl-C stops",
              flush=True)
        viewer.wait()
    finally:
        with _quiet():
            viewer.close()
    return 0


def register(sub) -> None:
    p = command(sub, "view", "Look at motion in a web browser: the people, the robots, the sound, "
                "a timeline and joint curves (needs the view extra).",
                "dyadbot view demo_out    (then open the printed URL)\n"
                "  dyadbot view talk.npz --robots desk-dxl,desk-sts --sound talk.wav\n"
                "  dyadbot view demo_out --export demo.html    (one file, opens without Python)",
                cmd_view)
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="motion (BEAT2/AMASS/dyadbot .npz, SHOW .pkl, TalkSHOW .npy), a trajectory "
                        ".npz, sound (.wav .flac .ogg .mp3, or a video's sound track) or a folder "
                        "written by `dyadbot demo` / `dyadbot run`")
    p.add_argument("--robots", metavar="NAME_OR_PATH[,NAME_OR_PATH]",
                   help="robots to retarget motion onto (default desk-dxl,desk-sts), or the "
                        "robots of a trajectory's tracks (default: the installed robot of each)")
    p.add_argument("--mirror", action="store_true",
                   help="a one-person motion drives both robots (the second mirrored)")
    p.add_argument("--sound", help="sound to play with the timeline (default: a sound file or a "
                                   "video's sound track found among FILE)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of a motion file that stores none")
    p.add_argument("--rate", default="100",
                   help="control rate of a trajectory retargeted here, in Hz (default 100)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; 0.0.0.0: "
                        "every interface)")
    p.add_argument("--port", default=str(DEFAULT_PORT),
                   help=f"port to listen on (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--export", metavar="PAGE.html",
                   help="write a standalone page (scene, playback bar and sound in one HTML "
                        "file) instead of serving")
    p.add_argument("--export-fps", type=float, default=15.0,
                   help="frames per second of the standalone page's recording (default 15)")
