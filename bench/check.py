"""MuJoCo check speed as a multiple of real time (target ≥ 50× for both robots at 100 Hz).

A 20 s trajectory in which every joint of both shipped robots swings at up to half its
max_velocity. Baseline in the same process: raw physics of the same scene (one
`mj_step(m, d, nstep=…)` call for the whole duration), then the per-sample simulation loop
alone, then the whole `check_trajectory` (scene build, loop and statistics).

    .venv/bin/python bench/check.py
"""

from __future__ import annotations

import mujoco
import numpy as np
from timing import best_of  # bench/timing.py

from dyadbot.robot import load_robot
from dyadbot.trajectory import RobotTrack, Trajectory
from sim.check import check_trajectory
from sim.scene import build_scene
from sim.simulate import simulate

SECONDS = 20.0


def sine_trajectory(robots, fps: float, seconds: float = SECONDS) -> Trajectory:
    t = np.arange(int(seconds * fps)) / fps
    tracks = []
    for robot in robots:
        cols = []
        for k, j in enumerate(robot.joints):
            amp = 0.25 * (j.upper - j.lower)
            w = 0.5 * j.max_velocity / amp
            mid = np.clip(j.rest, j.lower + amp, j.upper - amp)
            ramp = np.minimum(t / 0.5, 1.0)
            cols.append(j.rest + (mid - j.rest) * ramp + amp * np.sin(w * t + k) * ramp)
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(fps, tuple(tracks), source="bench sine")




def raw_physics_seconds(scene) -> float:
    """Wall time of the bare physics: rest pose held for SECONDS in one mj_step call."""
    m = scene.model
    d = mujoco.MjData(m)
    steps = int(round(SECONDS / m.opt.timestep))

    def run() -> None:
        d.qpos[:] = scene.rest_qpos()
        d.qvel[:] = 0
        d.ctrl[scene.actuator_ids] = d.qpos[scene.qpos_adr]
        mujoco.mj_step(m, d, nstep=steps)

    return best_of(run, 3)


def bench(robots) -> None:
    scene = build_scene(robots)
    m = scene.model
    print(f"\n{' + '.join(r.name for r in robots)}: {m.nv} dof, {m.ngeom} geoms")
    raw = raw_physics_seconds(scene)
    print(f"  baseline: raw mj_step, 2 ms steps in one call   {SECONDS / raw:7.0f}x real time")
    for fps in (100.0, 30.0):
        traj = sine_trajectory(robots, fps)
        cmd = np.concatenate([tr.positions for tr in traj.tracks], axis=1)
        loop = best_of(lambda: simulate(scene, cmd, traj.times), 3)  # noqa: B023
        full = best_of(lambda: check_trajectory(traj, robots), 3)  # noqa: B023
        report = check_trajectory(traj, robots)
        verdict = "pass" if report.passed else "FAIL: " + "; ".join(report.reasons[:2])
        print(f"  {fps:3.0f} Hz: simulation loop                   {SECONDS / loop:7.0f}x real time")
        print(f"  {fps:3.0f} Hz: check_trajectory (build + stats)  {SECONDS / full:7.0f}x real time"
              f"   [{verdict}]")


def main() -> None:
    dxl, sts = load_robot("desk-dxl"), load_robot("desk-sts")
    print(f"trajectory: {SECONDS:g} s, every joint at up to 0.5 x max_velocity; best of 3 runs")
    for robots in ([dxl, sts], [dxl], [sts]):
        bench(robots)
    print("\ntarget: check of both robots at 100 Hz >= 50x real time")


if __name__ == "__main__":
    main()
