"""Replay of the real BEAT2 clip (../shared/data/beat2_scott, kept outside the project).

Uses the real clip: skips when it is absent. A real speaker's motion must import, retarget
onto both robots (mirrored for the second) and pass the MuJoCo check.
"""

import numpy as np
import pytest

from dyadbot.importers import load_motion
from dyadbot.robot import load_robot
from retarget import retarget_motion
from sim.check import check_trajectory

pytestmark = pytest.mark.beat2


def test_real_clip_replays_on_both_robots_and_passes_the_check(beat2_npz):
    motion = load_motion(beat2_npz)
    assert motion.n_people == 1 and motion.fps == 30.0 and motion.n_frames == 1906
    robots = [load_robot("desk-dxl"), load_robot("desk-sts")]
    traj, summaries = retarget_motion(motion, robots, rate=100.0, mirror=True)
    assert traj.n_frames == round(1906 / 30 * 100)
    report = check_trajectory(traj, robots)
    assert report.passed, report.reasons
    # the speaker gestures: both arms of desk-dxl move by a visible amount
    dxl = traj.track("desk-dxl")
    for joint in ("left_shoulder_pitch", "right_shoulder_pitch", "left_elbow", "right_elbow"):
        assert np.ptp(dxl.column(joint)) > 0.3, joint
    # mirrored: desk-sts's left flipper follows the speaker's right arm
    sts = traj.track("desk-sts")
    r = np.corrcoef(sts.column("left_flipper"), dxl.column("right_shoulder_pitch"))[0, 1]
    assert r > 0.5
