"""Run commanded joint positions through the scene's physics and record what happens.

Control is a zero-order hold, like a servo bus: at each sample time the position
actuators get that sample's positions and keep them until the next sample. The physics
runs at the scene's timestep (2 ms); the steps between two samples are taken with one
`mj_step(m, d, nstep=k)` call, where k follows the sample times (so a rate that does not
divide 500 Hz, or recorded, uneven times, hold each command for its own share of steps).
State and contacts are recorded once per sample, after the steps of the previous sample.

Closed chains (the MJCF's equality constraints) are simulated as MuJoCo simulates them, as
soft constraints; the passive joints start closed at the first sample (`sim.assemble`), and
each sample records, per seat, the largest distance by which a constraint is open.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.scene import Scene


@dataclass(frozen=True, eq=False)
class SimResult:
    """Per-sample simulated state; joint columns are the scene's seats in robot.toml order."""

    times: np.ndarray  # (N,) seconds from the first sample
    command: np.ndarray  # (N, J)
    qpos: np.ndarray  # (N, J)
    qvel: np.ndarray  # (N, J)
    force: np.ndarray  # (N, J) actuator force, N·m
    contact_tick: np.ndarray  # (K,) sample index of each recorded contact
    contact_geoms: np.ndarray  # (K, 2) geom ids of each recorded contact
    wall_seconds: float
    chain_gap: np.ndarray | None = None  # (N, seats) largest open equality constraint, m (or rad)

    @property
    def sim_seconds(self) -> float:
        return float(self.times[-1] - self.times[0])


def step_counts(times: np.ndarray, timestep: float) -> np.ndarray:
    """Physics steps between consecutive samples: each command holds until the next sample."""
    boundary = np.rint((np.asarray(times) - times[0]) / timestep).astype(np.int64)
    return np.diff(boundary)


def simulate(scene: Scene, command: np.ndarray, times: np.ndarray) -> SimResult:
    """Start at the first sample (qpos set to it, at rest) and track every sample in turn."""
    m = scene.model
    d = mujoco.MjData(m)
    qa, da, aa = scene.qpos_adr, scene.dof_adr, scene.actuator_ids
    command = np.ascontiguousarray(command, dtype=np.float64)
    n = command.shape[0]
    steps = step_counts(times, m.opt.timestep)
    qpos = np.empty_like(command)
    qvel = np.empty_like(command)
    force = np.empty_like(command)
    ticks: list[int] = []
    pairs: list[np.ndarray] = []

    gaps = _GapMeter(scene, n)

    start = time.perf_counter()
    d.qpos[:] = scene.rest_qpos()
    scene.assembler.move(d, qa, command[0])
    d.ctrl[aa] = command[0]
    mujoco.mj_forward(m, d)
    for i in range(n):
        if i and steps[i - 1]:
            mujoco.mj_step(m, d, nstep=int(steps[i - 1]))
        qpos[i] = d.qpos[qa]
        qvel[i] = d.qvel[da]
        force[i] = d.actuator_force[aa]
        gaps.record(i, d)
        if d.ncon:
            g = d.contact.geom[: d.ncon]
            ticks.extend([i] * len(g))
            pairs.append(np.array(g, dtype=np.int64))
        d.ctrl[aa] = command[i]
    wall = time.perf_counter() - start

    return SimResult(
        times=np.asarray(times, dtype=np.float64) - times[0], command=command, qpos=qpos,
        qvel=qvel, force=force, contact_tick=np.asarray(ticks, dtype=np.int64),
        contact_geoms=np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64),
        wall_seconds=wall, chain_gap=gaps.gap,
    )


class _GapMeter:
    """Per sample and seat, the largest residual (its norm) of that seat's equality constraints."""

    def __init__(self, scene: Scene, n: int):
        self.seat_of = scene.eq_seat
        self.n_seats = len(scene.seats)
        self.gap = np.zeros((n, self.n_seats)) if len(self.seat_of) else None

    def record(self, i: int, d) -> None:
        if self.gap is None:
            return
        rows = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        if not len(rows):
            return
        # a constraint's rows are the components of its residual (3 for `connect`)
        size = np.sqrt(np.bincount(d.efc_id[rows], weights=d.efc_pos[rows] ** 2,
                                   minlength=len(self.seat_of)))
        for s in range(self.n_seats):
            mine = size[self.seat_of == s]
            if len(mine):
                self.gap[i, s] = mine.max()
