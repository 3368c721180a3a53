"""Bad input around Reachy Mini is one clear line: the `reachy` extra missing (simulated here
by hiding the package, so this part runs with or without the extra), a kinematics stage
name that does not exist, and a robot.toml whose [kinematics] does not fit its stage."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from reachy_helpers import needs_reachy

from dyadbot.cli.main import main
from dyadbot.demo_motion import scripted_exchange
from dyadbot.errors import KinematicsError, RobotDescriptionError, RobotExtraMissing
from dyadbot.robot import SHIPPED_DIR, load_robot

INSTALL_LINE = ("reachy-mini needs `pip install 'dyadbot[reachy]'` (the Python package 'reachy_mini' "
                "is not installed)")


@pytest.fixture
def no_reachy(monkeypatch):
    """The package as if the extra were not installed."""
    import dyadbot.robot_package as rp

    real = rp.find_spec
    monkeypatch.setattr(rp, "find_spec", lambda name: None if name == "reachy_mini" else real(name))


def one_error(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


def test_a_missing_extra_is_the_install_line(no_reachy):
    with pytest.raises(RobotExtraMissing) as e:
        load_robot("reachy-mini")
    assert str(e.value) == INSTALL_LINE


def test_robots_lists_the_others_and_one_broken_line(no_reachy, capsys):
    assert main(["robots"]) == 0
    out, err = capsys.readouterr()
    assert "desk-dxl: " in out and "desk-sts: " in out and "reachy-mini:" not in out
    lines = err.strip().splitlines()
    toml = SHIPPED_DIR / "reachy-mini" / "robot.toml"
    assert lines == [f"broken: {toml}: {INSTALL_LINE}"]


def test_replay_stops_with_the_install_line_before_any_output(no_reachy, capsys, tmp_path):
    motion = tmp_path / "talk.npz"
    scripted_exchange(duration=1.0).save(motion)
    out_traj = tmp_path / "traj.npz"
    code = main(["replay", str(motion), "--robots", "reachy-mini,reachy-mini", "-o", str(out_traj)])
    _, err = capsys.readouterr()
    assert code == 2 and one_error(err) == f"error: {INSTALL_LINE}"
    assert not out_traj.exists()


def _copy(tmp_path: Path, edit) -> Path:
    dst = tmp_path / "my-reachy"
    shutil.copytree(SHIPPED_DIR / "reachy-mini", dst)
    toml = dst / "robot.toml"
    toml.write_text(edit(toml.read_text().replace('name = "reachy-mini"', 'name = "my-reachy"')))
    return toml


@needs_reachy
def test_an_unknown_stage_is_one_line_naming_the_known_ones(tmp_path, capsys):
    toml = _copy(tmp_path, lambda s: s.replace('stage = "reachy-mini-head"', 'stage = "reachy-mini-neck"'))
    with pytest.raises(KinematicsError) as e:
        load_robot(toml)
    msg = str(e.value)
    assert "\n" not in msg and str(toml) in msg
    assert "unknown stage 'reachy-mini-neck'" in msg and "reachy-mini-head" in msg
    assert main(["check", str(tmp_path / "nothing.npz"), "--robots", str(toml)]) == 2
    assert "unknown stage 'reachy-mini-neck'" in one_error(capsys.readouterr().err)


@needs_reachy
@pytest.mark.parametrize("edit, says", [
    (lambda s: s.replace('name = "head_x"', 'name = "head_w"'), "'head_w' is not a target of stage"),
    (lambda s: s.replace('name = "body_yaw"       # the vendor', 'name = "head_yaw"       # the vendor'),
     "'head_yaw' is given twice"),
    (lambda s: s.replace('name = "stewart_3"\nid = 13', 'name = "stewart_3"\nid = 13\nrest = 0.5'),
     "joint 'stewart_3' is driven by the kinematics stage 'reachy-mini-head': remove its 'rest'"),
    (lambda s: s.replace('name = "yaw_body"\nid = 10',
                         'name = "yaw_body"\nid = 10\nretarget = { rule = "rest" }'),
     "remove its 'retarget'"),
    (lambda s: s.replace('name = "head_pitch"     # the vendor\'s safe limit is ±40°\nlower = -0.5',
                         'name = "head_pitch"\nlower = 0.2'),
     "target 'head_pitch': rest 0.0 is outside [0.2, 0.6]"),
    (lambda s: s.replace("remove_mjcf_actuators = true", ""), "the MJCF declares actuators"),
    (lambda s: s.replace('passive_joints = ["passive_[1-7]"]', 'passive_joints = ["passive_[1-6]"]'),
     "MJCF joints without a robot.toml entry: passive_7"),
    (lambda s: s.replace("package:reachy_mini/descriptions", "package:reachy_mini/../descriptions"),
     "must stay inside the package"),
])
def test_a_kinematics_table_that_does_not_fit_is_one_line(tmp_path, edit, says):
    toml = _copy(tmp_path, edit)
    with pytest.raises(RobotDescriptionError) as e:
        load_robot(toml)
    assert says in str(e.value) and "\n" not in str(e.value)
