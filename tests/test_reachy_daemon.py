"""Reachy Minis driven through real daemons (`reachy-mini-daemon --mockup-sim`, two side by
side on localhost, started here): what dyadbot sends arrives (read back through the
daemons' state API), stays within the limits and caps, starts without a jump from where the
robot is (asleep), and every way the run ends leaves the motors off.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time

import numpy as np
import pytest
from bus_fixtures import dyadbot_cli
from reachy_daemons import daemons, launch_daemon, needs_daemon, wait_ready
from reachy_helpers import joints_from_targets, nodding_trajectory, reachy

from dyadbot.bus.sampling import ticks_from_track, track_positions
from dyadbot.bus.streamer import StreamSettings
from dyadbot.drive import PlayOptions, play_trajectory
from dyadbot.trajectory import RobotTrack, Trajectory

pytestmark = [needs_daemon, pytest.mark.slow]

KEYS = ("reachy-mini@0", "reachy-mini@1")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    with daemons(tmp_path_factory.mktemp("daemons"), 2) as ds:
        yield ds


@pytest.fixture(scope="module")
def robot():
    return reachy()


def two_seats(robot, seconds: float = 4.0) -> Trajectory:
    """Two Reachy Minis: seat 0 nods, turns and sways its antennas (from rest, back to rest);
    seat 1 does the opposite at 0.7 of the size."""
    one, x = nodding_trajectory(robot, seconds=seconds, fps=50.0)
    q = one.tracks[0].positions
    rest_x = robot.kinematics.array("rest")
    other = joints_from_targets(robot, rest_x - 0.7 * (x - rest_x))
    for name in ("right_antenna", "left_antenna"):
        k = robot.joint_names.index(name)
        other[:, k] = robot.joints[k].rest - 0.7 * (q[:, k] - robot.joints[k].rest)
    return Trajectory(50.0, (RobotTrack(robot.name, robot.joint_names, q),
                             RobotTrack(robot.name, robot.joint_names, other)))


class Sampler:
    """Reads every daemon's state (/api/state/full) about every 50 ms while a run goes on."""

    def __init__(self, ds):
        self.ds, self.samples = ds, {i: [] for i in range(len(ds))}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.is_set():
            for i, d in enumerate(self.ds):
                with contextlib.suppress(Exception):  # a daemon killed on purpose
                    self.samples[i].append(d.state())
            time.sleep(0.05)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)


