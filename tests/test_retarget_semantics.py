"""Retargeting means the same thing in the world: checked in MuJoCo, not only on numbers.

Each test builds a canonical SMPL-X gesture (from a seated rest pose with the arms down),
retargets it onto both shipped robots standing face to face in the scene, poses the scene
with the first and the last frame, and checks where the matching robot part went in the
world: a nod makes the head's forward axis point down, a raised left arm raises the robot's
left arm and not its right, a smile perks the critter's ears. Left/right and sign
conventions are where retargeting usually goes wrong.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.motion import DyadMotion
from dyadbot.robot import load_robot
from dyadbot.smplx_layout import rest_pose
from retarget import retarget_motion
from sim.scene import build_scene

FPS = 30
ROBOTS = [load_robot("desk-dxl"), load_robot("desk-sts")]


@pytest.fixture(scope="module")
def scene():
    return build_scene(ROBOTS)


def gesture(joint_rotvecs: dict[str, tuple[float, float, float]] | None = None,
            pre_rotations: dict[str, tuple[float, float, float]] | None = None,
            smile: float = 0.0) -> DyadMotion:
    """Rest for 0.5 s, move to the gesture over 0.5 s, hold it for 0.7 s (both people)."""
    t = np.arange(int(1.7 * FPS)) / FPS
    w = np.clip((t - 0.5) / 0.5, 0, 1)
    w = w * w * (3 - 2 * w)  # smoothstep
    start = rest_pose()
    goal = start.copy()
    for name, rv in (joint_rotvecs or {}).items():
        goal[L.pose_columns([L.joint_index(name)])] = rv
    for name, rv in (pre_rotations or {}).items():
        cols = L.pose_columns([L.joint_index(name)])
        goal[cols] = (Rotation.from_rotvec(rv) * Rotation.from_rotvec(start[cols])).as_rotvec()
    poses = start + w[:, None] * (goal - start)
    expr = np.zeros((t.size, 10))
    for k, wt in L.EXPRESSION_CUES["smile"].items():
        expr[:, k] = smile * wt * w
    one = DyadMotion.single(FPS, poses, expressions=expr)
    return DyadMotion.stack([one, one])


class Posed:
    """The scene posed at the first and at the last frame of a retargeted gesture."""

    def __init__(self, scene, motion):
        traj, _ = retarget_motion(motion, ROBOTS)
        self.scene, self.model = scene, scene.model
        self.data = {}
        for key, k in (("first", 0), ("last", -1)):
            d = mujoco.MjData(self.model)
            for seat, track in zip(scene.seats, traj.tracks, strict=True):
                d.qpos[seat.qpos_adr] = track.positions[k]
            mujoco.mj_kinematics(self.model, d)
            self.data[key] = d

    def frame(self, seat: int, body: str, when: str = "last") -> np.ndarray:
        return self.data[when].body(f"s{seat}/{body}").xmat.reshape(3, 3).copy()

    def geom(self, seat: int, geom: str, when: str = "last") -> np.ndarray:
        return self.data[when].geom(f"s{seat}/{geom}").xpos.copy()

    def base_axes(self, seat: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(forward, left, up) of a seat's base in world coordinates."""
        m = self.frame(seat, "base", "first")
        return m[:, 0], m[:, 1], m[:, 2]

    def moved(self, seat: int, geom: str) -> np.ndarray:
        """World displacement of a geom from the first to the last frame, in the base's (fwd, left, up)."""
        f, left, up = self.base_axes(seat)
        dx = self.geom(seat, geom) - self.geom(seat, geom, "first")
        return np.array([dx @ f, dx @ left, dx @ up])


HEADS = [(0, "head"), (1, "head")]


