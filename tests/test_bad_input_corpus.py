"""The bad-input corpus, generated here: every case through the CLI gives one clear `error:`
line on stderr, exit code 2, no traceback, nothing on stdout, no output file (whole or
partial), and nothing written to the working folder.

Cases: trajectories that try to choose a robot.toml, robot.toml and MJCF files a servo or
MuJoCo cannot honour, size and rate bombs, read-only outputs for every command that writes
files, and the messages that used to mislead (a folder given as a file, random bytes as an
npz, white noise called silent, a non-port given as a serial port).
"""

from __future__ import annotations

import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import bad_inputs as b
import numpy as np
import pytest

from dyadbot.cli.main import main
from dyadbot.npz import write_npz
from dyadbot.robot import load_robot
from dyadbot.trajectory import RobotTrack, Trajectory


@dataclass
class Case:
    argv: Callable[[dict], list[str]]  # from the corpus files (`F`) to the command line
    text: str  # the error line contains this
    env: dict = field(default_factory=dict)
    absent: tuple[str, ...] = ()  # keys of F that must not exist afterwards
    not_text: str | None = None  # the error line must not contain this
    emulator: bool = False  # needs an emulated desk-dxl bus (F["port"])


def _writable(folder: Path) -> bool:
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


@pytest.fixture(scope="module")
def F(tmp_path_factory) -> dict:
    """Every file of the corpus (made once per module)."""
    d = tmp_path_factory.mktemp("corpus")
    out = d / "out"
    out.mkdir()
    f: dict = {"d": d, "out": out}
    f["motion"] = b.save_arrays(d / "talk.npz", b.beat2_arrays())
    dxl = load_robot("desk-dxl")
    good = Trajectory(50.0, (RobotTrack("desk-dxl", dxl.joint_names, np.zeros((50, len(dxl.joints)))),))
    good.save(d / "good.npz")
    f["traj"] = d / "good.npz"
    wild = np.column_stack([np.full(30, j.upper + 1.0) * np.sin(20 * np.arange(30) / 30) for j in dxl.joints])
    Trajectory(30.0, (RobotTrack("desk-dxl", dxl.joint_names, wild),)).save(d / "wild.npz")
    f["wild"] = d / "wild.npz"
    evil = b.robot_copy(d / "evil", lambda s: s.replace("lower = -1.0\nupper = 1.0", "lower = -3.0\nupper = 3.0", 1))
    arrays = b.trajectory_arrays(robots_entry=str(evil))
    arrays["positions_0"][:, 0] = np.linspace(0, 2.5, 50)
    write_npz(d / "crafted.npz", arrays)
    f["crafted"] = d / "crafted.npz"
    f["sts_as_dxl"] = b.robot_copy(d / "other", source="desk-sts", name="desk-dxl")
    for case, (edit, _) in b.TOML_CASES.items():
        f[f"toml:{case}"] = b.robot_copy(d / "toml" / case.replace(" ", "_"), edit)
    for case, (edit, _) in b.MJCF_CASES.items():
        f[f"mjcf:{case}"] = b.robot_copy(d / "mjcf" / case.replace(" ", "_"), edit_mjcf=edit)
    b.robot_copy(d / "config" / "robots", lambda s: s.replace('name = "alias"', 'name = "other-name"'), name="alias")
    f["config"] = d / "config"
    for name, (path, kind, text) in b.bombs(d).items():
        f[f"bomb:{name}"] = (path, kind, text)
    show = d / "clip.pkl"
    import pickle

    show.write_bytes(pickle.dumps({"global_orient": np.zeros((40, 3)), "body_pose_axis": np.zeros((40, 63))}))
    f["show"] = show
    f["folder"] = d / "a_folder.npz"
    f["folder"].mkdir()
    rng = np.random.default_rng(0)
    f["random"] = d / "random.npz"
    f["random"].write_bytes(rng.bytes(4096))
    f["objects"] = d / "objects.npz"
    np.savez(f["objects"], poses=np.array([{"a": 1}], dtype=object), mocap_frame_rate=30.0)
    f["noise"] = b.wav(d / "noise.wav", seconds=3.0, noise=True)
    f["file_port"] = d / "not_a_port"
    f["file_port"].write_text("x")
    ro = d / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if _writable(ro):  # root ignores permissions: use a folder the kernel never lets anyone write
        ro.chmod(0o755)
        ro = Path("/sys")
        if not _writable(ro) and ro.is_dir():
            f["ro"] = ro
    else:
        f["ro"] = ro
    yield f
    (d / "ro").chmod(0o755)


