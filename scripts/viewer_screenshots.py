"""Make the web viewer's screenshots in docs/ (docs/viewer.md) from a `dyadbot demo` folder.

Serves the folder with `dyadbot.view`, opens it in headless Chromium (tests/chromium.py's
client) and saves three PNGs: robot A from the front, a moment scrubbed to, and the joint
curves of robot B. Needs the view extra and Debian's chromium.

    dyadbot demo -o demo_out
    PYTHONPATH=. .venv/bin/python scripts/viewer_screenshots.py demo_out docs
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

CLOSE_NOTICES = ("document.querySelectorAll('.mantine-Notification-closeButton')"
                 ".forEach(b => b.click())")


def settle(browser, seconds: float = 60.0) -> bytes:
    """A screenshot once two in a row, 1.5 s apart, are the same."""
    import numpy as np

    def image(png):
        import imageio.v3 as iio

        return iio.imread(io.BytesIO(png))[..., :3].astype(int)

    last = browser.screenshot()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        browser.evaluate(CLOSE_NOTICES)
        browser.pump(1.5)
        shot = browser.screenshot()
        if (np.abs(image(shot) - image(last)).sum(-1) > 30).sum() < 30:
            return shot
        last = shot
    return last


def save(png: bytes, path: Path, box: tuple[int, int, int, int] | None = None) -> None:
    """Crop to box (x, y, w, h), reduce to a dithered 256-colour palette, write."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if box:
        x, y, w, h = box
        img = img.crop((x, y, x + w, y + h))
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                 dither=Image.Dither.FLOYDSTEINBERG).save(path, optimize=True)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)")


def main() -> None:
    from chromium import Chromium, find_chromium

    from dyadbot.view.inputs import gather
    from dyadbot.view.server import ServeOptions, Viewer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", help="a folder written by `dyadbot demo` (or `dyadbot run`)")
    ap.add_argument("out", help="folder for the PNGs (docs/)")
    ap.add_argument("--front-at", type=float, default=6.0, help="time of the front view (s)")
    ap.add_argument("--scrub-to", type=float, default=14.2, help="the scrubbed moment (s)")
    args = ap.parse_args()
    exe = find_chromium()
    if exe is None:
        sys.exit("no chromium on PATH (Debian: apt-get install chromium)")
    out = Path(args.out)
    view = gather([args.folder])
    with Viewer(view, ServeOptions(port=0)) as app, Chromium(exe, 1200, 700) as browser:
        browser.goto(app.url)
        browser.wait_for("document.querySelector('canvas') !== null")
        while not app.server.get_clients():
            time.sleep(0.1)
        client = next(iter(app.server.get_clients().values()))
        canvas = [int(v) for v in browser.evaluate(
            "(()=>{var r=document.querySelector('canvas').getBoundingClientRect();"
            "return [r.x, r.y, r.width, r.height]})()")]
        preset = {p.name: p for p in app.presets}

        app.timeline.seek(args.front_at)
        app.choose_camera(client, preset["Front A"])
        save(settle(browser), out / "viewer_front.png", tuple(canvas))

        app.timeline.seek(args.scrub_to)
        app.choose_camera(client, preset["All"])
        save(settle(browser), out / "viewer_scrubbed.png")

        app.curve_robot.value = app.curve_robot.options[1]
        browser.send("Emulation.setDeviceMetricsOverride", {"width": 1200, "height": 1000,
                     "deviceScaleFactor": 1, "mobile": False}, session=True)
        browser.evaluate("(() => {const u = document.querySelector('.uplot');"
                         "u.scrollIntoView({block: 'start'}); let p = u.parentElement;"
                         "while (p && p.scrollHeight <= p.clientHeight) p = p.parentElement;"
                         "if (p) p.scrollTop -= 90;})()")
        x = canvas[0] + canvas[2]
        save(settle(browser), out / "viewer_curves.png", (x, 0, 1200 - x, 1000))
        browser.goto("about:blank")


if __name__ == "__main__":
    main()
