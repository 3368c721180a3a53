"""The viewer's page in headless Chromium (Debian's `chromium`; no browser is downloaded).

On a small `dyadbot run` output made here: the page loads without console errors and asks
for nothing but the viewer's own address (every other host name resolves to nothing in
this browser); both robots and both people are drawn, each where its seat is (hiding one
changes the pixels on its side of the screenshot); the conversation is an audio element
of the right length that follows the timeline; the joint curves are there. The standalone
export opens from a file with no server and plays its sound with the playback bar.
Skips with the reason when viser (the view extra) or Chromium is missing.
"""

from __future__ import annotations

import importlib.util
import io
import time

import numpy as np
import pytest
from chromium import Chromium, find_chromium

CHROMIUM = find_chromium()
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("viser") is None,
                       reason="the view extra is not installed (pip install 'dyadbot[view]'): "
                              "viser is missing"),
    pytest.mark.skipif(CHROMIUM is None,
                       reason="no chromium on PATH (Debian: apt-get install chromium); the page "
                              "tests need a headless browser"),
]
WIDTH, HEIGHT = 1000, 560  # the panel docks at the right; the canvas is what is left of it
NOTE_BOX = (330, 200)  # top-left corner where viser may show its "software WebGL" notice
AUDIO = "document.getElementById('dyadbot-audio')"


@pytest.fixture(scope="module")
def run_folder(view_run_folder):
    """The session's run folder (conftest), shared with the other viewer tests."""
    return view_run_folder


@pytest.fixture(scope="module")
def browser():
    with Chromium(CHROMIUM, WIDTH, HEIGHT) as b:
        yield b


def _image(png: bytes) -> np.ndarray:
    import imageio.v3 as iio

    return iio.imread(io.BytesIO(png))[..., :3].astype(np.int16)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels that differ clearly, outside the corner of viser's notice."""
    mask = np.abs(a - b).sum(axis=-1) > 45
    mask[:NOTE_BOX[1], :NOTE_BOX[0]] = False
    return mask


def _canvas(browser, shot: np.ndarray) -> np.ndarray:
    x, y, w, h = (int(round(v)) for v in browser.evaluate(
        "(()=>{var r=document.querySelector('canvas').getBoundingClientRect();"
        "return [r.x, r.y, r.width, r.height]})()"))
    return shot[y:y + h, x:x + w]


def _drawn(browser) -> np.ndarray:
    """A screenshot once the page drew what it was last sent: a moment for the message,
    then three animation frames."""
    browser.pump(0.5)
    browser.evaluate("new Promise(r=>{let n=0;const f=()=>++n>=3?r(n):requestAnimationFrame(f);"
                     "requestAnimationFrame(f)})")
    return _image(browser.screenshot())


def _settled(browser, timeout: float = 60.0) -> np.ndarray:
    """A screenshot once the page stopped changing (the environment light and the labels
    arrive a moment after the geometry): two in a row, 1 s apart, nearly equal."""
    last = _image(browser.screenshot())
    deadline = time.monotonic() + timeout
    while True:
        browser.pump(1.0)
        shot = _image(browser.screenshot())
        if _changed(last, shot).sum() < 50:
            return shot
        assert time.monotonic() < deadline, "the page never stopped changing"
        last = shot


def _fresh(browser) -> None:
    """Leave the last page (its scripts stop) and forget what it logged."""
    browser.goto("about:blank")
    browser.pump(0.5)
    browser.events.clear()