def _ro(f: dict, name: str) -> str:
    if "ro" not in f:
        pytest.skip("no read-only folder on this machine")
    return str(f["ro"] / name)


def _trust() -> dict[str, Case]:
    c = {f"trajectory names a robot.toml path: {cmd}": Case(
        lambda f, cmd=cmd: {"check": ["check", str(f["crafted"])],
                            "play --dry-run": ["play", str(f["crafted"]), "--dry-run"],
                            "play on a port": ["play", str(f["crafted"]), "--port", "desk-dxl=/dev/ttyUSB0", "--force"],
                            "render": ["render", str(f["crafted"]), "-o", str(f["out"] / "crafted.mp4")]}[cmd],
        "is a path, not a robot name", absent=("out:crafted.mp4",))
        for cmd in ("check", "play --dry-run", "play on a port", "render")}
    c["--robots gives another robot"] = Case(lambda f: ["check", str(f["traj"]), "--robots", "desk-sts"],
                                             "is for robot 'desk-dxl', but --robots gives 'desk-sts'")
    c["--robots gives other joints"] = Case(lambda f: ["play", str(f["traj"]), "--dry-run", "--robots", str(f["sts_as_dxl"])],
                                            "joint names do not match")
    c["--robots gives two robots for one track"] = Case(
        lambda f: ["render", str(f["traj"]), "--robots", "desk-dxl,desk-sts", "-o", str(f["out"] / "two.mp4")],
        "1 robot track(s)", absent=("out:two.mp4",))
    for case, (_, text) in b.TOML_CASES.items():
        c[f"robot.toml: {case}"] = Case(
            lambda f, case=case: ["retarget", str(f["motion"]), "--robots", str(f[f"toml:{case}"]),
                                  "-o", str(f["out"] / "t.npz")], text, absent=("out:t.npz",))
    for case, (_, text) in b.MJCF_CASES.items():
        c[f"MJCF: {case}"] = Case(
            lambda f, case=case: ["play", str(f["traj"]), "--dry-run", "--robots", str(f[f"mjcf:{case}"])], text)
    c["installed robot in a folder of another name"] = Case(
        lambda f: ["retarget", str(f["motion"]), "--robots", "alias", "-o", str(f["out"] / "t.npz")],
        "its folder is 'alias'", env={"DYADBOT_CONFIG": "{config}"}, absent=("out:t.npz",))
    return c


def _bombs() -> dict[str, Case]:
    c = {}
    for name, (kind, text) in b.BOMBS.items():
        if kind == "motion":
            c[f"bomb: {name}"] = Case(lambda f, name=name: ["retarget", str(f[f"bomb:{name}"][0]), "-o",
                                                            str(f["out"] / "t.npz")], text, absent=("out:t.npz",))
        elif kind == "trajectory":
            for cmd in ("check", "render", "play --dry-run"):
                c[f"bomb: {name}: {cmd}"] = Case(
                    lambda f, name=name, cmd=cmd: {"check": ["check", str(f[f"bomb:{name}"][0])],
                                                   "render": ["render", str(f[f"bomb:{name}"][0]), "-o", str(f["out"] / "v.mp4")],
                                                   "play --dry-run": ["play", str(f[f"bomb:{name}"][0]), "--dry-run"]}[cmd],
                    text, absent=("out:v.mp4",))
        else:
            c[f"bomb: {name}"] = Case(lambda f, name=name: ["generate", str(f[f"bomb:{name}"][0]), "-o",
                                                            str(f["out"] / "m.npz"), "--quiet"], text, absent=("out:m.npz",))
    c["--fps 0.001"] = Case(lambda f: ["retarget", str(f["show"]), "--fps", "0.001", "-o", str(f["out"] / "t.npz")],
                            "outside 1..1000 fps", absent=("out:t.npz",))
    c["--fps 1e9"] = Case(lambda f: ["replay", str(f["show"]), "--fps", "1e9"], "outside 1..1000 fps")
    c["retarget would make too many samples"] = Case(
        lambda f: ["retarget", str(f["motion"]), "--mirror", "--rate", "1000", "-o", str(f["out"] / "t.npz")],
        "lower --rate", env={"DYADBOT_MAX_FRAMES": "1000"}, absent=("out:t.npz",))
    c["--video-fps 1e9"] = Case(lambda f: ["render", str(f["traj"]), "-o", str(f["out"] / "v.mp4"), "--video-fps", "1e9"],
                                "--video-fps", absent=("out:v.mp4",))
    c["a cap that is not a number"] = Case(lambda f: ["check", str(f["traj"])], "DYADBOT_MAX_FPS",
                                           env={"DYADBOT_MAX_FPS": "fast"})
    return c


