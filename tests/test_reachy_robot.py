"""Reachy Mini as a shipped robot: its MJCF comes from the installed `reachy_mini` package, its
ball joints are passive (never servos), its Stewart platform's closed chains stay in the
compiled scene and hold in the MuJoCo check, and its head goes through the vendor's own
kinematics, whose limits clamp what is asked. Skips when the `reachy` extra is absent."""

from __future__ import annotations

import numpy as np
import pytest
from reachy_helpers import needs_reachy, nodding_trajectory, reachy, targets_array

import sim  # noqa: F401  (configures MuJoCo before it is imported)
from dyadbot.mujoco_env import import_mujoco

pytestmark = needs_reachy
mujoco = import_mujoco()

SERVOS = ("yaw_body", "stewart_1", "stewart_2", "stewart_3", "stewart_4", "stewart_5", "stewart_6",
          "right_antenna", "left_antenna")
PASSIVE = tuple(f"passive_{k}" for k in range(1, 8))
HEAD_Z_OFFSET = 0.177  # m: the vendor's head frame is the MJCF `head` site this far lower


@pytest.fixture(scope="module")
def robot():
    return reachy()


@pytest.fixture(scope="module")
def scene(robot):
    from sim.scene import build_scene

    return build_scene([robot, robot])


def test_the_mjcf_is_the_installed_packages_not_a_copy(robot):
    import importlib.util
    from pathlib import Path

    package = Path(importlib.util.find_spec("reachy_mini").origin).parent
    assert robot.mjcf == package / "descriptions/reachy_mini/mjcf/reachy_mini.xml"
    assert robot.mjcf_folder == package
    assert not any(Path("dyadbot/robots/reachy-mini").glob("*.xml"))  # nothing copied in
    assert robot.extra == "reachy" and robot.remove_mjcf_actuators


def test_the_robot_crosses_into_the_bus_process_without_the_vendors_solver(robot):
    import pickle

    copy = pickle.loads(pickle.dumps(robot))  # what `play` hands its bus process
    assert copy == robot and "_stage" not in copy.kinematics.__dict__
    x = targets_array(robot, head_yaw=0.4)[None]
    np.testing.assert_allclose(copy.kinematics.stage.solve(x), robot.kinematics.stage.solve(x))


def test_servos_passive_ball_joints_and_the_stage(robot):
    assert robot.joint_names == SERVOS
    assert robot.passive_joints == PASSIVE
    assert robot.kinematics.stage_name == "reachy-mini-head"
    assert robot.kinematics.joint_names == SERVOS[:7]
    assert robot.kinematics.target_names == ("head_x", "head_y", "head_z", "head_roll", "head_pitch",
                                             "head_yaw", "body_yaw")
    # the stewart motors rest where the vendor's IK puts the init head pose (±0.6265 rad)
    rest = {j.name: j.rest for j in robot.joints}
    assert rest["yaw_body"] == 0.0
    for k in range(1, 7):
        assert rest[f"stewart_{k}"] == pytest.approx(0.6265 * (-1) ** (k + 1), abs=1e-3)


def test_the_scene_compiles_with_actuators_for_servos_only(scene):
    m = scene.model
    actuated = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.actuator_trnid[a, 0]))
                for a in range(m.nu)}
    assert actuated == {f"s{i}/{n}" for i in (0, 1) for n in SERVOS}  # the MJCF's 9 actuators replaced
    for i in (0, 1):
        for name in PASSIVE:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"s{i}/{name}")
            assert jid >= 0 and m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_BALL
    assert scene.model.nv == 2 * (len(SERVOS) + 3 * len(PASSIVE))
    assert len(scene.passive_dofs) == 2 * 3 * len(PASSIVE)


def test_the_closed_chains_are_in_the_compiled_scene_and_closed_at_rest(scene):
    m = scene.model
    assert m.neq == 10 and {int(t) for t in m.eq_type} == {int(mujoco.mjtEq.mjEQ_CONNECT)}
    assert list(scene.eq_seat) == [0] * 5 + [1] * 5
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[scene.qpos_adr] = np.concatenate([s.rest for s in scene.seats])
    assert scene.assembler.residual(d) > 1e-3  # servos at rest, balls at the MJCF's pose: open
    d.qpos[:] = scene.rest_qpos()
    assert scene.assembler.residual(d) < 1e-6


@pytest.mark.parametrize("pose", [
    {}, {"head_pitch": 0.3}, {"head_roll": -0.3}, {"head_yaw": 0.8}, {"head_z": -0.015},
    {"head_x": 0.012, "head_y": -0.01}, {"head_yaw": 0.5, "body_yaw": 1.2},
    {"head_pitch": -0.2, "head_roll": 0.2, "head_yaw": -0.4, "head_x": 0.005, "head_z": 0.005,
     "body_yaw": -2.0},
])
def test_the_vendors_forward_kinematics_gives_back_the_target(robot, pose):
    kin = robot.kinematics
    x = targets_array(robot, **pose)
    q = kin.stage.solve(x[None])
    assert kin.workspace.allowed_joints(q)[0]
    back = kin.stage.forward(q)[0]
    np.testing.assert_allclose(back[:3], x[:3], atol=2e-5)  # m
    np.testing.assert_allclose(back[3:], x[3:], atol=5e-4)  # rad: the vendor's Newton converges slowly at large yaw


