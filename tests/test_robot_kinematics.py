"""The robot description's kinematics stage, `package:` MJCF paths and video mesh lightening,
on a toy robot made here (no extra needed): a stage named in robot.toml is looked up in the
registry (an unknown name is one line), its targets go through rules, limits, caps and the
workspace (a target the stage cannot reach inside the motors' ranges is pulled back), and
the check reads the targets back from the commanded servo angles."""

from __future__ import annotations

import numpy as np
import pytest

import sim  # noqa: F401  (configures MuJoCo before it is imported)
from dyadbot.demo_motion import scripted_exchange
from dyadbot.errors import KinematicsError, RobotDescriptionError, RobotExtraMissing
from dyadbot.kinematics import KinematicsStage, register
from dyadbot.robot import load_robot
from dyadbot.robot_rules import KinematicsRule
from retarget import retarget_motion
from retarget.streaming import StreamRetargeter
from sim.check import check_trajectory


class DifferentialWrist(KinematicsStage):
    """A differential wrist: two motors, tilt = mean, twist = half the difference."""

    name = "test-differential"
    targets = ("tilt", "twist")
    units = ("rad", "rad")
    joints = ("motor_a", "motor_b")

    def solve(self, x):
        x = np.atleast_2d(x)
        return np.column_stack([x[:, 0] + x[:, 1], x[:, 0] - x[:, 1]])

    def forward(self, q):
        q = np.atleast_2d(q)
        return np.column_stack([(q[:, 0] + q[:, 1]) / 2, (q[:, 0] - q[:, 1]) / 2])


MJCF = """<mujoco model="wrist">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <geom type="cylinder" size="0.04 0.01" pos="0 0 0.01" mass="0.3"/>
      <body name="link_a" pos="0 0 0.05">
        <joint name="motor_a" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0.005 0 0 0.04" size="0.01" mass="0.05"/>
        <body name="link_b" pos="0 0 0.05">
          <joint name="motor_b" axis="0 0 1"/>
          <geom type="box" size="0.02 0.01 0.005" pos="0 0 0.01" mass="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

TOML = """name = "wrist-bot"
mjcf = "{mjcf}"
{extra}
[bus]
protocol = "dynamixel2"
baudrate = 1000000

[servo]
model = "XL430-W250"
model_number = 1060
stall_torque = 1.4
no_load_speed = 5.97
position_gain = 12.0
armature = 0.0015

[kinematics]
stage = "{stage}"

[[kinematics.targets]]
name = "tilt"
lower = -0.6
upper = 0.6
max_velocity = 3.0
max_acceleration = 40.0
retarget = {{ rule = "euler", chain = ["neck", "head"], order = "YXZ", component = 1, scale = 6.0 }}

[[kinematics.targets]]
name = "twist"
lower = -0.6
upper = 0.6
max_velocity = 3.0
max_acceleration = 40.0
retarget = {{ rule = "euler", chain = ["neck", "head"], order = "YXZ", component = 0, scale = 6.0 }}

[[joints]]
name = "motor_a"
id = 1
lower = -0.7
upper = 0.7
max_velocity = 4.0
max_acceleration = 60.0

