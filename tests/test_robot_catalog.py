"""`dyadbot robots` lists every robot that loads and one line per broken robot.toml, instead of
stopping at the first broken one; it fails (exit 2) only when no robot loads at all."""

from __future__ import annotations

import json

from bad_inputs import robot_copy
from reachy_helpers import HAVE_REACHY
from third_party_robot import NAME, make_robot

from dyadbot.cli.main import main

# the shipped robots that load here: reachy-mini only with the `reachy` extra, otherwise it is
# one more `broken:` line (tests/test_reachy_errors.py checks that line)
SHIPPED_OK = {"desk-dxl", "desk-sts"} | ({"reachy-mini"} if HAVE_REACHY else set())


def _lines(err: str) -> list[str]:
    """stderr lines, without the missing-extra line of reachy-mini."""
    return [x for x in err.strip().splitlines() if HAVE_REACHY or "dyadbot[reachy]" not in x]


def _user_robots(tmp_path, monkeypatch):
    """A good third-party robot and a broken one in the user's config folder."""
    make_robot(tmp_path / "robots" / NAME)
    broken = robot_copy(tmp_path / "robots", lambda s: s.replace("[servo]", "[servo"), name="broken-bot")
    monkeypatch.setenv("DYADBOT_CONFIG", str(tmp_path))
    return broken


def test_a_broken_robot_is_one_line_and_the_good_ones_are_listed(tmp_path, monkeypatch, capsys):
    broken = _user_robots(tmp_path, monkeypatch)
    assert main(["robots"]) == 0
    out, err = capsys.readouterr()
    assert f"{NAME}: " in out and "desk-dxl: " in out and "desk-sts: " in out
    assert "unused (held still): root, left_hip" in out and "passive (not driven): antenna_spring" in out
    lines = _lines(err)
    assert len(lines) == 1 and lines[0].startswith(f"broken: {broken}: invalid TOML"), err


def test_json_lists_the_good_robots_and_reports_the_broken_one_on_stderr(tmp_path, monkeypatch, capsys):
    broken = _user_robots(tmp_path, monkeypatch)
    assert main(["robots", "--json"]) == 0
    out, err = capsys.readouterr()
    robots = {r["name"]: r for r in json.loads(out)}
    assert set(robots) == SHIPPED_OK | {NAME}
    assert robots[NAME]["passive_joints"] == ["antenna_spring"] and "root" in robots[NAME]["unused_joints"]
    assert len(_lines(err)) == 1 and str(broken) in err


def test_a_user_robot_hidden_by_a_shipped_one_is_named(tmp_path, monkeypatch, capsys):
    hidden = robot_copy(tmp_path / "robots", source="desk-sts", name="desk-dxl")
    monkeypatch.setenv("DYADBOT_CONFIG", str(tmp_path))
    assert main(["robots"]) == 0
    out, err = capsys.readouterr()
    assert "desk-dxl: Upper-body companion" in out  # the shipped one is the one used
    assert _lines(err) == [f"broken: {hidden}: not used, a shipped robot is called 'desk-dxl'; rename "
                           "the robot and its folder"]


def test_no_robot_that_loads_is_exit_2(tmp_path, monkeypatch, capsys):
    broken = _user_robots(tmp_path, monkeypatch)
    (tmp_path / "robots" / NAME / "vendor" / "humanoid.xml").write_text("<mujoco>")
    monkeypatch.setattr("dyadbot.robot.SHIPPED_DIR", tmp_path / "no-shipped-robots")
    assert main(["robots"]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 3, err
    assert lines[0].startswith(f"broken: {broken}") and "not valid XML" in lines[1]
    assert lines[2].startswith("error: no robot description loads")