def test_nod_down_points_both_heads_down(scene):
    p = Posed(scene, gesture(pre_rotations={"neck": (0.25, 0, 0), "head": (0.2, 0, 0)}))
    for seat, body in HEADS:
        fwd_first = p.frame(seat, body, "first")[:, 0]
        fwd_last = p.frame(seat, body)[:, 0]
        assert fwd_last[2] < fwd_first[2] - 0.3, f"seat {seat}: head did not look down"


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_shake_turns_heads_toward_the_same_side(scene, sign):
    """+y in SMPL-X turns the head to the person's left; the robot turns to its own left."""
    p = Posed(scene, gesture(pre_rotations={"neck": (0, 0.3 * sign, 0), "head": (0, 0.3 * sign, 0)}))
    for seat, body in HEADS:
        _, left, _ = p.base_axes(seat)
        assert sign * (p.frame(seat, body)[:, 0] @ left) > 0.35, f"seat {seat}: wrong turn"


def test_tilt_to_right_shoulder_tilts_heads_right(scene):
    p = Posed(scene, gesture(pre_rotations={"head": (0, 0, 0.35)}))
    for seat, body in HEADS:
        _, left, _ = p.base_axes(seat)
        up = p.frame(seat, body)[:, 2]
        assert up @ -left > 0.2, f"seat {seat}: head did not tilt to its right"


def test_left_arm_raised_forward(scene):
    p = Posed(scene, gesture({"left_collar": (0, 0, 0), "left_shoulder": (0, -np.pi / 2, 0),
                              "left_elbow": (0, 0, 0)}))
    fwd, _, up = p.moved(0, "left_hand")
    assert fwd > 0.05 and up > 0.05, "desk-dxl left hand should go forward and up"
    assert np.abs(p.moved(0, "right_hand")).max() < 0.01, "desk-dxl right hand must stay"
    fwd, _, up = p.moved(1, "left_flipper")
    assert up > 0.02 and fwd > 0.02, "desk-sts left flipper should swing forward and up"
    assert np.abs(p.moved(1, "right_flipper")).max() < 0.005, "desk-sts right flipper must stay"


def test_left_arm_raised_sideways(scene):
    p = Posed(scene, gesture({"left_collar": (0, 0, 0), "left_shoulder": (0, 0, -0.25),
                              "left_elbow": (0, 0, 0)}))
    _, left, up = p.moved(0, "left_hand")
    assert left > 0.04 and up > 0.04, "desk-dxl left hand should go out to its left and up"
    assert np.abs(p.moved(0, "right_hand")).max() < 0.01
    assert p.moved(1, "left_flipper")[2] > 0.02, "desk-sts left flipper should rise"
    assert np.abs(p.moved(1, "right_flipper")).max() < 0.005


def test_right_arm_raised_moves_only_the_right_arm(scene):
    p = Posed(scene, gesture({"right_collar": (0, 0, 0), "right_shoulder": (0, np.pi / 2, 0),
                              "right_elbow": (0, 0, 0)}))
    assert p.moved(0, "right_hand")[2] > 0.05 and np.abs(p.moved(0, "left_hand")).max() < 0.01
    assert p.moved(1, "right_flipper")[2] > 0.02 and np.abs(p.moved(1, "left_flipper")).max() < 0.005


def test_elbow_bent_brings_the_hand_up_toward_the_shoulder(scene):
    p = Posed(scene, gesture({"left_elbow": (0, -1.6, 0)}))
    shoulder = p.data["last"].body("s0/left_shoulder").xpos
    first = np.linalg.norm(p.geom(0, "left_hand", "first") - shoulder)
    last = np.linalg.norm(p.geom(0, "left_hand") - shoulder)
    assert last < first - 0.03 and p.moved(0, "left_hand")[2] > 0.02


def test_mouth_open_drops_the_jaw(scene):
    p = Posed(scene, gesture(pre_rotations={"jaw": (0.08, 0, 0)}))
    assert p.moved(0, "jaw")[2] < -0.002, "desk-dxl jaw should open downward"


def test_listener_smiling_perks_the_ears_up(scene):
    p = Posed(scene, gesture(smile=1.0))
    for ear in ("left_ear", "right_ear"):
        assert p.moved(1, ear)[2] > 0.002, f"desk-sts {ear} should rise with a smile"
    assert np.allclose(p.frame(1, "head"), p.frame(1, "head", "first"), atol=1e-6)