def test_the_simulated_head_is_where_the_vendors_kinematics_says(robot, scene):
    """The vendor's MJCF and its kinematics agree: with the chains closed, the `head` site
    sits at the targeted pose (the SDK's head frame is that site 0.177 m lower)."""
    from dyadbot.kinematics.reachy_mini import relative_targets

    seat = scene.seats[0]
    site = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_SITE, "s0/head")
    base = scene.model.body("s0/body_foot_3dprint")
    d = mujoco.MjData(scene.model)
    d.qpos[:] = scene.rest_qpos()
    for pose in ({"head_pitch": 0.3}, {"head_yaw": 0.6, "body_yaw": 0.4}, {"head_x": 0.01, "head_roll": 0.2}):
        x = targets_array(robot, **pose)
        q = np.array([j.rest for j in robot.joints])
        q[:7] = robot.kinematics.stage.solve(x[None])[0]
        assert scene.assembler.move(d, seat.qpos_adr, q) < 1e-9
        mujoco.mj_kinematics(scene.model, d)
        T = np.eye(4)
        base_pos = d.xpos[base.id]
        T[:3, :3] = d.site_xmat[site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[site] - base_pos - [0, 0, HEAD_Z_OFFSET]
        sim_x = relative_targets(T[None], np.array([x[6]]))[0]
        np.testing.assert_allclose(sim_x[:3], x[:3], atol=1e-4)
        np.testing.assert_allclose(sim_x[3:], x[3:], atol=1e-3)


@pytest.mark.parametrize("asked, name, bound", [
    ({"head_yaw": 1.6}, "head_yaw", 1.1345),  # 92°: beyond the vendor's 65° relative yaw
    ({"head_yaw": -1.6}, "head_yaw", -1.1345),
    ({"body_yaw": 3.1}, "body_yaw", 2.7925 - 0.05),  # beyond 160°: the yaw_body motor's soft margin binds
    ({"head_x": 0.05}, "head_x", 0.02),
    ({"head_pitch": 0.9}, "head_pitch", 0.6),
])
def test_targets_beyond_a_limit_are_clamped_to_it(robot, asked, name, bound):
    p = robot.kinematics.workspace.project(targets_array(robot, **asked)[None])
    k = robot.kinematics.target_names.index(name)
    assert p.targets[0, k] == pytest.approx(bound, abs=1e-4)  # bisection: 1/65536 of the way
    assert robot.kinematics.workspace.allowed_joints(p.joints)[0]


def test_a_pose_beyond_the_platforms_reach_is_pulled_back_toward_rest(robot):
    kin = robot.kinematics
    x = targets_array(robot, head_z=0.009, head_pitch=0.5, head_roll=0.45)  # up and tilted
    assert not kin.workspace.allowed_joints(kin.stage.solve(x[None]))[0]  # each inside its box
    p = kin.workspace.project(x[None])
    assert p.limited[0] and kin.workspace.allowed_joints(p.joints)[0]
    rest = kin.array("rest")
    share = (p.targets[0] - rest) / np.where(x != rest, x - rest, 1.0)
    moved = x != rest
    assert np.allclose(share[moved], share[moved][0]) and 0.3 < share[moved][0] < 1.0  # along the segment
    motors = np.array([[j.lower, j.upper] for j in robot.joints[1:7]])
    assert np.all(p.joints[0, 1:] >= motors[:, 0]) and np.all(p.joints[0, 1:] <= motors[:, 1])


def test_the_closed_chains_hold_in_the_check(robot):
    from sim.check import CHAIN_MAX_GAP, check_trajectory

    traj, x = nodding_trajectory(robot)
    report = check_trajectory(traj, [robot])
    assert report.passed, report.reasons
    (chain,) = report.chains
    assert chain.constraints == 5 and 0 < chain.max_gap < 0.1 * CHAIN_MAX_GAP
    # the check reads the targets back from the commanded servo angles
    head_yaw = next(t for t in report.targets if t.target == "head_yaw")
    assert head_yaw.max_value == pytest.approx(x[:, 5].max(), abs=1e-4)
    assert head_yaw.outside_limits == 0


def test_motors_that_fight_the_platform_fail_the_check(robot):
    """Every Stewart motor turned 0.6 rad further the way that lifts the head: past the rods'
    reach, so the chain cannot follow, the servos cannot track, and the check says so."""
    from dyadbot.trajectory import RobotTrack, Trajectory
    from sim.check import check_trajectory

    traj, _ = nodding_trajectory(robot)
    q = traj.tracks[0].positions.copy()
    ramp = np.clip(np.arange(len(q)) / 100.0, 0, 1) * 0.6
    for k in range(1, 7):
        q[:, robot.joint_names.index(f"stewart_{k}")] += ramp * (-1) ** (k + 1)
    bad = Trajectory(traj.fps, (RobotTrack(robot.name, robot.joint_names, q),))
    report = check_trajectory(bad, [robot])
    assert not report.passed
    assert any("stewart_" in r and ("tracking" in r or "saturated" in r) for r in report.reasons), \
        report.reasons