def _read_only() -> dict[str, Case]:
    M = "motion"
    cmds = {
        "retarget -o": lambda f: ["retarget", str(f[M]), "-o", _ro(f, "t.npz")],
        "retarget --csv (after a writable -o)": lambda f: ["retarget", str(f[M]), "-o", str(f["out"] / "t.npz"),
                                                           "--csv", _ro(f, "t.csv")],
        "check --report": lambda f: ["check", str(f["traj"]), "--report", _ro(f, "r.json")],
        "render -o": lambda f: ["render", str(f["traj"]), "-o", _ro(f, "v.mp4")],
        "render --plot (after a writable -o)": lambda f: ["render", str(f["traj"]), "-o", str(f["out"] / "v.mp4"),
                                                          "--plot", _ro(f, "p.png")],
        "replay -o": lambda f: ["replay", str(f[M]), "-o", _ro(f, "t.npz")],
        "replay --video": lambda f: ["replay", str(f[M]), "--video", _ro(f, "v.mp4")],
        "replay --plot": lambda f: ["replay", str(f[M]), "--plot", _ro(f, "p.png")],
        "replay --report (after a writable -o)": lambda f: ["replay", str(f[M]), "-o", str(f["out"] / "t.npz"),
                                                            "--report", _ro(f, "r.json")],
        "generate -o": lambda f: ["generate", str(f["noise"]), "-o", _ro(f, "m.npz")],
        "run --trajectory": lambda f: ["run", str(f["noise"]), "--trajectory", _ro(f, "t.npz")],
        "run --video": lambda f: ["run", str(f["noise"]), "--video", _ro(f, "v.mp4")],
        "demo -o": lambda f: ["demo", "-o", _ro(f, "demo"), "--scripted"],
        "corpus synth -o": lambda f: ["corpus", "synth", "--hours", "0.001", "-o", _ro(f, "corpus")],
        "evaluate -o": lambda f: ["evaluate", "--baselines-only", "--data", str(f["d"]), "-o", _ro(f, "e.md")],
        "evaluate --json": lambda f: ["evaluate", "--baselines-only", "--data", str(f["d"]), "--json", _ro(f, "e.json")],
        "train vqvae -o": lambda f: ["train", "vqvae", "--stream", "speaker_body", "--data", str(f["d"]), "-o", _ro(f, "run")],
        "train fgd -o": lambda f: ["train", "fgd", "--data", str(f["d"]), "-o", _ro(f, "run")],
        "export -o": lambda f: ["export", str(f["d"]), "-o", _ro(f, "model")],
        "record -o": lambda f: ["record", "--robot", "desk-dxl", "--port", f["port"], "-o", _ro(f, "r.npz"),
                                "--duration", "0.2", "--quiet"],
        "calibrate --output": lambda f: ["calibrate", "--robot", "desk-dxl", "--port", f["port"], "--yes",
                                         "--output", _ro(f, "cal.json")],
    }
    return {f"read-only output: {name}": Case(argv, "cannot write into folder", absent=("out:t.npz", "out:v.mp4"),
                                              emulator=name.split()[0] in ("record", "calibrate"))
            for name, argv in cmds.items()}


