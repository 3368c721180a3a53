"""`dyadbot view` without a browser: what FILE… means, the timeline, the curves, the server's
life cycle (threads and port released, Ctrl-C exit 130) and bad input (one line, exit 2,
nothing served); `live --web`'s page model: the servos' present positions beside the commanded
ones, from a live run on the emulator. The page itself, in headless Chromium: test_view_page.py."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from bad_inputs import write_trajectory
from importer_fixtures import show_clip, write_beat2, write_pickle
from view_fixtures import RUN_SECONDS

from dyadbot.cli.main import main
from dyadbot.motion import DyadMotion
from dyadbot.view.curves import joint_curves, marker, thin
from dyadbot.view.inputs import gather
from dyadbot.view.timeline import Timeline

ROOT = Path(__file__).resolve().parents[1]
needs_viser = pytest.mark.skipif(
    __import__("importlib").util.find_spec("viser") is None,
    reason="the view extra is not installed (pip install 'dyadbot[view]'): viser is missing")


@pytest.fixture(scope="module")
def run_folder(view_run_folder) -> Path:
    """The session's run folder (conftest), shared with the other viewer tests."""
    return view_run_folder


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


# --- what FILE… means ------------------------------------------------------------------------

def test_a_run_folder_gives_both_people_both_robots_and_the_sound(run_folder):
    view = gather([run_folder])
    assert view.motion is not None and view.motion.n_people == 2
    assert [r.name for r in view.robots] == ["desk-dxl", "desk-sts"]
    assert view.trajectory.n_frames == round(RUN_SECONDS * 100)
    assert view.sound is not None and view.sound.channels == 2
    assert abs(view.sound.duration - RUN_SECONDS) < 0.01 and view.sound.flac[:4] == b"fLaC"
    assert abs(view.duration - RUN_SECONDS) < 0.02 and not view.notes


def test_a_demo_folder_plays_the_sound_track_of_its_video(run_folder, tmp_path):
    """`dyadbot demo` leaves no sound file in its folder; the video carries the sound."""
    from dyadbot.view import audio
    from sim.render import VIDEO_SUFFIXES, render_video

    assert audio.VIDEO_SUFFIXES == VIDEO_SUFFIXES
    folder = tmp_path / "demo_out"
    folder.mkdir()
    for name in ("run_motion.npz", "run_trajectory.npz"):
        (folder / name).write_bytes((run_folder / name).read_bytes())
    view = gather([folder])
    assert view.sound is None  # no sound anywhere yet
    render_video(view.trajectory, folder / "demo.mp4", robots=list(view.robots), fps=10,
                 size=(64, 36), progress=False, audio=run_folder / "conversation.wav", view="side")
    view = gather([folder])
    assert view.sound is not None and "demo.mp4" in view.sound.source
    assert abs(view.sound.duration - RUN_SECONDS) < 0.1 and view.sound.channels == 2


def test_motion_alone_is_retargeted_with_the_projects_retargeter(run_folder, tmp_path):
    from dyadbot.robot import load_robot
    from retarget import retarget_motion

    view = gather([run_folder / "run_motion.npz"])
    robots = [load_robot("desk-dxl"), load_robot("desk-sts")]
    expected, _ = retarget_motion(DyadMotion.load(run_folder / "run_motion.npz"), robots)
    assert view.sound is None and view.motion.n_people == 2
    for got, want in zip(view.trajectory.tracks, expected.tracks, strict=True):
        np.testing.assert_array_equal(got.positions, want.positions)
    solo = tmp_path / "solo.npz"
    view.motion.person(0).save(solo)
    one = gather([solo])
    assert [r.name for r in one.robots] == ["desk-dxl"] and "--mirror" in one.notes[0]
    both = gather([solo], mirror=True)
    assert len(both.robots) == 2 and both.motion.n_people == 2


def test_every_motion_format_the_importers_read_is_shown(tmp_path):
    T = 6
    rng = np.random.default_rng(3)
    np.savez(tmp_path / "amass.npz", poses=rng.uniform(-0.3, 0.3, (T, 156)), trans=np.zeros((T, 3)),
             betas=np.zeros(16), mocap_framerate=np.float64(30))
    np.save(tmp_path / "talkshow.npy", np.zeros((T, 265)))
    files = [write_beat2(tmp_path / "beat2.npz"), tmp_path / "amass.npz",
             write_pickle(tmp_path / "show.pkl", show_clip()), tmp_path / "talkshow.npy"]
    for f in files:
        view = gather([f], mirror=True)
        assert view.motion.n_people == 2 and len(view.robots) == 2, f.name
        assert view.trajectory.n_frames >= 2, f.name