class Watcher:
    """What a watcher of `dyadbot live` sees (the `--web` page's inputs): every robot's
    commanded and present servo angles, about every 50 ms while the robots run."""

    def __init__(self):
        self.samples: list[tuple[dict, dict]] = []  # (positions(), present())

    def __call__(self, buses) -> None:
        def run():
            while buses.alive():
                self.samples.append((buses.positions(), buses.present()))
                time.sleep(0.05)
        threading.Thread(target=run, daemon=True).start()

    def pairs(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(N, J) commanded and present angles of `key` where both were reported."""
        both = [(q[key], p[key].q) for q, p in self.samples if key in q and key in p]
        return np.array([b[0] for b in both]), np.array([b[1] for b in both])


def _limits(robot):
    kin = robot.kinematics
    ant = [robot.joints[robot.joint_names.index(n)] for n in ("right_antenna", "left_antenna")]
    lower = np.r_[kin.array("lower"), [j.lower for j in ant]]
    upper = np.r_[kin.array("upper"), [j.upper for j in ant]]
    vmax = np.r_[kin.array("max_velocity"), [j.max_velocity for j in ant]]
    amax = np.r_[kin.array("max_acceleration"), [j.max_acceleration for j in ant]]
    return lower, upper, vmax, amax


def test_a_trajectory_on_two_daemons_arrives_within_the_limits_without_a_jump(pair, robot):
    for d in pair:
        d.put_to_sleep_pose()  # as a robot just switched on: asleep, antennas folded, limp
    traj = two_seats(robot)
    with Sampler(pair) as sampler:
        time.sleep(0.2)
        report = play_trajectory(traj, {KEYS[0]: pair[0].address, KEYS[1]: pair[1].address}, [robot, robot],
                                 PlayOptions(status=False, settings=StreamSettings(keep_commands=True)))
    assert report.exit_code == 0, report.fault
    assert set(report.robots) == set(KEYS)
    assert any("starts outside dyadbot's limits" in w for w in report.warnings)
    lower, upper, vmax, amax = _limits(robot)
    dt = 1 / 50.0
    from dyadbot.reachy.targets import ReachyLayout

    layout = ReachyLayout.of(robot, "test")
    for seat, (key, d) in enumerate(zip(KEYS, pair, strict=True)):
        res = report.robots[key]
        assert res.completed and res.stop_mode == "rest" and res.stop_reason == "end of trajectory"
        assert res.torque_off and not res.unanswered
        assert d.motors() == "disabled"
        print(f"\n{key}: {res.telemetry} {res.bus}")
        # one target a tick, each sent or (a starved sender) replaced by the next and counted;
        # the rate itself is a figure (docs/reachy-mini.md), not something a test can hold
        accounted = res.bus["targets_sent"] + res.bus["targets_replaced"]
        assert res.ticks - 1 <= accounted <= res.ticks, (res.bus, res.ticks)
        # every target sent: inside its limits, within its velocity and acceleration caps
        cmds = np.array(res.commands)
        assert np.all(cmds >= lower - 1e-9) and np.all(cmds <= upper + 1e-9)
        v = np.diff(cmds, axis=0) / dt
        assert np.all(np.abs(v) <= vmax * (1 + 1e-6) + 1e-9)
        assert np.all(np.abs(np.diff(v, axis=0)) <= amax * dt * (1 + 1e-6) + 1e-9)
        # the stream begins exactly where the start move ended: at the trajectory's first frame
        x, a = layout.split(ticks_from_track(traj.times, track_positions(traj, robot, seat), dt))
        assert np.allclose(cmds[0], np.r_[x[0], a[0]], atol=1e-6)
        mid = np.r_[x[len(x) // 3], a[len(x) // 3]]  # and it plays it through (a tick may be skipped)
        assert np.abs(cmds - mid).max(axis=1).min() < 0.02
        # what the daemon reports: the trajectory arrived (every state on the way is on the path,
        # and the whole swing of the body was reached)
        samples = sampler.samples[seat]
        path = np.c_[robot.kinematics.workspace.project(x).joints, -a]  # the daemon's joints, SDK antennas
        got = np.array([np.r_[s["head_joints"], s["antennas"]] for s in samples])
        at_first = np.flatnonzero(np.abs(got - path[0]).max(axis=1) < 0.02)
        assert at_first.size, "the start move never reached the first frame"
        near = np.min(np.abs(got[at_first[0]:, None, :] - path[None, :, :]).max(axis=2), axis=1)
        # (it ends at rest: the ease to rest stays there.) A state read between two targets sits
        # up to a step from each: rows are 20 ms apart, and a tick skipped on a busy machine is a step more
        assert np.percentile(near, 95) < 0.02 and near.max() < 0.08, (np.percentile(near, 95), near.max())
        assert got[:, 0].max() == pytest.approx(path[:, 0].max(), abs=0.02)
        assert got[:, 0].min() == pytest.approx(path[:, 0].min(), abs=0.02)
        # the start: it moved from the sleep pose, smoothly (no sample-to-sample jump faster than
        # the caps), into the first frame
        first = got[0]
        assert np.abs(first[7:]).min() > 3.0, first  # antennas folded: asleep
        t = np.array([s["t"] for s in samples])
        speeds = np.abs(np.diff(got, axis=0)) / np.maximum(np.diff(t), 0.02)[:, None]
        joint_vmax = np.r_[[robot.joints[i].max_velocity for i in layout.driven],
                           [robot.joints[i].max_velocity for i in layout.antennas]]
        assert np.all(speeds <= joint_vmax * 1.5), speeds.max(axis=0)


def test_a_robot_left_at_rest_starts_from_there(pair, robot):
    """After a run the robot is at rest (motors off): the next run starts with no note."""
    one, _ = nodding_trajectory(robot, seconds=1.0, fps=50.0)
    report = play_trajectory(one, {"reachy-mini": pair[0].address}, [robot], PlayOptions(status=False))
    report = play_trajectory(one, {"reachy-mini": pair[0].address}, [robot], PlayOptions(status=False))
    assert report.exit_code == 0 and report.warnings == [], report.warnings
    assert pair[0].motors() == "disabled"


def test_an_exception_mid_run_stops_the_robots_with_the_motors_off(pair, robot):
    traj = two_seats(robot, seconds=10.0)

    def boom(names):
        time.sleep(0.5)
        raise RuntimeError("boom")

    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="boom"):
        play_trajectory(traj, {KEYS[0]: pair[0].address, KEYS[1]: pair[1].address}, [robot, robot],
                        PlayOptions(status=False, on_armed=boom))
    assert time.monotonic() - t0 < 8.0  # stopped, not played to its end
    assert [d.motors() for d in pair] == ["disabled", "disabled"]
    a, b = pair[0].state(), pair[0].state()
    assert np.allclose(a["head_joints"], b["head_joints"])  # and still


def test_an_exception_in_a_control_loop_holds_then_turns_the_motors_off(pair, robot):
    from dyadbot.reachy.driver import TaskPlan
    from dyadbot.reachy.session import DaemonSession
    from dyadbot.reachy.targets import ReachyLayout

    one, _ = nodding_trajectory(robot, seconds=4.0, fps=50.0)
    x, a = ReachyLayout.of(robot, "reachy-mini").split(
        ticks_from_track(one.times, track_positions(one, robot), 1 / 50))

    class Breaks(TaskPlan):
        def target(self, k):
            if k == 40:
                raise ZeroDivisionError("a bug in a plan")
            return super().target(k)

    session = DaemonSession({"reachy-mini": robot}, {"reachy-mini": pair[1].address},
                            {"reachy-mini": StreamSettings(rate_hz=50.0)})
    try:
        session.open()
        session.start({"reachy-mini": Breaks(x, a)})
        while session.alive():
            session.join(0.1)
    finally:
        session.close()
    res = session.results["reachy-mini"]
    assert isinstance(res.error, ZeroDivisionError)
    assert res.stop_mode == "hold" and "internal error" in res.fault
    assert res.torque_off and pair[1].motors() == "disabled"
    assert 20 < res.ticks <= 40  # nothing sent after the exception (a busy machine may skip ticks)


@pytest.mark.parametrize("sig, line", [(signal.SIGTERM, "stopped: terminated (SIGTERM); motors are off"),
                                       (signal.SIGINT, "stopped: interrupted (Ctrl-C); motors are off")])
def test_sigterm_and_sigint_to_dyadbot_turn_the_motors_off_within_half_a_second(pair, robot, tmp_path, sig, line):
    path, tele = tmp_path / "nod.npz", tmp_path / "run.jsonl"
    nodding_trajectory(robot, seconds=20.0, fps=50.0)[0].save(path)
    d = pair[0]
    play = dyadbot_cli("play", str(path), "--force", "--quiet", "--port", f"reachy-mini={d.address}",
                       "--telemetry", str(tele))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (tele.exists() and '"telemetry"' in tele.read_text()):
            assert play.poll() is None, play.stderr.read()
            time.sleep(0.05)
        assert d.motors() == "enabled"
        t_sig = time.monotonic()
        play.send_signal(sig)
        while d.motors() != "disabled" and time.monotonic() - t_sig < 10:
            pass
        t_off = time.monotonic()
        _, err = play.communicate(timeout=30)
    finally:
        if play.poll() is None:
            play.kill()
    print(f"\n{sig.name} → motors off: {t_off - t_sig:.3f} s")
    assert play.returncode == 130, err
    assert err.strip().splitlines()[-1] == line, err
    assert t_off - t_sig <= 0.5


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_dyadbot_killed_or_stopped_mid_run_leaves_no_motor_on(pair, robot, tmp_path, sig):
    """The guard process turns the motors off when dyadbot dies (SIGKILL: at once) or stops
    (SIGSTOP: after a second without its heartbeat)."""
    path, tele = tmp_path / "nod.npz", tmp_path / "run.jsonl"
    nodding_trajectory(robot, seconds=20.0, fps=50.0)[0].save(path)
    d = pair[1]
    play = dyadbot_cli("play", str(path), "--force", "--quiet", "--port", f"reachy-mini={d.address}",
                       "--telemetry", str(tele))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (tele.exists() and '"telemetry"' in tele.read_text()):
            assert play.poll() is None, play.stderr.read()
            time.sleep(0.05)
        assert d.motors() == "enabled"
        t_sig = time.monotonic()
        play.send_signal(sig)
        while d.motors() != "disabled" and time.monotonic() - t_sig < 10:
            time.sleep(0.005)
        t_off = time.monotonic()
    finally:
        play.kill()
        play.communicate(timeout=30)
    print(f"\n{sig.name} of dyadbot → motors off (by the guard): {t_off - t_sig:.3f} s")
    assert d.motors() == "disabled"
    # 0.16-0.17 s (SIGKILL) and 1.0 s (SIGSTOP) here; a machine at load 10 has taken 1.06 s for SIGKILL
    assert t_off - t_sig <= (1.5 if sig == signal.SIGKILL else 2.0)


def test_a_daemon_killed_mid_run_is_one_line_and_the_other_robot_stops_softly(pair, robot, tmp_path):
    victim = wait_ready(launch_daemon(tmp_path / "victim"))
    try:
        path, tele = tmp_path / "two.npz", tmp_path / "run.jsonl"
        two_seats(robot, seconds=20.0).save(path)
        play = dyadbot_cli("play", str(path), "--force", "--quiet", "--port", f"reachy-mini={victim.address}",
                           "--port", f"reachy-mini={pair[1].address}", "--telemetry", str(tele))
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (tele.exists() and '"telemetry"' in tele.read_text()):
                assert play.poll() is None, play.stderr.read()
                time.sleep(0.05)
            t_kill = time.monotonic()
            victim.kill()
            while pair[1].motors() != "disabled" and time.monotonic() - t_kill < 10:
                time.sleep(0.005)
            t_other = time.monotonic()
            _, err = play.communicate(timeout=30)
        finally:
            if play.poll() is None:
                play.kill()
    finally:
        victim.stop()
    print(f"\ndaemon killed → the other robot's motors off: {t_other - t_kill:.3f} s")
    assert play.returncode == 1, err
    lines = [line for line in err.strip().splitlines() if not line.startswith("warning: ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert f"daemon at {victim.address} went away mid-run" in lines[0], lines[0]
    assert "could not be turned off" in lines[0] and "reachy-mini@1" not in lines[0], lines[0]
    assert "Traceback" not in err
    assert pair[1].motors() == "disabled" and t_other - t_kill <= 1.0


# --- bad input: one line, exit code 2, nothing moved --------------------------------------------

def _cli(capsys, *args) -> tuple[int, list[str]]:
    from dyadbot.cli.main import main

    code = main(list(args))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, [line for line in err.strip().splitlines() if line]


@pytest.fixture(scope="module")
def nod_file(tmp_path_factory, robot):
    path = tmp_path_factory.mktemp("traj") / "nod.npz"
    nodding_trajectory(robot, seconds=1.0, fps=50.0)[0].save(path)
    return path


@pytest.mark.parametrize("where, says", [
    ("daemon://127.0.0.1:{free}", "no Reachy Mini daemon answers at daemon://127.0.0.1:{free}"),
    ("daemon://127.0.0.1:notaport", "the port must be a number"),
    ("daemon://", "names no host"),
    ("http://127.0.0.1:8000", "a Reachy Mini daemon is named daemon://HOST:PORT"),
])
def test_a_daemon_that_is_not_there_or_misnamed_is_one_line_and_exit_2(capsys, nod_file, where, says):
    from reachy_daemons import free_port

    free = free_port()
    code, lines = _cli(capsys, "play", str(nod_file), "--force", "--port", "reachy-mini=" + where.format(free=free))
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert says.format(free=free) in lines[0], lines[0]


def test_something_else_on_the_port_is_refused(capsys, nod_file, tmp_path):
    """An HTTP server that is not a daemon (it answers 404 to the daemon's API)."""
    import http.server

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        code, lines = _cli(capsys, "play", str(nod_file), "--force", "--port",
                           f"reachy-mini=daemon://127.0.0.1:{server.server_address[1]}")
    finally:
        server.shutdown()
        server.server_close()
    assert code == 2 and len(lines) == 1, lines
    assert "refused GET /api/daemon/status (HTTP 404: File not found)" in lines[0], lines[0]


def test_a_daemon_whose_backend_is_stopped_refuses_and_nothing_moves(capsys, nod_file, tmp_path):
    d = wait_ready(launch_daemon(tmp_path / "stopped"))
    try:
        d.post("/api/daemon/stop?goto_sleep=false", timeout=30)
        deadline = time.monotonic() + 30
        while d.get("/api/daemon/status")["state"] == "running" and time.monotonic() < deadline:
            time.sleep(0.1)
        code, lines = _cli(capsys, "play", str(nod_file), "--force", "--port", f"reachy-mini={d.address}")
    finally:
        d.stop()
    assert code == 2 and len(lines) == 1, lines
    assert f"the Reachy Mini daemon at {d.address} is 'stopped', not running" in lines[0], lines[0]


def test_the_wrong_robot_or_a_shared_daemon_or_a_mix_is_refused(capsys, pair, robot, tmp_path):
    from bus_fixtures import gentle_trajectory

    from dyadbot.robot import load_robot

    before = pair[0].state()  # nothing below may move it or switch its motors
    dxl = tmp_path / "dxl.npz"
    gentle_trajectory([load_robot("desk-dxl")]).save(dxl)
    code, lines = _cli(capsys, "play", str(dxl), "--force", "--port", f"desk-dxl={pair[0].address}")
    assert code == 2 and "desk-dxl is not a Reachy Mini" in lines[-1], lines

    two = tmp_path / "two.npz"
    two_seats(robot, seconds=1.0).save(two)
    code, lines = _cli(capsys, "play", str(two), "--force", "--port", f"reachy-mini={pair[0].address}",
                       "--port", f"reachy-mini@1={pair[0].address}")
    assert code == 2 and "is given for two robots" in lines[-1], lines
    code, lines = _cli(capsys, "play", str(two), "--force", "--port", f"reachy-mini={pair[0].address}",
                       "--port", f"reachy-mini={pair[0].address}/")
    assert code == 2 and "each Reachy Mini has a daemon of its own" in lines[-1], lines
    from dyadbot.bus.emulator import BusEmulator

    emu = BusEmulator.for_robot(robot).start()  # a serial bus for the other seat
    try:
        code, lines = _cli(capsys, "play", str(two), "--force", "--port", f"reachy-mini={pair[0].address}",
                           "--port", f"reachy-mini={emu.path}")
    finally:
        emu.stop()
    assert code == 2 and "one run drives either daemons or serial buses" in lines[-1], lines

    code, lines = _cli(capsys, "scan", "--port", pair[0].address)
    assert code == 2 and "this command works on a serial servo bus" in lines[-1], lines
    after = pair[0].state()
    assert np.array_equal(after["head_joints"], before["head_joints"]) and after["mode"] == before["mode"]


def test_live_drives_two_reachy_minis_through_their_daemons(pair, robot):
    """`dyadbot live` on two daemons: generated motion reaches both robots (read back), within
    the limits, and the end of the recording eases them to rest with the motors off."""
    from live_helpers import MODEL, SR, conversation, fast_live

    from dyadbot.generator import load_model
    from dyadbot.live.file_source import FileSource
    from dyadbot.live.loop import run_live

    audio = conversation(4.0, [(0, 0.2, 2.0), (1, 2.1, 3.8)])
    watcher = Watcher()
    with Sampler(pair) as sampler:
        report = run_live(FileSource(samples=audio, sr=SR), load_model(MODEL), [robot, robot],
                          {KEYS[0]: pair[0].address, KEYS[1]: pair[1].address},
                          options=fast_live(rate_hz=50.0, delay_s=0.8,  # room for a busy machine
                                            on_started=watcher))
    assert report.exit_code == 0 and report.ended, (report.fault, report.audio_error)
    assert set(report.robots) == set(KEYS)
    lower, upper, *_ = _limits(robot)
    for seat, key in enumerate(KEYS):
        r, f = report.robots[key], report.feeds[key]
        assert r.stop_mode == "rest" and r.torque_off and pair[seat].motors() == "disabled"
        assert f["goals_played"] > 50, f
        from dyadbot.reachy.daemon_client import DaemonState
        from dyadbot.reachy.targets import from_state

        states = [np.r_[from_state(DaemonState(s["head_pose"], s["body_yaw"], s["antennas"], s["head_joints"],
                                               s["mode"]))] for s in sampler.samples[seat]]
        inside = [bool(np.all(v >= lower - 1e-3) and np.all(v <= upper + 1e-3)) for v in states]
        first = inside.index(True)  # the start move brought it in from the sleep pose ...
        assert all(inside[first:])  # ... and it stayed within the limits from then on
        assert np.ptp(np.array(states[first:]), axis=0).max() > 0.01  # it moved with the voices
        # what the live page is given: the daemon's pushed joint positions beside the command,
        # the same where the command stood still over the two samples before (0.1 s)
        q, present = watcher.pairs(key)
        assert len(q) >= 10, len(q)
        step = np.abs(np.diff(q, axis=0)) < 0.005
        still = step[1:] & step[:-1]
        assert not np.array_equal(present, q)  # pushed by the daemon, not the command copied
        assert still.sum() >= 20, still.sum()
        assert np.abs(present[2:] - q[2:])[still].max() < 0.03


def test_replay_drives_two_reachy_minis_through_their_daemons(pair, tmp_path, capsys):
    """`replay MOTION --port ...`: retarget, the MuJoCo check, then both daemons, one per seat."""
    from dyadbot.cli.main import main
    from dyadbot.demo_motion import scripted_exchange

    motion = tmp_path / "talk.npz"
    scripted_exchange(duration=2.0).save(motion)
    code = main(["replay", str(motion), "--robots", "reachy-mini,reachy-mini",
                 "--port", f"reachy-mini@1={pair[1].address}", "--port", f"reachy-mini@0={pair[0].address}"])
    err = capsys.readouterr().err
    assert code == 0, err
    summary = [line for line in err.splitlines() if " on daemon://" in line]
    assert sorted(line.split(" on ")[0] for line in summary) == list(KEYS), err
    for key, d in zip(KEYS, pair, strict=True):  # each seat on the daemon it was given
        line = next(x for x in summary if x.startswith(key))
        assert f"on {d.address}:" in line and "stopped (rest: end of trajectory), motors off" in line, line
    assert [d.motors() for d in pair] == ["disabled", "disabled"]


def test_run_and_live_refuse_an_absent_daemon_before_any_long_work(capsys):
    from reachy_daemons import free_port

    wav = "dyadbot/examples/conversation.wav"
    where = f"daemon://127.0.0.1:{free_port()}"
    for args in (["run", wav, "--robots", "reachy-mini,reachy-mini", "--port", f"reachy-mini={where}"],
                 ["live", "--input-file", wav, "--robots", "reachy-mini,reachy-mini", "--port", f"reachy-mini={where}",
                  "--emulate"]):
        t0 = time.monotonic()
        code, lines = _cli(capsys, *args)
        assert code == 2 and len(lines) == 1 and f"no Reachy Mini daemon answers at {where}" in lines[0], lines
        assert time.monotonic() - t0 < 10  # no generation, no model loaded


def test_ctrl_c_during_the_start_move_stops_it_with_the_motors_off(pair, robot, tmp_path):
    d = pair[0]
    d.put_to_sleep_pose()  # the start move from here takes 1.8 s
    path = tmp_path / "nod.npz"
    nodding_trajectory(robot, seconds=5.0, fps=50.0)[0].save(path)
    asleep = d.state()["antennas"]
    play = dyadbot_cli("play", str(path), "--force", "--quiet", "--port", f"reachy-mini={d.address}")
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and np.abs(d.state()["antennas"] - asleep).max() < 0.2:
            assert play.poll() is None, play.stderr.read()
            time.sleep(0.02)
        play.send_signal(signal.SIGINT)
        _, err = play.communicate(timeout=30)
    finally:
        if play.poll() is None:
            play.kill()
    assert play.returncode == 130, err
    assert err.strip().splitlines()[-1] == "stopped: interrupted (Ctrl-C); motors are off", err
    assert d.motors() == "disabled"
    a, b = d.state(), (time.sleep(0.2), d.state())[1]
    assert np.allclose(a["antennas"], b["antennas"]) and np.abs(a["antennas"]).min() > 0.3  # stopped midway
