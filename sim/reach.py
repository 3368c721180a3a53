"""How much room a robot takes on the table, measured from its compiled MJCF.

Three figures, in the robot's base frame (the MJCF's world frame: z up, the base on z = 0):

- `rest_radius`: the farthest any geom reaches from the base's vertical axis in the rest pose
  (the robot's footprint, arms included, as it stands still);
- `reach`: the same over the joint ranges, the maximum over the configurations
  `sim.configurations` gives (the rest pose, each joint — or each task-space target of a
  kinematics stage — alone at each of its limits, and seeded uniform samples);
- `height`: the top of the highest geom in the rest pose.

Every geom counts (collision and visual: a visual shell that overlaps the partner is as
wrong on video as a collision), except planes and height fields. Spheres, capsules and
cylinders are measured from their centres or axis ends plus their radius, anything else from
the corners of its bounding box, so the figures are never smaller than the geometry. Joints
that are not the robot's servos (passive ones) stay where the MJCF puts them, unless they
close a chain: then `sim.assemble` solves them for every configuration, and a configuration
whose chains cannot close is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.mujoco_env import import_mujoco

mujoco = import_mujoco()

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
_SKIP = (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)


@dataclass(frozen=True)
class RobotSize:
    """Room a robot needs, in metres, from its base's vertical axis (see the module text)."""

    rest_radius: float
    reach: float
    height: float


CLOSED_TOLERANCE = 1e-6  # m: a configuration whose chains close worse than this is left out


def measure(model: mujoco.MjModel, qpos_adr: np.ndarray, poses: np.ndarray,
            assembler=None) -> RobotSize:
    """Measure a robot compiled alone (`robot_spec(robot).compile()`) over `poses`, (S, J)
    angles of its servo joints at `qpos_adr`, the rest pose first; `assembler`
    (`sim.assemble.ChainAssembler`) closes its chains when it has any."""
    keep = np.flatnonzero(~np.isin(model.geom_type, _SKIP))
    local, pad = _geom_points(model, keep)
    xpos, xmat = _pose_geoms(model, qpos_adr, np.asarray(poses, float), keep, assembler)
    world = np.einsum("sgij,gkj->sgki", xmat, local) + xpos[:, :, None, :]
    radius = np.hypot(world[..., 0], world[..., 1]).max(axis=2) + pad  # (poses, geoms)
    top = world[0, ..., 2].max(axis=1) + pad
    return RobotSize(rest_radius=float(radius[0].max()), reach=float(radius.max()),
                     height=float(top.max()))


def _geom_points(model: mujoco.MjModel, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eight points per geom in its own frame and a padding radius around them that together
    enclose the geom: a sphere's centre, a capsule's or cylinder's axis ends (plus radius), or
    the corners of the bounding box of anything else (boxes, ellipsoids, meshes)."""
    local = np.zeros((len(geoms), 8, 3))
    pad = np.zeros(len(geoms))
    for k, g in enumerate(geoms):
        kind, size = model.geom_type[g], model.geom_size[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            pad[k] = size[0]
        elif kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            local[k, :, 2] = np.repeat([size[1], -size[1]], 4)
            pad[k] = size[0]
        else:
            aabb = model.geom_aabb[g]
            local[k] = aabb[:3] + _CORNERS * aabb[3:]
    return local, pad


def _pose_geoms(model: mujoco.MjModel, qpos_adr: np.ndarray, poses: np.ndarray,
                geoms: np.ndarray, assembler=None) -> tuple[np.ndarray, np.ndarray]:
    """World position and orientation of `geoms` in each pose (forward kinematics only; the
    chains closed from one pose to the next where there are any). Poses whose chains do not
    close are dropped; the rest pose (the first) always counts."""
    data = mujoco.MjData(model)
    closed = assembler is not None and assembler.active
    xpos, xmat = [], []
    for s, q in enumerate(poses):
        if closed:
            if s:
                start = data.qpos.copy()
            if assembler.move(data, qpos_adr, q) > CLOSED_TOLERANCE and s:
                data.qpos[:] = start  # an unreachable sample: skip it, go on from the last
                continue
        else:
            data.qpos[qpos_adr] = q
            mujoco.mj_kinematics(model, data)
        xpos.append(data.geom_xpos[geoms].copy())
        xmat.append(data.geom_xmat[geoms].reshape(-1, 3, 3).copy())
    return np.array(xpos), np.array(xmat)
