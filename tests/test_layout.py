"""The SMPL-X layout is the one source of truth: names, parents and groups must agree."""

import numpy as np
import pytest

from dyadbot import smplx_layout as L
from dyadbot.errors import InputError


def test_layout_sizes_and_documented_indices():
    assert len(L.JOINT_NAMES) == 55 and L.POSE_DIM == 165
    assert L.JOINT_NAMES[0] == "pelvis" and L.JOINT_NAMES[22] == "jaw"
    assert L.JOINT_NAMES[23:25] == ("left_eye", "right_eye")
    assert L.JOINT_NAMES[25] == "left_index1" and L.JOINT_NAMES[40] == "right_index1"
    assert [L.JOINT_NAMES[25 + 3 * k][5:-1] for k in range(5)] == ["index", "middle", "pinky", "ring", "thumb"]


def test_parents_form_a_tree_rooted_at_pelvis():
    assert L.PARENTS[0] == -1
    assert all(0 <= p < i for i, p in enumerate(L.PARENTS) if i)
    assert L.PARENTS[L.joint_index("left_elbow")] == L.joint_index("left_shoulder")
    assert L.PARENTS[L.joint_index("right_thumb1")] == L.joint_index("right_wrist")


def test_groups_partition_the_joints():
    groups = L.GLOBAL + L.UPPER_BODY + L.LOWER_BODY + L.FACE + L.HANDS
    assert sorted(groups) == list(range(55))


def test_pose_columns_and_chain():
    assert list(L.pose_columns([22])) == [66, 67, 68]
    assert L.chain_between("spine3", "left_elbow") == tuple(
        L.joint_index(n) for n in ("left_collar", "left_shoulder", "left_elbow"))
    with pytest.raises(InputError, match="not below"):
        L.chain_between("left_collar", "right_elbow")


def test_unknown_joint_name_lists_valid_names():
    with pytest.raises(InputError, match="left_elbow"):
        L.joint_index("left_elbw")


def test_canonical_skeleton_is_read_only_and_left_is_plus_x():
    assert not L.CANONICAL_OFFSETS.flags.writeable
    assert L.CANONICAL_OFFSETS[L.joint_index("left_shoulder"), 0] > 0
    assert L.CANONICAL_OFFSETS[L.joint_index("right_elbow"), 0] < 0
    assert np.all(L.CANONICAL_OFFSETS[[L.joint_index("left_knee"), L.joint_index("left_ankle")], 1] < 0)
