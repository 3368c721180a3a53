"""sim/: the MuJoCo scene, the trajectory check, video and plot output."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dyadbot.errors import InputError, TrajectoryFormatError  # noqa: E402
from dyadbot.motion import DyadMotion  # noqa: E402
from dyadbot.robot import load_robot  # noqa: E402
from dyadbot.trajectory import RobotTrack, Trajectory  # noqa: E402
from sim.check import check_trajectory  # noqa: E402
from sim.plot import plot_trajectory  # noqa: E402
from sim.render import render_video  # noqa: E402
from sim.scene import CAMERA, TABLE_HEIGHT, build_scene, robot_spec  # noqa: E402
from sim.simulate import step_counts  # noqa: E402

DXL, STS = load_robot("desk-dxl"), load_robot("desk-sts")
ROBOTS = [DXL, STS]
# A pose found by sampling the scene: desk-dxl turns right and reaches forward with its
# left arm, desk-sts turns left and raises its right flipper; hand and flipper meet.
REACH = ({"torso_yaw": -0.49, "left_shoulder_pitch": 1.42, "left_elbow": 0.0},
         {"body_yaw": 0.55, "right_flipper": 1.75})


def rest(robot) -> np.ndarray:
    return np.array([j.rest for j in robot.joints])


def move_to(goals, seconds: float = 2.0, move: float = 1.2, fps: float = 100.0) -> Trajectory:
    """From rest to `goals` (per robot: joint → angle) with a minimum-jerk move, then hold."""
    t = np.arange(int(seconds * fps)) / fps
    s = np.clip(t / move, 0, 1)
    s = s**3 * (10 - 15 * s + 6 * s**2)
    tracks = []
    for robot, goal in zip(ROBOTS, goals, strict=True):
        q0 = rest(robot)
        q1 = q0.copy()
        for name, value in goal.items():
            q1[robot.joint_names.index(name)] = value
        tracks.append(RobotTrack(robot.name, robot.joint_names, q0 + (q1 - q0) * s[:, None]))
    return Trajectory(fps, tuple(tracks), source="test")


def gentle_sine(seconds: float = 2.0, fps: float = 100.0, speed: float = 0.3) -> Trajectory:
    """Every joint swings around its rest pose at `speed` × its max_velocity at most."""
    t = np.arange(int(seconds * fps)) / fps
    tracks = []
    for robot in ROBOTS:
        cols = []
        for j in robot.joints:
            amp = 0.1 * (j.upper - j.lower)
            w = speed * j.max_velocity / amp
            cols.append(np.clip(j.rest + amp * np.sin(w * t) * np.minimum(t, 0.3) / 0.3, j.lower, j.upper))
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="test")


# --- scene --------------------------------------------------------------------------------

def test_scene_two_robots_compiles_with_servo_actuators():
    scene = build_scene(ROBOTS)
    m = scene.model
    assert m.nu == len(DXL.joints) + len(STS.joints) == m.nq
    assert m.opt.timestep == pytest.approx(0.002)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA) >= 0
    s1 = scene.seats[1]
    k = STS.joint_names.index("left_flipper")
    aid, jid = s1.actuator_ids[k], s1.joint_ids[k]
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, aid) == "s1/left_flipper"
    assert m.actuator_trnid[aid, 0] == jid
    assert m.actuator_gainprm[aid, 0] == pytest.approx(STS.servo.position_gain)
    np.testing.assert_allclose(m.actuator_forcerange[aid], [-STS.servo.stall_torque, STS.servo.stall_torque])
    np.testing.assert_allclose(m.jnt_range[jid], [0.0, 1.8])  # radians, though the MJCF says degrees
    np.testing.assert_allclose(m.actuator_ctrlrange[aid], [0.0, 1.8])
    dof = s1.dof_adr[k]
    assert m.dof_damping[dof] == pytest.approx(STS.servo.stall_torque / STS.servo.no_load_speed)
    assert m.dof_armature[dof] == pytest.approx(STS.servo.armature)
    # the seats face each other on the table
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    b0, b1 = (d.body(f"s{i}/base") for i in (0, 1))
    assert b0.xpos[2] == pytest.approx(TABLE_HEIGHT) and b1.xpos[2] == pytest.approx(TABLE_HEIGHT)
    assert b1.xpos[0] - b0.xpos[0] == pytest.approx(scene.spacing)
    assert b0.xmat.reshape(3, 3)[:, 0] @ [1, 0, 0] == pytest.approx(1.0)
    assert b1.xmat.reshape(3, 3)[:, 0] @ [-1, 0, 0] == pytest.approx(1.0)
    assert set(scene.geom_seat[scene.table_geom_ids]) == {-1}


def test_scene_single_robot_and_twin_robots():
    one = build_scene([STS])
    assert len(one.seats) == 1 and one.model.nu == len(STS.joints)
    twins = build_scene([DXL, DXL])
    assert twins.model.nu == 2 * len(DXL.joints)
    assert not set(twins.seats[0].geom_ids) & set(twins.seats[1].geom_ids)


def test_robot_spec_standalone_compiles():
    m = robot_spec(DXL).compile()
    assert m.nu == len(DXL.joints)


@pytest.mark.parametrize("pair", [(DXL, STS), (DXL, DXL), (STS, STS), (STS, DXL)], ids=lambda p: "+".join(r.name for r in p))
def test_rest_pose_has_no_contacts(pair):
    scene = build_scene(list(pair))
    d = mujoco.MjData(scene.model)
    d.qpos[:] = scene.rest_qpos()
    mujoco.mj_forward(scene.model, d)
    assert d.ncon == 0, [(scene.geom_name(a), scene.geom_name(b)) for a, b in d.contact.geom]


def test_step_counts_hold_each_sample_for_its_share():
    assert list(step_counts(np.arange(4) / 100, 0.002)) == [5, 5, 5]
    k = step_counts(np.arange(31) / 30, 0.002)
    assert k.sum() == 500 and set(k) <= {16, 17}


# --- check --------------------------------------------------------------------------------

def test_check_passes_on_rest_and_gentle_sine():
    still = move_to(({}, {}), seconds=1.0)
    report = check_trajectory(still)
    assert report.passed, report.reasons
    assert not report.contacts
    report = check_trajectory(gentle_sine())
    assert report.passed, report.format_table()
    j = report.joint("desk-dxl", "left_elbow")
    assert 0 < j.max_error < 0.1 and j.saturation_fraction == 0


def test_check_handles_a_rate_that_does_not_divide_the_timestep():
    report = check_trajectory(gentle_sine(seconds=1.0, fps=30.0))
    assert report.passed, report.reasons


def test_check_fails_when_the_arms_meet():
    report = check_trajectory(move_to(REACH))
    assert not report.passed
    cats = {c.category: c for c in report.contacts}
    assert "robot-robot" in cats, report.format_table()
    c = cats["robot-robot"]
    assert 0.3 < c.first_time < 1.3 and c.ticks > 10
    names = {n for p in c.pairs for n in p.geoms}
    assert any(n.startswith("s0/") for n in names) and any(n.startswith("s1/") for n in names)
    assert any(r.startswith("robot-robot contact") for r in report.reasons)


def test_check_fails_on_speed_over_max_velocity():
    fps = 100.0
    t = np.arange(100) / fps
    q = np.tile(rest(DXL), (len(t), 1))
    k = DXL.joint_names.index("head_yaw")
    cap = DXL.joints[k].max_velocity
    q[:, k] = np.clip(1.5 * cap * (t - 0.3), 0, 0.6)  # 1.5× the cap for 0.4 rad/1.5cap s
    traj = Trajectory(fps, (RobotTrack("desk-dxl", DXL.joint_names, q),))
    report = check_trajectory(traj)
    assert not report.passed
    assert any("head_yaw: commanded speed" in r and "max_velocity" in r for r in report.reasons)
    assert report.joint(0, "head_yaw").max_command_speed == pytest.approx(1.5 * cap, rel=1e-6)


def test_check_fails_on_commands_outside_limits():
    q = np.tile(rest(STS), (50, 1))
    q[25:, STS.joint_names.index("head_roll")] = 0.46  # limit 0.45
    report = check_trajectory(Trajectory(100.0, (RobotTrack("desk-sts", STS.joint_names, q),)))
    assert any("outside its limits" in r for r in report.reasons)


def test_wrong_joint_names_is_one_line_trajectory_error():
    names = list(DXL.joint_names)
    names[0] = "waist"
    traj = Trajectory(100.0, (RobotTrack("desk-dxl", tuple(names), np.zeros((10, len(names)))),))
    with pytest.raises(TrajectoryFormatError) as e:
        check_trajectory(traj)
    msg = str(e.value)
    assert "\n" not in msg and "torso_yaw" in msg and "waist" in msg


def test_joint_order_in_the_track_does_not_matter():
    traj = gentle_sine(seconds=0.5)
    tr = traj.tracks[1]
    order = list(reversed(range(len(tr.joints))))
    shuffled = RobotTrack(tr.robot, tuple(tr.joints[i] for i in order), tr.positions[:, order])
    a = check_trajectory(traj)
    b = check_trajectory(Trajectory(traj.fps, (traj.tracks[0], shuffled)))
    assert a.joint(1, "left_ear").max_error == pytest.approx(b.joint(1, "left_ear").max_error)


def test_report_json_and_table():
    report = check_trajectory(move_to(REACH))
    data = json.loads(json.dumps(report.to_json()))
    assert data["passed"] is False and data["reasons"]
    assert len(data["joints"]) == len(DXL.joints) + len(STS.joints)
    j = data["joints"][0]
    assert {"robot", "joint", "rms_error", "max_error", "saturation_fraction",
            "max_command_speed", "max_sim_speed", "max_velocity"} <= set(j)
    assert data["contacts"][0]["pairs"][0]["geoms"]
    table = report.format_table()
    assert "FAIL" in table and "s1 desk-sts.right_flipper" in table


# --- video and plot -----------------------------------------------------------------------

def read_video(path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:  # list(reader) would ask for an infinite len()
        return [frame for frame in reader]


def test_render_writes_a_playable_mp4(tmp_path):
    traj = gentle_sine(seconds=1.0)
    out = render_video(traj, tmp_path / "robots.mp4", fps=20, size=(320, 180), progress=False)
    frames = read_video(out)
    assert len(frames) == 20 and frames[0].shape == (180, 320, 3)
    assert frames[0].std() > 5  # not a blank frame
    assert [p.name for p in tmp_path.iterdir()] == ["robots.mp4"]


def test_render_with_people_panel(tmp_path):
    traj = gentle_sine(seconds=0.5)
    T = 15
    poses = np.zeros((2, T, 165))
    poses[:, :, 3 * 16 + 2] = np.linspace(0, -1.2, T)  # left shoulder comes down
    motion = DyadMotion(30.0, poses, np.zeros((2, T, 10)), np.zeros((2, T, 3)), np.zeros((2, 10)),
                        np.zeros((2, T), bool), ("a", "b"))
    out = render_video(traj, tmp_path / "both.mp4", motion=motion, fps=10, size=(320, 120),
                       progress=False, simulated=True)
    frames = read_video(out)
    assert len(frames) == 5 and frames[0].shape == (120, 320, 3)


def test_failed_render_leaves_no_file(tmp_path, monkeypatch):
    real = mujoco.Renderer.render
    calls = {"n": 0}

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("GPU fell off")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(mujoco.Renderer, "render", flaky)
    with pytest.raises(RuntimeError):
        render_video(gentle_sine(seconds=0.5), tmp_path / "v.mp4", size=(64, 64), progress=False)
    assert list(tmp_path.iterdir()) == []


def test_render_rejects_bad_arguments(tmp_path):
    traj = gentle_sine(seconds=0.2)
    with pytest.raises(InputError):
        render_video(traj, tmp_path / "v.gif", progress=False)
    with pytest.raises(InputError):
        render_video(traj, tmp_path / "v.mp4", size=(641, 360), progress=False)
    with pytest.raises(InputError):
        render_video(traj, tmp_path / "missing" / "v.mp4", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_plot_writes_png(tmp_path):
    out = plot_trajectory(gentle_sine(seconds=0.5), tmp_path / "traj.png")
    img = imageio.v3.imread(out)
    assert img.ndim == 3 and img.shape[0] > 500
    assert [p.name for p in tmp_path.iterdir()] == ["traj.png"]
