"""PNG plot of a trajectory: one subplot per joint per robot, position against its limits."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dyadbot.atomic import atomic_output
from dyadbot.errors import InputError
from dyadbot.robot import RobotDescription
from dyadbot.trajectory import Trajectory
from sim.tracks import match_tracks


def plot_trajectory(traj: Trajectory, out_png: str | os.PathLike,
                    robots: list[RobotDescription] | None = None) -> Path:
    """Write a PNG: a column per robot, a row per joint, limits as dashed lines (atomic)."""
    out = Path(out_png)
    if out.suffix.lower() != ".png":
        raise InputError(f"{out}: the plot is a PNG; give a path ending in .png")
    matched = match_tracks(traj, robots)
    t = traj.times - traj.times[0]
    rows = max(len(mt.robot.joints) for mt in matched)
    cols = len(matched)
    height = 1.35 * rows + 0.6
    fig = Figure(figsize=(6.5 * cols, height), dpi=100)
    FigureCanvasAgg(fig)  # Agg canvas: no GUI backend, no pyplot global state
    # fixed margins in inches: matplotlib's constrained layout took ~3 s of the demo on this
    # grid of 20-odd rows and gave the same picture
    fig.subplots_adjust(left=0.55 / (6.5 * cols), right=1 - 0.15 / (6.5 * cols),
                        top=1 - 0.75 / height, bottom=0.45 / height, wspace=0.12,
                        hspace=0.55)
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex=True, squeeze=False))
    for c, mt in enumerate(matched):
        for r in range(rows):
            ax = axes[r, c]
            if r >= len(mt.robot.joints):
                ax.set_axis_off()
                continue
            j = mt.robot.joints[r]
            ax.plot(t, mt.positions[:, r], lw=1.0, color="C0")
            for limit in (j.lower, j.upper):
                ax.axhline(limit, ls="--", lw=0.8, color="C3")
            pad = 0.08 * (j.upper - j.lower)
            lo = min(j.lower, float(mt.positions[:, r].min()))
            hi = max(j.upper, float(mt.positions[:, r].max()))
            ax.set_ylim(lo - pad, hi + pad)
            ax.set_ylabel("rad", fontsize=7)
            ax.set_title(f"{mt.robot.name} · {j.name}", fontsize=8, loc="left")
            ax.tick_params(labelsize=7)
        last = axes[len(mt.robot.joints) - 1, c]
        last.set_xlabel("time (s)", fontsize=8)
        last.tick_params(labelbottom=True)
    fig.suptitle(f"{traj.source or 'trajectory'}: {traj.duration:.2f} s at {traj.fps:g} Hz", fontsize=9)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, format="png")
    return out