[[joints]]
name = "motor_b"
id = 2
lower = -0.7
upper = 0.7
max_velocity = 4.0
max_acceleration = 60.0
"""


@pytest.fixture(autouse=True)
def _stage():
    register(DifferentialWrist.name, DifferentialWrist)


def make_bot(folder, stage: str = DifferentialWrist.name, mjcf: str = "wrist.xml", extra: str = ""):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "wrist.xml").write_text(MJCF)
    (folder / "robot.toml").write_text(TOML.format(mjcf=mjcf, stage=stage, extra=extra))
    return folder


@pytest.fixture
def bot(tmp_path):
    return load_robot(make_bot(tmp_path / "wrist-bot"))


def test_the_stage_drives_its_servos_and_solves_their_rest(bot):
    assert bot.kinematics.stage_name == "test-differential"
    assert bot.driven_joints == ("motor_a", "motor_b")
    assert all(isinstance(j.rule, KinematicsRule) and j.rest == 0.0 for j in bot.joints)


def test_an_unknown_stage_is_one_line(tmp_path):
    with pytest.raises(KinematicsError) as e:
        load_robot(make_bot(tmp_path / "w", stage="no-such-stage"))
    msg = str(e.value)
    assert "unknown stage 'no-such-stage'" in msg and "test-differential" in msg and "\n" not in msg


def test_targets_are_limited_by_the_motors_through_the_stage(bot):
    """tilt 0.5 + twist 0.5 each fit their ±0.6, but motor_a would need 1.0 (range ±0.7 less
    the 0.05 soft margin): pulled back along the way to rest, to 0.325 each."""
    p = bot.kinematics.workspace.project(np.array([[0.5, 0.5], [0.2, -0.1]]))
    assert p.limited.tolist() == [True, False]
    np.testing.assert_allclose(p.targets[0], [0.325, 0.325], atol=1e-4)
    np.testing.assert_allclose(p.joints[1], [0.1, 0.3])


def test_retargeting_and_the_check_see_the_same_limits(bot):
    motion = scripted_exchange(duration=3.0)  # head motion × 6: far beyond what the wrist allows
    traj, (summary,) = retarget_motion(motion.person(0), [bot])
    q = traj.tracks[0].positions
    assert np.all(np.abs(q) <= 0.65 + 1e-9)
    assert [t.joint for t in summary.targets] == ["tilt", "twist"]
    assert max(t.beyond_limit for t in summary.targets) > 0 or summary.targets[0].reach_limited > 0
    report = check_trajectory(traj, [bot])
    assert report.passed, report.reasons
    assert [t.target for t in report.targets] == ["tilt", "twist"]
    assert all(t.outside_limits == 0 for t in report.targets)


def test_the_check_fails_when_the_servo_angles_leave_a_targets_limits(bot):
    from dyadbot.trajectory import RobotTrack, Trajectory

    n = 200
    tilt = np.linspace(0.0, 0.64, n)  # motors both at 0.64: inside ±0.7, tilt beyond its 0.6
    traj = Trajectory(100.0, (RobotTrack(bot.name, bot.joint_names, np.column_stack([tilt, tilt])),))
    report = check_trajectory(traj, [bot])
    assert not report.passed
    assert any("wrist-bot.tilt" in r and "outside its limits" in r for r in report.reasons), report.reasons


def test_the_streaming_retargeter_uses_the_task_limiter(bot):
    motion = scripted_exchange(duration=3.0).person(0)
    stream = StreamRetargeter(bot, motion.fps, 100.0)
    chunks = [stream.push(motion.poses[0, s:s + 10], motion.expressions[0, s:s + 10], s,
                          speaking=motion.speaking[0, s:s + 10]) for s in range(0, motion.n_frames, 10)]
    q = np.vstack([c.positions for c in chunks])
    assert len(q) > 250 and np.all(np.abs(q) <= 0.7)
    assert np.all(np.abs(np.diff(q, axis=0)) <= 4.0 / 100 + 1e-9)
    assert stream.task.limited > 0  # the demands were beyond the wrist's reach


def test_a_package_path_resolves_inside_the_installed_package(tmp_path, monkeypatch):
    pkg = tmp_path / "site" / "wristbot_models"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "mjcf").mkdir()
    (pkg / "mjcf" / "wrist.xml").write_text(MJCF)
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    robot = load_robot(make_bot(tmp_path / "bot", mjcf="package:wristbot_models/mjcf/wrist.xml"))
    assert robot.mjcf == pkg / "mjcf" / "wrist.xml" and robot.mjcf_folder == pkg
    with pytest.raises(RobotDescriptionError, match="must stay inside the package"):
        load_robot(make_bot(tmp_path / "b2", mjcf="package:wristbot_models/../bot/wrist.xml"))
    with pytest.raises(RobotExtraMissing) as e:
        load_robot(make_bot(tmp_path / "b3", mjcf="package:no_such_models/wrist.xml", extra='extra = "wrist"'))
    assert str(e.value) == ("wrist-bot needs `pip install 'dyadbot[wrist]'` (the Python package "
                            "'no_such_models' is not installed)")


def test_video_meshes_are_lightened_to_the_budget_and_keep_their_shape():
    from sim.mesh_detail import cluster

    # a UV sphere of radius 5 cm with 20,000 faces, and the inside wall of a 2 mm shell
    u, v = np.meshgrid(np.linspace(0, np.pi, 101), np.linspace(0, 2 * np.pi, 101, endpoint=False))
    pts = np.column_stack([np.sin(u).ravel() * np.cos(v).ravel(), np.sin(u).ravel() * np.sin(v).ravel(),
                           np.cos(u).ravel()])
    faces = []
    for i in range(100):
        for j in range(100):
            a, b = j * 101 + i, ((j + 1) % 100) * 101 + i
            faces += [[a, b, b + 1], [a, b + 1, a + 1]]
    faces = np.array(faces)
    outer = 0.05 * pts
    inner = 0.048 * pts
    vert = np.vstack([outer, inner])
    face = np.vstack([faces, faces[:, ::-1] + len(outer)])  # the inside wall faces inward
    new_v, new_f = cluster(vert, face, 3000)
    assert len(new_f) <= 3000 and new_f.max() < len(new_v)
    r = np.linalg.norm(new_v, axis=1)
    assert r.min() > 0.044 and r.max() < 0.0505  # on the shell, not collapsed to its middle
    # faces keep their side: outward ones point out, the inner wall's still point in
    a, b, c = new_v[new_f[:, 0]], new_v[new_f[:, 1]], new_v[new_f[:, 2]]
    out = np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3) > 0
    assert 0.3 < out.mean() < 0.9


def test_a_robot_with_a_stage_pickles_for_the_bus_process_without_its_solver(bot):
    import pickle

    copy = pickle.loads(pickle.dumps(bot))
    assert copy == bot and "_stage" not in copy.kinematics.__dict__
    np.testing.assert_allclose(copy.kinematics.workspace.project(np.array([[0.5, 0.5]])).targets,
                               [[0.325, 0.325]], atol=1e-4)
