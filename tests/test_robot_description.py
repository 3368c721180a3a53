"""robot.toml: the shipped robots load, and every mistake in a user's file is named clearly."""

import shutil

import pytest

from dyadbot.errors import RobotDescriptionError
from dyadbot.robot import SHIPPED_DIR, available_robots, load_robot
from dyadbot.robot_rules import DirectionRule, EulerRule, LinearRule


def test_shipped_robots_match_the_design():
    dxl, sts = load_robot("desk-dxl"), load_robot("desk-sts")
    assert dxl.bus.protocol == "dynamixel2" and sts.bus.protocol == "feetech_sts"
    assert dxl.bus.baudrate == sts.bus.baudrate == 1_000_000
    assert set(dxl.joint_names) == {
        "torso_yaw", "head_yaw", "head_pitch", "head_roll", "jaw",
        "left_shoulder_pitch", "left_shoulder_roll", "left_elbow",
        "right_shoulder_pitch", "right_shoulder_roll", "right_elbow"}
    assert set(sts.joint_names) == {"body_yaw", "head_pan", "head_tilt", "head_roll",
                                    "left_ear", "right_ear", "left_flipper", "right_flipper"}
    assert isinstance(sts.joint("left_ear").rule, LinearRule)
    assert isinstance(dxl.joint("head_pitch").rule, EulerRule)
    assert isinstance(dxl.joint("left_shoulder_pitch").rule, DirectionRule)
    for r in (dxl, sts):
        for j in r.joints:
            assert j.lower <= j.rest <= j.upper and j.max_velocity < r.servo.no_load_speed


def test_ticks_round_trip():
    j = load_robot("desk-dxl").joint("head_yaw")
    assert j.to_ticks(0.0, 4096) == j.zero_ticks
    assert j.to_radians(j.to_ticks(0.5, 4096), 4096) == pytest.approx(0.5, abs=2e-3)


def test_robot_by_path_and_user_folder(tmp_path, monkeypatch):
    dst = tmp_path / "robots" / "my-bot"
    shutil.copytree(SHIPPED_DIR / "desk-sts", dst)
    text = (dst / "robot.toml").read_text().replace('name = "desk-sts"', 'name = "my-bot"')
    (dst / "robot.toml").write_text(text)
    assert load_robot(dst / "robot.toml").name == "my-bot"
    monkeypatch.setenv("DYADBOT_CONFIG", str(tmp_path))
    assert "my-bot" in available_robots()
    assert load_robot("my-bot").name == "my-bot"


def test_unknown_robot_lists_known_ones():
    with pytest.raises(RobotDescriptionError, match="desk-dxl"):
        load_robot("desk-xyz")


def _copy(tmp_path, edit):
    dst = tmp_path / "bot"
    shutil.copytree(SHIPPED_DIR / "desk-dxl", dst)
    toml = dst / "robot.toml"
    toml.write_text(edit(toml.read_text()))
    return toml


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("[bus]", "[bus"), "invalid TOML"),
    (lambda s: s.replace('protocol = "dynamixel2"', 'protocol = "can"'), "protocol"),
    (lambda s: s.replace("lower = -1.2", "lower = 2.0"), "below upper"),
    (lambda s: s.replace("id = 2\n", "id = 1\n"), "used twice"),
    (lambda s: s.replace("max_velocity = 2.5", "max_velocity = -1"), "> 0"),
    (lambda s: s.replace('chain = ["neck", "head"], order = "YXZ", component = 0',
                         'chain = ["neck", "hed"], order = "YXZ", component = 0'), "unknown SMPL-X joint"),
    (lambda s: s.replace('chain = ["neck", "head"], order = "YXZ", component = 0',
                         'chain = ["head", "neck"], order = "YXZ", component = 0'), "parent"),
    (lambda s: s.replace('rule = "bend"', 'rule = "bendy"'), "rule"),
    (lambda s: s.replace('mjcf = "desk-dxl.xml"', 'mjcf = "nope.xml"'), "not found"),
    (lambda s: s.replace("max_velocity = 2.5", "max_velocity = 2.5\nmax_velocty = 3"), "unknown key"),
    (lambda s: s.replace("upper = 1.0", 'upper = "1.0"', 1), "must be float"),
])
def test_bad_toml_is_named(tmp_path, edit, message):
    toml = _copy(tmp_path, edit)
    with pytest.raises(RobotDescriptionError, match=message) as e:
        load_robot(toml)
    assert str(toml) in str(e.value) and "\n" not in str(e.value)
