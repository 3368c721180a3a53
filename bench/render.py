"""Video render speed in frames per second (offscreen; OSMesa unless MUJOCO_GL says otherwise).

Baseline in the same process: the bare MuJoCo render loop (mj_forward, update_scene,
render) at the same size without encoding, then `render_video` robots only, then with the
stick-figure people panel, each writing a 640×360 MP4 of a 6 s trajectory at 30 fps.

    .venv/bin/python bench/render.py
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from dyadbot.motion import DyadMotion  # noqa: E402
from dyadbot.robot import load_robot  # noqa: E402
from dyadbot.trajectory import RobotTrack, Trajectory  # noqa: E402
from sim.render import render_video  # noqa: E402
from sim.scene import CAMERA, build_scene  # noqa: E402

SECONDS, FPS, SIZE = 6.0, 30, (640, 360)


def trajectory(robots) -> Trajectory:
    t = np.arange(int(SECONDS * 100)) / 100
    tracks = []
    for robot in robots:
        cols = [np.clip(j.rest + 0.2 * (j.upper - j.lower) * np.sin(2 * t + k), j.lower, j.upper)
                for k, j in enumerate(robot.joints)]
        tracks.append(RobotTrack(robot.name, robot.joint_names, np.column_stack(cols)))
    return Trajectory(100.0, tuple(tracks), source="bench")


def motion() -> DyadMotion:
    T = int(SECONDS * 30)
    poses = np.zeros((2, T, 165))
    t = np.arange(T) / 30
    poses[:, :, 3 * 16 + 2] = -1.2 + 0.3 * np.sin(3 * t)  # left shoulder: arm down, waving
    poses[:, :, 3 * 17 + 2] = 1.2
    speaking = np.stack([t % 4 < 2, t % 4 >= 2])
    return DyadMotion(30.0, poses, np.zeros((2, T, 10)), np.zeros((2, T, 3)), np.zeros((2, 10)),
                      speaking, ("a", "b"))


def bare_render_fps(robots, n: int) -> float:
    scene = build_scene(robots)
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.rest_qpos()
    renderer = mujoco.Renderer(m, height=SIZE[1], width=SIZE[0])
    try:
        renderer.update_scene(d, camera=CAMERA)
        renderer.render()  # warm-up
        t0 = time.perf_counter()
        for k in range(n):
            d.qpos[scene.qpos_adr[0]] = 0.01 * k
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera=CAMERA)
            renderer.render()
        return n / (time.perf_counter() - t0)
    finally:
        renderer.close()


def main() -> None:
    robots = [load_robot("desk-dxl"), load_robot("desk-sts")]
    traj, people = trajectory(robots), motion()
    frames = int(round(SECONDS * FPS))
    print(f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}; {frames} frames at {SIZE[0]}x{SIZE[1]}")
    print(f"  baseline: bare render loop, no encoding   {bare_render_fps(robots, frames):6.1f} frames/s")
    with tempfile.TemporaryDirectory() as tmp:
        for label, kwargs in (("render_video, robots only", {}),
                              ("render_video, people panel + robots", {"motion": people})):
            t0 = time.perf_counter()
            render_video(traj, Path(tmp) / "bench.mp4", fps=FPS, size=SIZE, progress=False, **kwargs)
            wall = time.perf_counter() - t0
            print(f"  {label:<38} {frames / wall:6.1f} frames/s  ({wall:.1f} s for {SECONDS:g} s of video)")


if __name__ == "__main__":
    main()