def test_a_trajectory_alone_shows_the_robots_of_its_tracks(tmp_path):
    view = gather([write_trajectory(tmp_path / "traj.npz")])
    assert view.motion is None and [r.name for r in view.robots] == ["desk-dxl"]


@pytest.mark.parametrize("make, says", [
    (lambda d: d / "missing.npz", "no such file"),
    (lambda d: _write(d / "broken.npz", b"not a zip"), "not a valid .npz"),
    (lambda d: _write(d / "notes.txt", b"hello"), "the viewer shows motion"),
    (lambda d: _folder(d / "empty"), "nothing to show"),
])
def test_bad_input_is_one_line_and_exit_2_with_nothing_served(tmp_path, capsys, make, says):
    port = _free_port()
    before = {t.name for t in threading.enumerate()}
    code = main(["view", str(make(tmp_path)), "--port", str(port)])
    err = capsys.readouterr().err
    if "optional extra 'view'" in err:
        pytest.skip("the view extra is not installed; its one line was printed instead")
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and says in err, err
    assert not _listening(port) and {t.name for t in threading.enumerate()} <= before


def _write(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


def _folder(p: Path) -> Path:
    p.mkdir()
    (p / "README.txt").write_text("no motion here")
    return p


def test_without_the_extra_one_line_says_how_to_install_it(run_folder, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "viser", None)  # `import viser` now fails like a missing one
    assert main(["view", str(run_folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'dyadbot[view]'" in err, err


@needs_viser
def test_a_port_in_use_is_one_line_naming_it(run_folder, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["view", str(run_folder), "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"port {port}" in err and "in use" in err, err


# --- the server's life cycle -----------------------------------------------------------------

@needs_viser
def test_the_viewer_leaves_no_threads_or_port_behind(run_folder):
    from dyadbot.view.server import ServeOptions, Viewer

    before = set(threading.enumerate())
    view = gather([run_folder])
    t0 = time.perf_counter()
    with Viewer(view, ServeOptions(port=0)) as app:
        started = time.perf_counter() - t0
        port = app.port
        with urllib.request.urlopen(app.url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        app.timeline.play()
        time.sleep(0.5)
        assert app.timeline.state().t > 0.2 and app.ticks > 5 and app.failure is None
    print(f"viewer started in {started:.2f} s")
    deadline = time.monotonic() + 10
    while (set(threading.enumerate()) - before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not (set(threading.enumerate()) - before), [t.name for t in set(threading.enumerate()) - before]
    assert not _listening(port)


@needs_viser
def test_ctrl_c_stops_the_command_with_exit_130_and_frees_the_port(run_folder):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    # Ctrl-C as a terminal gives it: Python's own handler, even where the suite itself runs
    # with SIGINT ignored (a background job of a non-interactive shell), which the child
    # would inherit and so never see the signal
    start = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
             "sys.argv = ['dyadbot'] + sys.argv[1:]; runpy.run_module('dyadbot.cli.main', run_name='__main__')")
    proc = subprocess.Popen([sys.executable, "-c", start, "view", str(run_folder), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith("view: http://127.0.0.1:"), line + proc.stderr.read()
        url = line.split()[1]
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 130
        port = int(url.rstrip("/").rsplit(":", 1)[1])
        assert not _listening(port)
        assert "interrupted" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- the parts ------------------------------------------------------------------------------

def test_the_timeline_plays_at_its_speed_and_stops_at_the_end():
    now = [0.0]
    tl = Timeline(2.0, clock=lambda: now[0])
    tl.play()
    now[0] = 0.5
    assert tl.advance().t == pytest.approx(0.5)
    tl.set_speed(2.0)
    now[0] = 1.0
    assert tl.advance().t == pytest.approx(1.5)
    now[0] = 2.0
    state = tl.advance()
    assert state.t == 2.0 and not state.playing
    tl.play()  # from the start again
    assert tl.state().t == 0.0 and tl.state().playing
    tl.seek(-3)
    assert tl.state().t == 0.0
    v = tl.state().version
    tl.pause()
    assert tl.state().version == v + 1 and not tl.state().playing


def test_thinned_curves_keep_every_extreme():
    n = 10_000
    q = np.zeros((n, 2))
    q[4321, 0], q[777, 1] = 1.0, -1.0  # one-sample touches of a limit
    idx = thin(n, q)
    assert len(idx) <= 700 and idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    assert 4321 in idx and 777 in idx


def test_the_marker_sits_at_the_sample_nearest_the_time(tmp_path):
    from dyadbot.robot import load_robot

    robot = load_robot("desk-sts")
    t = np.arange(5) * 0.5
    curves = joint_curves(t, np.tile(np.arange(5.0)[:, None], (1, len(robot.joints))) * 0.1, robot)
    assert [c.joint for c in curves] == list(robot.joint_names)
    y = marker(curves[0], 1.1)
    assert np.isnan(y).sum() == 4 and y[2] == pytest.approx(0.2)


def test_camera_presets_are_the_scenes_own_cameras():
    import mujoco

    from dyadbot.robot import load_robot
    from dyadbot.view.cameras import presets
    from sim.scene import CAMERA, build_scene

    scene = build_scene([load_robot("desk-dxl"), load_robot("desk-sts")])
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.rest_qpos()
    mujoco.mj_forward(scene.model, data)
    got = {p.name: p for p in presets(scene, data, people=True)}
    assert list(got) == ["Side", "Front A", "Front B", "Top", "All"]
    cid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
    np.testing.assert_allclose(got["Side"].position, data.cam_xpos[cid])
    assert got["Side"].fov == pytest.approx(np.radians(scene.model.cam_fovy[cid]))
    assert got["Front A"].hides == 1 and got["Front B"].hides == 0 and got["Side"].hides is None
    wide = got["Front A"]
    assert wide.fov_for(3.0) == pytest.approx(wide.fov)  # a wide window: the video's fov
    assert wide.fov_for(0.5) > wide.fov  # a narrow one: widened, as the video widens it
    assert "All" not in {p.name for p in presets(scene, data, people=False)}


@needs_viser
def test_live_web_refuses_a_port_in_use_before_anything_moves(tmp_path, capsys):
    import soundfile as sf

    sf.write(tmp_path / "talk.wav", np.zeros((16000, 2)), 16000)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["live", "--input-file", str(tmp_path / "talk.wav"), "--emulate", "--web",
                     "--web-port", str(port)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"port {port}" in err, err


def test_the_live_panel_says_the_latency_split_and_which_robots_are_idle():
    from dyadbot.view.live import telemetry_markdown

    line = {"latency_ms": {"p50": 186.4, "p95": 237.0},
            "latency_parts_ms": {"audio": 3.7, "lookahead": 60.2, "model": 37.0, "bus": 73.1},
            "robots": {"desk-dxl": {"rate_hz": 100.0, "idle": False, "idle_episodes": 0},
                       "desk-sts": {"rate_hz": 99.6, "idle": True, "idle_episodes": 2}}}
    text = telemetry_markdown(line)
    assert "latency p50 **186 ms** (p95 237)" in text
    assert "audio 4, lookahead 60, model 37, bus 73" in text
    assert "desk-dxl: moving, 100 Hz" in text and "idle gap" not in text.split("desk-sts")[0]
    assert "desk-sts: **IDLE**, 100 Hz, 2 idle gap(s)" in text
    assert telemetry_markdown({"robots": {}}) == "latency: no window sent yet"
    # a second without a window after windows were sent: the last latency, marked as old
    behind = telemetry_markdown({"robots": line["robots"]}, line)
    assert behind.startswith("latency p50 **186 ms** (p95 237) — **none sent in the last second**")
    assert "desk-sts: **IDLE**" in behind


@needs_viser
def test_live_web_keeps_the_present_positions_beside_the_commanded(monkeypatch):
    """A live run on the byte-level emulator with the page on: the page's model receives the
    servos' present positions (what the bus process read back), close to the commanded ones
    wherever the command stood still long enough for the emulated servos to catch up, and
    each joint's chart has a present series next to the commanded one."""
    from bus_fixtures import emulators, robots
    from live_helpers import MODEL, SR, conversation, fast_live

    from dyadbot.generator import load_model
    from dyadbot.live.file_source import FileSource
    from dyadbot.live.loop import run_live
    from dyadbot.view import live as live_view

    views = []
    opened = live_view.LiveWebView.open.__func__

    def keep(cls, *args, **kwargs):
        views.append(opened(cls, *args, **kwargs))
        return views[-1]
    monkeypatch.setattr(live_view.LiveWebView, "open", classmethod(keep))
    rs = robots()
    with emulators(rs) as emus:
        report = run_live(FileSource(samples=conversation(4.0, [(0, 0.2, 3.8)]), sr=SR), load_model(MODEL), rs,
                          {n: e.path for n, e in emus.items()}, options=fast_live(web=("127.0.0.1", 0)))
    assert report.exit_code == 0 and report.ended, (report.fault, report.audio_error)
    (view,) = views
    q = np.array([h[1] for h in view.history])
    present = np.array([h[2] for h in view.history])
    measured = ~np.isnan(present)
    assert measured.any(axis=1).sum() >= 10, "the page got (almost) no present positions"
    assert not np.array_equal(present[measured], q[measured])  # read back (whole ticks), not the command
    # where the command stood still over the four samples before (0.2 s: an emulated servo
    # that was still moving towards an earlier command has arrived by then), the servo is there
    still = np.zeros_like(measured)
    step = np.abs(np.diff(q, axis=0)) < 0.005
    still[4:] = step[3:] & step[2:-1] & step[1:-2] & step[:-3]
    settled = measured & still
    assert settled.sum() >= 20, settled.sum()
    assert np.abs(present - q)[settled].max() < 0.03
    # the selected robot's charts: commanded and present, then the limits and the dot
    chart = view._curves.handles[0]
    assert [s["label"] for s in chart.series] == ["t (s)", "commanded", "present", "lower", "upper", "now"]
    assert len(chart.data) == 6 and np.isfinite(chart.data[2]).any()


def test_the_live_panel_says_when_no_present_position_was_measured():
    from dyadbot.view.live import PRESENT_STALE_S, present_note

    assert "orange: present (measured)" in present_note(0.01)
    assert "none measured yet" in present_note(None)
    assert "none measured for 0.5 s" in present_note(0.5) and PRESENT_STALE_S < 0.5


@needs_viser
def test_the_live_page_draws_no_present_position_from_an_old_read():
    """A read older than PRESENT_STALE_S when it was reported (the servos' reads failed
    since) is a gap in the present series, not the old value again; a robot with no report
    is a gap too; the 3D robots stay posed from the commanded positions."""
    from dyadbot.bus.present import PresentPositions
    from dyadbot.robot import load_robot
    from dyadbot.view.live import PRESENT_STALE_S, SAMPLE_HZ, LiveWebView
    from dyadbot.view.server import ServeOptions

    rs = [load_robot("desk-dxl"), load_robot("desk-sts")]
    view = LiveWebView(rs, ServeOptions(host="127.0.0.1", port=0))
    try:
        q = {r.name: np.array([j.rest for j in r.joints]) + 0.05 for r in rs}
        fresh = PresentPositions(q["desk-dxl"] - 0.01, 0.0)
        view.show(q, 0, {"desk-dxl": fresh})
        old = PresentPositions(q["desk-dxl"] - 0.01, PRESENT_STALE_S + 0.05)
        time.sleep(1.5 / SAMPLE_HZ)  # the page keeps a sample at most SAMPLE_HZ times a second
        view.show(q, 1, {"desk-dxl": old})
        n = len(rs[0].joints)
        (_, q0, p0), (_, q1, p1) = view.history
        np.testing.assert_allclose(p0[:n], fresh.q)
        assert np.isnan(p0[n:]).all()  # desk-sts: nothing reported
        assert np.isnan(p1).all()  # an old read is not drawn as new
        np.testing.assert_allclose(q1, np.concatenate([q["desk-dxl"], q["desk-sts"]]))
        assert view.present_age == {0: old.age_s}
    finally:
        view.close()


def test_curves_carry_the_present_positions_with_their_gaps():
    from dyadbot.robot import load_robot
    from dyadbot.view.curves import CurveShapeError, series_data, series_styles

    robot = load_robot("desk-sts")
    n, j = 1000, len(robot.joints)
    t = np.arange(n) * 0.01
    q = np.zeros((n, j))
    present = np.full((n, j), 0.01)
    present[100:120] = np.nan  # reads failed: a gap
    present[777, 1] = -1.0  # a one-sample dip that only the present series shows
    curves = joint_curves(t, q, robot, present=present)
    assert np.isclose(curves[1].t, t[777]).any() and np.nanmin(curves[1].present) == -1.0
    assert np.isnan(curves[0].present).any() and not curves[0].outside
    data, styles = series_data(curves[0], 1.0), series_styles(curves[0])
    assert len(data) == len(styles) == 6 and styles[2]["label"] == "present"
    assert len(series_data(joint_curves(t, q, robot)[0], 1.0)) == 5  # a file: commanded only
    with pytest.raises(CurveShapeError, match="one present row"):
        joint_curves(t, q, robot, present=present[:-1])
