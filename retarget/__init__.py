"""SMPL-X motion → robot joint trajectories, driven by the rules in each robot.toml.

    from retarget import retarget_motion
    traj, summary = retarget_motion(motion, [load_robot("desk-dxl"), load_robot("desk-sts")])

Depends on `dyadbot` core types only.
"""

from retarget.pipeline import JointSummary, RetargetSummary, retarget_motion, retarget_person

__all__ = ["JointSummary", "RetargetSummary", "retarget_motion", "retarget_person"]
