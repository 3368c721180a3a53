"""The replay commands end to end, and bad input: one line, exit code 2, no partial file."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from dyadbot.cli.main import main
from dyadbot.demo_motion import scripted_exchange
from dyadbot.robot import SHIPPED_DIR
from dyadbot.trajectory import Trajectory


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("motion") / "talk.npz"
    scripted_exchange(duration=3.0).save(path)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_robots_lists_joints_and_limits(capsys):
    code, out, _ = run(capsys, "robots")
    assert code == 0 and "desk-dxl" in out and "left_shoulder_pitch" in out and "desk-sts" in out
    code, out, _ = run(capsys, "robots", "--json")
    names = {r["name"] for r in json.loads(out)}
    assert {"desk-dxl", "desk-sts"} <= names


def test_retarget_then_check_then_render(capsys, tmp_path, motion_file):
    traj_path = tmp_path / "traj.npz"
    code, out, _ = run(capsys, "retarget", motion_file, "-o", traj_path, "--csv", tmp_path / "t.csv")
    assert code == 0 and traj_path.is_file() and (tmp_path / "t.csv").is_file()
    traj = Trajectory.load(traj_path)
    assert traj.robots == ("desk-dxl", "desk-sts") and traj.n_frames == 300
    code, out, _ = run(capsys, "check", traj_path, "--json")
    report = json.loads(out)
    assert code == 0, report
    code, out, _ = run(capsys, "render", traj_path, "-o", tmp_path / "v.mp4", "--plot",
                       tmp_path / "p.png", "--quiet", "--size", "160x96")
    assert code == 0 and (tmp_path / "v.mp4").stat().st_size > 0 and (tmp_path / "p.png").is_file()


def test_single_person_drives_one_robot_or_both_with_mirror(capsys, tmp_path, motion_file):
    from dyadbot.motion import DyadMotion

    solo = tmp_path / "solo.npz"
    DyadMotion.load(motion_file).person(0).save(solo)
    code, _, err = run(capsys, "retarget", solo, "-o", tmp_path / "one.npz")
    assert code == 0 and "--mirror" in err
    assert Trajectory.load(tmp_path / "one.npz").robots == ("desk-dxl",)
    code, _, _ = run(capsys, "retarget", solo, "--mirror", "-o", tmp_path / "two.npz")
    assert code == 0 and Trajectory.load(tmp_path / "two.npz").robots == ("desk-dxl", "desk-sts")


def _bad_files(tmp_path):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    good = tmp_path / "good.npz"
    scripted_exchange(duration=1.0).save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:300])
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, poses=np.zeros((30, 150)), mocap_frame_rate=30.0)
    nan = tmp_path / "nan.npz"
    np.savez(nan, poses=np.full((30, 165), np.nan), trans=np.zeros((30, 3)),
             betas=np.zeros(10), expressions=np.zeros((30, 100)), mocap_frame_rate=30.0)
    return {"missing": tmp_path / "nope.npz", "empty": empty, "truncated": truncated,
            "wrong-shape": wrong, "nan": nan}


@pytest.mark.parametrize("kind", ["missing", "empty", "truncated", "wrong-shape", "nan"])
@pytest.mark.parametrize("cmd", ["retarget", "replay", "check", "render"])
def test_bad_files_give_one_line_and_exit_2(capsys, tmp_path, kind, cmd):
    bad = _bad_files(tmp_path)[kind]
    out_file = tmp_path / ("out.mp4" if cmd == "render" else "out.npz")
    argv = {"retarget": ["retarget", bad, "-o", out_file],
            "replay": ["replay", bad, "-o", out_file],
            "check": ["check", bad],
            "render": ["render", bad, "-o", out_file]}[cmd]
    code, out, err = run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(bad.name) in lines[0]
    assert not out_file.exists()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_unknown_robot_and_bad_toml(capsys, tmp_path, motion_file):
    code, _, err = run(capsys, "retarget", motion_file, "--robots", "desk-dxl,robo9000", "-o", tmp_path / "o.npz")
    assert code == 2 and "robo9000" in err and "desk-sts" in err and len(err.strip().splitlines()) == 1
    bot = tmp_path / "bot"
    shutil.copytree(SHIPPED_DIR / "desk-dxl", bot)
    (bot / "robot.toml").write_text((bot / "robot.toml").read_text().replace("[servo]", "[servo"))
    code, _, err = run(capsys, "retarget", motion_file, "--robots", f"{bot},desk-sts", "-o", tmp_path / "o.npz")
    assert code == 2 and "invalid TOML" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.parametrize("argv, text", [
    (["retarget", "M", "-o", "out.txt"], ".npz"),
    (["retarget", "M", "-o", "no/such/dir/out.npz"], "does not exist"),
    (["retarget", "M", "-o", "o.npz", "--rate", "fast"], "--rate"),
    (["render", "T", "-o", "o.mp4", "--size", "big"], "--size"),
    (["retarget"], "required"),
])
def test_bad_arguments_exit_2(capsys, tmp_path, motion_file, argv, text, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [str(motion_file) if a in ("M", "T") else a for a in argv]
    with pytest.raises(SystemExit) as e:
        sys.exit(main(argv))
    assert e.value.code == 2 and text in capsys.readouterr().err


def test_no_traceback_from_the_installed_command(tmp_path):
    """The real console entry point, in a fresh process: one line on stderr, exit code 2."""
    (tmp_path / "bad.npz").write_bytes(b"garbage")
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "osmesa"))
    r = subprocess.run([sys.executable, "-m", "dyadbot.cli.main", "replay", str(tmp_path / "bad.npz")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_help_of_every_command_has_an_example(capsys):
    """Every leaf command (groups like `corpus synth` included) shows an example in --help."""
    import argparse

    from dyadbot.cli.main import build_parser

    def leaves(parser, name):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            yield name, parser
        for action in subs:
            for child_name, child in action.choices.items():
                yield from leaves(child, f"{name} {child_name}")

    found = list(leaves(build_parser(), "dyadbot"))
    assert len(found) >= 6
    for name, parser in found:
        assert "Example:" in parser.format_help(), name


def test_replay_to_a_missing_port_fails_before_any_work(capsys, tmp_path, motion_file):
    code, out, err = run(capsys, "replay", motion_file, "-o", tmp_path / "t.npz",
                         "--port", "desk-dxl=/dev/ttyNOPE", "--port", "desk-sts=/dev/ttyNOPE2")
    assert code == 2 and "/dev/ttyNOPE" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.npz").exists() and out == ""