def _messages() -> dict[str, Case]:
    return {
        "a folder as a motion file": Case(lambda f: ["retarget", str(f["folder"]), "-o", str(f["out"] / "t.npz")],
                                          "is a folder", not_text="not found"),
        "a folder as a trajectory": Case(lambda f: ["check", str(f["folder"])], "is a folder", not_text="not found"),
        "random bytes as a motion .npz": Case(lambda f: ["retarget", str(f["random"]), "-o", str(f["out"] / "t.npz")],
                                              "not a valid .npz file", not_text="pickled"),
        "random bytes as a trajectory": Case(lambda f: ["play", str(f["random"]), "--dry-run"],
                                             "not a valid .npz file", not_text="pickled"),
        "an npz of Python objects": Case(lambda f: ["retarget", str(f["objects"]), "-o", str(f["out"] / "t.npz")],
                                         "pickled Python objects"),
        "white noise has sound, not silence": Case(lambda f: ["generate", str(f["noise"]), "-o", str(f["out"] / "m.npz"),
                                                              "--quiet"], "no voiced speech", not_text="silent",
                                                   absent=("out:m.npz",)),
        "/dev/null as a serial port": Case(lambda f: ["play", str(f["traj"]), "--port", "desk-dxl=/dev/null", "--force"],
                                           "is not a serial port", not_text="another program"),
        "a regular file as a serial port": Case(lambda f: ["play", str(f["traj"]), "--port", f"desk-dxl={f['file_port']}",
                                                           "--force"], "is not a serial port", not_text="another program"),
        "/dev/null to scan": Case(lambda f: ["scan", "--port", "/dev/null", "--quiet"], "is not a serial port"),
        "play --dry-run runs the MuJoCo check": Case(lambda f: ["play", str(f["wild"]), "--dry-run"], "MuJoCo check failed"),
    }


CASES: dict[str, Case] = {**_trust(), **_bombs(), **_read_only(), **_messages()}


@pytest.fixture
def port():
    from bus_fixtures import emulators

    with emulators([load_robot("desk-dxl")]) as emus:
        yield emus["desk-dxl"].path


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input(name, F, capsys, tmp_path, monkeypatch, request):
    case = CASES[name]
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    for key, value in case.env.items():
        monkeypatch.setenv(key, value.format(config=F["config"]))
    files = dict(F)
    if case.emulator:
        files["port"] = request.getfixturevalue("port")
    argv = case.argv(files)
    before = sorted(p.name for p in F["out"].iterdir())
    code = main(argv)
    out, err = capsys.readouterr()
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2, (argv, out, err)
    assert "Traceback" not in err and len(lines) == 1 and lines[0].startswith("error: "), err
    assert case.text in lines[0], lines[0]
    assert case.not_text is None or case.not_text not in lines[0], lines[0]
    assert out == "", out
    assert not list(cwd.iterdir()), "nothing may be written to the working folder"
    assert sorted(p.name for p in F["out"].iterdir()) == before, "an output file was left"
    for key in case.absent:
        assert not (F["out"] / key.split(":", 1)[1]).exists()


def test_the_corpus_covers_every_kind(F):
    kinds = {name.split(":")[0] for name in CASES}
    assert {"robot.toml", "MJCF", "bomb", "read-only output"} <= kinds
    assert len(CASES) >= 80


def test_no_stop_other_says_only_one_robot_stopped():
    from bus_fixtures import emulators, fast_options, gentle_trajectory, robots

    from dyadbot.bus.play import play_trajectory

    rs = robots()
    opts = fast_options(100.0)
    opts.stop_others_on_fault = False
    with emulators(rs) as emus:
        opts.on_armed = lambda _: threading.Timer(0.4, emus["desk-dxl"].remove_servo, (7,)).start()
        report = play_trajectory(gentle_trajectory(rs, seconds=1.5), {n: e.path for n, e in emus.items()},
                                 rs, opts)
    assert report.exit_code == 1 and report.robots["desk-sts"].completed
    assert "the robots were stopped" not in report.fault
    assert "desk-dxl was stopped (the other robot goes on)" in report.fault


def test_stop_other_still_says_both_stopped():
    from bus_fixtures import emulators, fast_options, gentle_trajectory, robots

    from dyadbot.bus.play import play_trajectory

    rs = robots()
    opts = fast_options(100.0)
    with emulators(rs) as emus:
        opts.on_armed = lambda _: threading.Timer(0.4, emus["desk-dxl"].remove_servo, (7,)).start()
        report = play_trajectory(gentle_trajectory(rs, seconds=1.5), {n: e.path for n, e in emus.items()},
                                 rs, opts)
    assert report.exit_code == 1 and "the robots were stopped" in report.fault
