"""Two Reachy Minis replaying people: the real BEAT2 clip (../shared/data/beat2_scott/
2_scott_0_1_1.npz, a lecturer, kept outside the project; skips when it is absent) mirrored
onto two Reachy Minis passes the MuJoCo check with the closed chains held, and a short
scripted exchange goes through `dyadbot replay` to a video. Skips when the `reachy` extra is
absent."""

from __future__ import annotations

import json

import numpy as np
import pytest
from reachy_helpers import needs_reachy, reachy

from dyadbot.cli.main import main
from dyadbot.demo_motion import scripted_exchange

pytestmark = needs_reachy


@pytest.mark.beat2
@pytest.mark.slow
def test_the_beat2_clip_on_two_reachy_minis_passes_the_check(beat2_npz):
    """Uses the real BEAT2 clip 2_scott_0_1_1.npz (one person, 63.5 s at 30 fps)."""
    from dyadbot.importers import load_motion
    from retarget import retarget_motion
    from sim.check import CHAIN_MAX_GAP, check_trajectory

    motion = load_motion(beat2_npz)
    assert motion.n_people == 1 and motion.n_frames == 1906
    robot = reachy()
    traj, summaries = retarget_motion(motion, [robot, robot], rate=100.0, mirror=True)
    report = check_trajectory(traj, [robot, robot])
    assert report.passed, report.reasons
    assert not report.contacts
    assert len(report.chains) == 2 and all(c.max_gap < 0.1 * CHAIN_MAX_GAP for c in report.chains)
    assert all(t.outside_limits == 0 for t in report.targets)
    # the lecturer's head moves the robot's head, his lean its head's offset, his face its antennas
    spread = {(t.seat, t.target): t.max_value - t.min_value for t in report.targets}
    for seat in (0, 1):
        assert spread[seat, "head_yaw"] > 0.3 and spread[seat, "head_pitch"] > 0.3
        assert spread[seat, "head_roll"] > 0.2 and spread[seat, "head_x"] > 0.02
        assert spread[seat, "body_yaw"] > 0.1
    antenna = traj.tracks[0].column("right_antenna")
    assert np.ptp(antenna) > 0.5 and np.std(antenna) > 0.08
    # mirrored: the second robot's head turns the other way
    yaw = {t.seat: (t.min_value, t.max_value) for t in report.targets if t.target == "head_yaw"}
    assert yaw[0][0] == pytest.approx(-yaw[1][1], abs=1e-3)


def test_replay_of_a_scripted_exchange_writes_a_video(tmp_path, capsys):
    motion = tmp_path / "talk.npz"
    scripted_exchange(duration=1.5).save(motion)
    video, report = tmp_path / "talk.mp4", tmp_path / "check.json"
    code = main(["replay", str(motion), "--robots", "reachy-mini,reachy-mini", "--video", str(video),
                 "--report", str(report), "--quiet"])
    out, err = capsys.readouterr()
    checked = json.loads(report.read_text())
    assert code == 0 and checked["passed"], (checked["reasons"], err)
    assert {c["robot"] for c in checked["chains"]} == {"reachy-mini"}
    assert video.stat().st_size > 10_000 and "Traceback" not in err

    import imageio.v2 as imageio

    frames = imageio.mimread(video, memtest=False)
    assert len(frames) == 45 and frames[0].shape == (360, 640, 3)
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 0.2  # the robots move