def _client(app, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while not app.server.get_clients():
        assert time.monotonic() < deadline, "the page never connected to the viewer"
        time.sleep(0.1)
    return next(iter(app.server.get_clients().values()))


def _only_own_requests(urls: list[str], own: str) -> list[str]:
    return [u for u in urls if not (u.startswith(own) or u.startswith(("data:", "blob:")))]


def test_the_page_draws_robots_people_sound_and_curves(run_folder, browser):
    from dyadbot.view.inputs import gather
    from dyadbot.view.server import ServeOptions, Viewer

    view = gather([run_folder])
    with Viewer(view, ServeOptions(port=0)) as app:
        _fresh(browser)
        t0 = time.perf_counter()
        browser.goto(app.url)
        browser.wait_for(f"document.querySelector('canvas') !== null && {AUDIO} !== null")
        client = _client(app)
        loaded = time.perf_counter() - t0
        app.choose_camera(client, next(p for p in app.presets if p.name == "All"))
        full = _canvas(browser, _settled(browser))
        assert len(np.unique(full.reshape(-1, 3), axis=0)) > 200, "a blank canvas"
        middle = full.shape[1] / 2
        for kind, index in (("robot", 0), ("robot", 1), ("person", 0), ("person", 1)):
            # against a screenshot just before: the light may still be settling slowly
            before = _canvas(browser, _drawn(browser))
            app.stage.set_visible(kind, index, False)
            hidden = _canvas(browser, _drawn(browser))
            app.stage.set_visible(kind, index, True)
            ys, xs = np.nonzero(_changed(before, hidden))
            assert len(xs) > 150, f"{kind} {index}: hiding it changed only {len(xs)} pixels"
            assert (np.mean(xs) < middle) == (index == 0), \
                f"{kind} {index} is drawn at x = {np.mean(xs):.0f} of {full.shape[1]}"

        # the conversation, as long as the sound, following the timeline
        duration = browser.evaluate(f"{AUDIO}.duration")
        assert duration == pytest.approx(view.sound.duration, abs=0.05)
        assert browser.evaluate(f"{AUDIO}.src.startsWith('data:audio/flac;base64,')")
        assert browser.evaluate(f"{AUDIO}.paused")
        app.timeline.play()
        browser.wait_for(f"!{AUDIO}.paused && {AUDIO}.currentTime > 0.6", timeout=20.0, poll=0.05)
        now, target = browser.evaluate(f"[{AUDIO}.currentTime, parseFloat({AUDIO}.dataset.target)]")
        assert abs(now - target) < 0.5, (now, target)
        app.timeline.pause()
        app.timeline.seek(0.5)
        t_pause = time.perf_counter()
        browser.wait_for(f"{AUDIO}.paused && Math.abs({AUDIO}.currentTime - 0.5) < 0.06",
                         timeout=20.0, poll=0.05)
        followed = time.perf_counter() - t_pause

        # joint curves of robot A: one chart per joint; the speaker named in the status line
        charts = browser.evaluate("document.querySelectorAll('.uplot').length")
        assert charts == len(view.robots[0].joints)
        assert "speaking" in browser.evaluate("document.body.innerText")

        assert browser.console_errors() == []
        assert _only_own_requests(browser.requests(), app.url.rstrip("/")) == []
        assert browser.failed_requests() == []
        _fresh(browser)  # before the server goes: the page would try to reconnect
    print(f"page loaded and connected in {loaded:.1f} s; the sound paused and moved "
          f"{followed:.2f} s after the timeline")


def test_the_standalone_export_opens_without_a_server(run_folder, browser, tmp_path):
    from dyadbot.view.export import export_html
    from dyadbot.view.inputs import gather

    view = gather([run_folder])
    result = export_html(view, tmp_path / "page.html", fps=10)
    assert result.frames == 30 and result.sound
    html = result.path.read_text()
    assert "<script src=" not in html and "__VISER_EMBED_DATA__" in html
    _fresh(browser)
    url = result.path.as_uri()
    browser.goto(url)
    browser.wait_for("document.querySelector('canvas') !== null && "
                     "document.querySelector('[role=slider][aria-valuenow]') !== null")
    shot = _canvas(browser, _drawn(browser))
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 200, "a blank canvas"
    # the playback bar moves; the sound follows it once the sound button is on
    t1 = float(browser.evaluate("document.querySelector('[role=slider]').getAttribute('aria-valuenow')"))
    browser.evaluate("document.getElementById('dyadbot-sound-button').click()")
    browser.wait_for(f"!{AUDIO}.paused && {AUDIO}.currentTime > 0.2", timeout=20.0, poll=0.05)
    t2, now, target = browser.evaluate(
        "[parseFloat(document.querySelector('[role=slider]').getAttribute('aria-valuenow')),"
        f"{AUDIO}.currentTime, parseFloat({AUDIO}.dataset.target)]")
    assert t2 != t1, "the recording does not play"
    assert abs(now - target) < 0.5 or abs(now - target) > view.duration - 0.5, (now, target)
    assert browser.console_errors() == []
    assert _only_own_requests(browser.requests(), url) == []


def test_live_web_shows_the_commanded_robots_and_who_speaks(browser, tmp_path):
    """`dyadbot live --web` on emulated buses: the page shows the robots moving at their
    commanded positions and says who speaks as the turn changes, and its joint curves have
    the servos' present positions; Ctrl-C ends the run (exit 130) and the page's port with
    it."""
    import os
    import signal
    import subprocess
    import sys
    import urllib.error
    import urllib.request
    from pathlib import Path

    import soundfile as sf
    from live_helpers import SR, conversation

    wav = tmp_path / "talk.wav"
    # A, B, A, ... every 4.5 s for 144 s: played until the test has seen it (then Ctrl-C)
    turns = [(k % 2, 4.5 * k + 0.2, 4.5 * k + 3.8) for k in range(32)]
    sf.write(wav, conversation(144.0, turns).T, SR)
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-m", "dyadbot.cli.main", "live", "--input-file", str(wav),
                             "--emulate", "--web", "--web-port", "0", "--duration", "120", "--quiet",
                             # the emulated buses share a busy machine with the browser
                             "--fault-after-ms", "2000", "--timeout-ms", "30", "--retries", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _fresh(browser)
    err: list[str] = []
    import threading

    reader = threading.Thread(target=lambda: err.extend(proc.stderr), daemon=True)
    try:
        url = None
        for line in proc.stderr:
            err.append(line)
            if "--web: " in line:
                url = line.split("--web: ")[1].split()[0]
                break
        assert url, "no --web line from dyadbot live: " + "".join(err)
        reader.start()  # the notes that follow, so that the pipe never fills
        browser.goto(url)
        browser.wait_for("document.querySelector('canvas') !== null", timeout=60)
        # turns change every 4.5 s; a software-rendered page on a busy machine draws a frame
        # a second or less, and its panel follows a frame behind
        browser.wait_for("document.body.innerText.includes('A speaking')", timeout=120, poll=0.1)
        first = _canvas(browser, _drawn(browser))
        assert len(np.unique(first.reshape(-1, 3), axis=0)) > 200, "a blank canvas"
        browser.wait_for("document.body.innerText.includes('B speaking')", timeout=120, poll=0.1)
        later = _canvas(browser, _drawn(browser))
        assert _changed(first, later).sum() > 100, "the robots did not move"
        assert browser.evaluate("document.querySelectorAll('.uplot').length") > 0
        # the curves' note says the present positions are there (fresh reads came)
        browser.wait_for("document.body.innerText.includes('orange: present (measured)')", timeout=60, poll=0.2)
        # the latency split and each robot's state, from the loop's telemetry (once a second)
        browser.wait_for("document.body.innerText.includes('latency p50')", timeout=60, poll=0.2)
        assert proc.poll() is None, "the live run ended early: " + "".join(err)
        assert browser.console_errors() == []
        assert _only_own_requests(browser.requests(), url.rstrip("/")) == []
        _fresh(browser)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130, "".join(err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url, timeout=2)
