"""Lighter meshes for video: visual-only meshes reduced to a face budget by vertex clustering.

A vendor's CAD export can be heavy — Reachy Mini's MJCF draws about 0.9 million triangles
per robot — and software OpenGL (OSMesa) renders a frame of two such robots from three
cameras in seconds. A video at 160×180 pixels per camera shows none of that detail, so the
scene built for a video (`build_scene(..., max_mesh_faces=...)`) replaces every mesh that
only visual geoms use (no collision: `contype` and `conaffinity` 0) and that has more faces
than its budget with a clustered copy. The budget is `max_faces` for a part FULL_DETAIL_SIZE
across or larger and falls with the square of its size below that (a screw takes a few
pixels), down to MIN_FACES. Clustering: vertices snapped to a grid whose cell grows until the
mesh fits the budget, each cluster merged to its mean, faces that collapse dropped. Meshes
that collide, and so every contact the check sees, are never touched; the check builds its
scene without a budget.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dyadbot.mujoco_env import import_mujoco

mujoco = import_mujoco()

FULL_DETAIL_SIZE = 0.15  # m: parts this large or larger get the whole budget
MIN_FACES = 200  # the smallest budget of a part
GROWTH = 1.35  # cell size factor between tries
TRIES = 24

_cache: dict[tuple, dict[str, tuple[np.ndarray, np.ndarray]]] = {}


def lighten_meshes(spec: mujoco.MjSpec, max_faces: int, key: tuple | None = None) -> int:
    """Replace `spec`'s visual-only meshes over `max_faces` faces (module docstring); returns
    how many were replaced. `key` caches the result for specs of the same robot."""
    cached = _cache.get((key, max_faces)) if key is not None else None
    if cached is None:
        cached = _lightened(spec.copy().compile(), max_faces)  # a copy: compiling keeps state
        if key is not None:
            _cache[(key, max_faces)] = cached
    for name, (vert, face) in cached.items():
        mesh = spec.mesh(name)
        mesh.file = ""
        mesh.uservert = vert.reshape(-1).tolist()
        mesh.userface = face.reshape(-1).tolist()
        mesh.usernormal, mesh.userfacenormal = [], []  # MuJoCo recomputes them
        mesh.usertexcoord, mesh.userfacetexcoord = [], []
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # drawn only: volume irrelevant
    return len(cached)


def _lightened(model: mujoco.MjModel, max_faces: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    mesh_geoms = model.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    colliding = mesh_geoms & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    keep = set(model.geom_dataid[colliding].tolist())
    out = {}
    for mid in range(model.nmesh):
        if mid in keep or model.mesh_facenum[mid] <= MIN_FACES:
            continue
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        vert = _original_frame(model, mid, model.mesh_vert[va:va + vn])
        face = np.asarray(model.mesh_face[fa:fa + fn], dtype=np.int64)
        size = float(np.max(np.ptp(vert, axis=0)))
        budget = max(MIN_FACES, int(max_faces * min(1.0, size / FULL_DETAIL_SIZE) ** 2))
        if fn > budget:
            out[model.mesh(mid).name] = cluster(vert, face, budget)
    return out


def _original_frame(model: mujoco.MjModel, mid: int, vert: np.ndarray) -> np.ndarray:
    """Compiled mesh vertices back in the asset's frame (MuJoCo re-centres meshes on their
    inertia frame, `mesh_pos`/`mesh_quat`, and moves the geoms to match)."""
    w, x, y, z = model.mesh_quat[mid]
    return Rotation.from_quat([x, y, z, w]).apply(vert) + model.mesh_pos[mid]


def cluster(vert: np.ndarray, face: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a growing grid until at most `max_faces` faces remain."""
    lo = vert.min(axis=0)
    extent = float(np.max(vert.max(axis=0) - lo)) or 1.0
    cell = extent / np.sqrt(max_faces) / 4
    best = (vert, face)
    for _ in range(TRIES):
        v, f = _cluster_once(vert, face, lo, cell)
        if len(f) >= 4:
            best = (v, f)
        if len(f) <= max_faces:
            break
        cell *= GROWTH
    return best


def _cluster_once(vert: np.ndarray, face: np.ndarray, lo: np.ndarray,
                  cell: float) -> tuple[np.ndarray, np.ndarray]:
    """One clustering pass. Vertices merge only within a cell *and* a normal direction (the
    nearest of 26), so the two sides of a thin printed shell stay apart; faces that turn over
    (their normal against the original's) are dropped."""
    normal = _face_normals(vert, face)
    vnormal = np.zeros_like(vert)
    for k in range(3):
        np.add.at(vnormal, face[:, k], normal)
    direction = np.rint(vnormal / np.maximum(np.abs(vnormal).max(axis=1, keepdims=True), 1e-12)
                        * 0.99).astype(np.int64)  # each axis -1, 0 or 1: 26 directions
    cells = np.floor((vert - lo) / cell).astype(np.int64)  # < 2**16 per axis: extent / cell
    key = ((cells[:, 0] << 16 | cells[:, 1]) << 16 | cells[:, 2]) * 27 + (direction + 1) @ [9, 3, 1]
    _, group, counts = np.unique(key, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    merged = np.column_stack([np.bincount(group, weights=vert[:, k]) for k in range(3)]) / counts[:, None]
    f = group[face]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    keep &= np.einsum("ij,ij->i", _face_normals(merged, f), normal) > 0
    f = f[keep]
    g = np.sort(f, axis=1)
    _, first = np.unique((g[:, 0] * len(merged) + g[:, 1]) * len(merged) + g[:, 2], return_index=True)
    f = f[np.sort(first)]
    used, f = np.unique(f, return_inverse=True)  # drop vertices no face uses
    return merged[used], f.reshape(-1, 3)


def _face_normals(vert: np.ndarray, face: np.ndarray) -> np.ndarray:
    """Unnormalised face normals (length = twice the area)."""
    a, b, c = vert[face[:, 0]], vert[face[:, 1]], vert[face[:, 2]]
    return np.cross(b - a, c - a)
