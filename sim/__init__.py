"""MuJoCo simulation of the robots: scene assembly, the trajectory check, video and plots.

Depends on `dyadbot` core types only (robot descriptions, trajectories, motion, atomic
output); never on the CLI, the generator or the servo buses.

MuJoCo picks its OpenGL backend once, when it is first imported. So that offscreen video
works on a headless Linux machine, importing `sim` sets `MUJOCO_GL=osmesa` unless the
environment already names a backend (`MUJOCO_GL=egl` is faster where a GPU driver exists),
and stops MuJoCo writing MUJOCO_LOG.TXT into the working folder (`dyadbot.mujoco_env`).
Code that imports `mujoco` before `sim` must set `MUJOCO_GL` itself.
"""

from dyadbot.mujoco_env import import_mujoco

import_mujoco()
