"""Retargeting speed: motion frames per second per robot (target ≥ 50,000).

Runs on the real BEAT2 clip when ../shared/data has it, else on synthetic motion of the same
length. Baseline in the same process: the same rules evaluated frame by frame in a Python
loop, to show what vectorising buys.

    .venv/bin/python bench/retarget_speed.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from timing import best_of  # bench/timing.py

from dyadbot.motion import DyadMotion
from dyadbot.robot import load_robot
from retarget import retarget_person
from retarget.rules import PoseRotations, evaluate_rule

BEAT2 = Path(__file__).resolve().parents[2] / "shared" / "data" / "beat2_scott" / "2_scott_0_1_1.npz"


def load() -> tuple[DyadMotion, str]:
    if BEAT2.is_file():
        z = np.load(BEAT2)
        return DyadMotion.single(30.0, z["poses"], z["expressions"], z["trans"], z["betas"]), "BEAT2 clip"
    rng = np.random.default_rng(0)
    poses = np.cumsum(rng.normal(0, 0.01, (1906, 165)), axis=0)
    return DyadMotion.single(30.0, poses, np.zeros((1906, 100))), "synthetic random walk"




def main() -> None:
    motion, what = load()
    print(f"motion: {what}, {motion.n_frames} frames at {motion.fps:g} fps → 100 Hz control")
    for name in ("desk-dxl", "desk-sts"):
        robot = load_robot(name)
        full = best_of(lambda robot=robot: retarget_person(motion, robot, rate=100.0))
        rate = motion.n_frames / full
        n_loop = 200
        poses = motion.poses[0, :n_loop]

        def per_frame(robot=robot, poses=poses, n_loop=n_loop):
            for k in range(n_loop):
                rot = PoseRotations(poses[k : k + 1])
                for j in robot.joints:
                    evaluate_rule(j.rule, rot, motion.expressions[0, k : k + 1], j.rest)

        loop = n_loop / best_of(per_frame, 2)
        print(f"{name}: {rate:,.0f} frames/s (full pipeline, target ≥ 50,000); "
              f"per-frame loop of the rules alone {loop:,.0f} frames/s; ratio {rate / loop:.0f}×")


if __name__ == "__main__":
    main()
