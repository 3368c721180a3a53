"""The 3D scene of the page: both robots as the MuJoCo scene's geometry, both people as
stick figures, and labels; `Stage.show(t)` poses everything at time t.

Robots: the video's scene (`sim.scene.build_scene` with the video's light meshes), every
geom MuJoCo's renderer draws by default (groups 0–2, not transparent) of the robots and the
table — not the floor and walls — turned into a triangle mesh in its body's frame (boxes,
spheres, capsules, cylinders and ellipsoids tessellated with trimesh, meshes as compiled).
Each body is a viser frame; at each time the seats' joints are interpolated from the
trajectory (`sim.tracks.interpolate`), posed with `sim.scene.pose_robots` (closed chains
solved as in the video) and the frames of the moving bodies take MuJoCo's body poses.

People: `sim.skeleton.world_joints` (the video's forward kinematics over the canonical
skeleton): person A at x = −0.55 m facing +x, B at +0.55 m facing −x, each with its own
translation relative to its first frame — the two as they stood to each other — moved
`PEOPLE_OFFSET` behind the table so they do not stand in the robots. Bones are line
segments as thick as the video's capsules, the head a sphere, coloured as in the video
(`sim.skeleton.person_rgb`: paler while listening), with a label saying who speaks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot import smplx_layout as L
from dyadbot.view.inputs import ViewInput

PEOPLE_OFFSET = np.array([0.0, 1.0, 0.0])  # m: the people stand this far behind the table
VISIBLE_GROUPS = 3  # MuJoCo draws geom groups 0..2 by default
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's default geom colour: then the material's


@dataclass(frozen=True, eq=False)
class GeomMesh:
    """One geom as a triangle mesh in its body's frame, with its colour."""

    body: int
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) uint32
    rgb: tuple[int, int, int]
    opacity: float


def geom_meshes(scene) -> list[GeomMesh]:
    """The robots' and the table's drawn geoms of a `sim.scene.Scene`, as meshes."""
    model = scene.model
    out = []
    for g in range(model.ngeom):
        if scene.geom_seat[g] < -1 or model.geom_group[g] >= VISIBLE_GROUPS:
            continue  # floor and walls; geoms MuJoCo does not draw by default
        rgba = _geom_rgba(model, g)
        shape = _shape(model, g)
        if rgba[3] <= 0 or shape is None:
            continue
        verts, faces = shape
        rot = np.empty(9)
        _mujoco().mju_quat2Mat(rot, model.geom_quat[g])
        verts = verts @ rot.reshape(3, 3).T + model.geom_pos[g]
        out.append(GeomMesh(int(model.geom_bodyid[g]), verts.astype(np.float32),
                            faces.astype(np.uint32),
                            tuple(int(round(255 * c)) for c in rgba[:3]), float(rgba[3])))
    return out


def _mujoco():
    from dyadbot.mujoco_env import import_mujoco

    return import_mujoco()


def _geom_rgba(model, g: int) -> np.ndarray:
    rgba = np.asarray(model.geom_rgba[g], dtype=float)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        return np.asarray(model.mat_rgba[mat], dtype=float)
    return rgba


def _shape(model, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and faces of geom g in the geom's own frame; None for planes, height fields
    and SDFs (never part of a robot here)."""
    import trimesh

    mj = _mujoco().mjtGeom
    kind, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], dtype=float)
    if kind == mj.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        return np.array(model.mesh_vert[v0:v0 + nv]), np.array(model.mesh_face[f0:f0 + nf])
    if kind == mj.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif kind == mj.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == mj.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
    elif kind == mj.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 8])
    elif kind == mj.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=20)
    else:
        return None
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _bone_segments() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(parent, child) joint indices of the body bones and of the finger bones."""
    from sim import skeleton

    body = [(L.PARENTS[j], j) for j, r in skeleton.BONES if j not in set(L.HANDS)]
    hand = [(L.PARENTS[j], j) for j, r in skeleton.BONES if j in set(L.HANDS)]
    b, h = np.array(body), np.array(hand)
    return b[:, 0], b[:, 1], h[:, 0], h[:, 1]


def _rgb8(rgb: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in np.clip(rgb, 0, 1))


@dataclass(frozen=True)
class Moment:
    """What `Stage.show` put on screen: the time, the motion frame, who speaks."""

    t: float
    frame: int | None
    speaking: tuple[bool, ...]


class RobotNodes:
    """The robots (and the table) of a MuJoCo scene as viser nodes, posed from joint angles.

    Used by `Stage` (a trajectory's timeline) and by the live page (commanded positions as
    they happen). `people[i]` names the person driving seat i (None: nobody)."""

    def __init__(self, scene_api, robots, people: tuple[str | None, ...] = ()):
        import mujoco

        from sim.render import VIDEO_MESH_FACES
        from sim.scene import build_scene, pose_robots

        self.api = scene_api
        self.robots = list(robots)
        self.scene = build_scene(self.robots, max_mesh_faces=VIDEO_MESH_FACES)
        self._pose = pose_robots
        self.data = mujoco.MjData(self.scene.model)
        self.data.qpos[:] = self.scene.rest_qpos()
        mujoco.mj_forward(self.scene.model, self.data)
        self.people = tuple(people) + (None,) * (len(self.robots) - len(people))
        model = self.scene.model
        meshes = geom_meshes(self.scene)
        bodies = sorted({m.body for m in meshes})
        self.frames = {}
        for b in bodies:
            self.frames[b] = self.api.add_frame(f"/robots/body{b}", show_axes=False,
                                                position=self.data.xpos[b], wxyz=self.data.xquat[b])
        for k, m in enumerate(meshes):
            self.api.add_mesh_simple(f"/robots/body{m.body}/geom{k}", m.vertices, m.faces,
                                     color=m.rgb, opacity=None if m.opacity >= 1 else m.opacity,
                                     flat_shading=False, cast_shadow=False, receive_shadow=False)
        # bodies welded to the world (the table, each robot's base) never move
        self.moving = [b for b in bodies if int(model.body_weldid[b]) != 0]
        geom_of_body = {int(model.geom_bodyid[g]): g for g in range(model.ngeom)}
        self.body_seat = {b: int(self.scene.geom_seat[geom_of_body[b]]) for b in bodies}
        self.labels = []
        self._label_text = []
        for seat, size in zip(self.scene.seats, self.scene.sizes, strict=True):
            base = self.data.xpos[model.body_rootid[model.jnt_bodyid[seat.joint_ids[0]]]]
            text = self.label_text(seat.index, None)
            self._label_text.append(text)
            self.labels.append(self.api.add_label(
                f"/labels/robot{seat.index}", text,
                position=(float(base[0]), float(base[1]), float(base[2] + size.height + 0.04)),
                font_screen_scale=0.8))

    @property
    def rest(self) -> np.ndarray:
        """Every seat's rest pose (robot.toml order, seat by seat)."""
        return np.concatenate([s.rest for s in self.scene.seats])

    def label_text(self, seat: int, speaking: bool | None) -> str:
        who = self.people[seat]
        text = self.robots[seat].name + (f" ← {who}" if who else "")
        return text if speaking is None else f"{text} · {'speaking' if speaking else 'listening'}"

    def set_labels(self, speaking: tuple[bool | None, ...]) -> None:
        """Say on each robot's label whether its person speaks (None: say nothing)."""
        for i, label in enumerate(self.labels):
            text = self.label_text(i, speaking[i] if i < len(speaking) else None)
            if text != self._label_text[i]:
                label.text = text
                self._label_text[i] = text

    def pose(self, q: np.ndarray) -> None:
        """Put the robots' joints at q (all seats) and move the moving bodies' frames."""
        self._pose(self.scene, self.data, q)
        for b in self.moving:
            frame = self.frames[b]
            frame.position = self.data.xpos[b]
            frame.wxyz = self.data.xquat[b]

    def set_visible(self, index: int | None, visible: bool) -> None:
        """Show or hide seat `index` (None: every seat) with its label; the table stays."""
        for b, frame in self.frames.items():
            seat = self.body_seat[b]
            if seat >= 0 and (index is None or seat == index):
                frame.visible = visible
        for i, label in enumerate(self.labels):
            if index is None or i == index:
                label.visible = visible


class Stage:
    """Builds the scene nodes into a viser `SceneApi` and poses them at any time."""

    def __init__(self, scene_api, view: ViewInput):
        from sim.tracks import match_tracks

        self.api = scene_api
        self.view = view
        matched = match_tracks(view.trajectory, list(view.robots))
        m = view.motion
        names = tuple(m.names[i] if m is not None and i < m.n_people else None
                      for i in range(len(matched)))
        self.robot_nodes = RobotNodes(scene_api, [mt.robot for mt in matched], names)
        self.scene, self.data = self.robot_nodes.scene, self.robot_nodes.data
        self.command = np.concatenate([mt.positions for mt in matched], axis=1)
        self.times = view.trajectory.times - view.trajectory.times[0]
        self.robots = [mt.robot for mt in matched]
        self._build_people()
        self.last: Moment | None = None

    # --- people -----------------------------------------------------------------------------
    def _build_people(self) -> None:
        self.people = []
        m = self.view.motion
        if m is None:
            return
        from sim import skeleton

        pos, rot = skeleton.world_joints(m)
        self.joints = (pos + PEOPLE_OFFSET).astype(np.float32)
        self.heads = (pos[:, :, skeleton.HEAD] + rot[:, :, skeleton.HEAD] @ skeleton.HEAD_CENTRE
                      + PEOPLE_OFFSET).astype(np.float32)
        self.speaking = np.asarray(m.speaking, dtype=bool)
        self.bones = _bone_segments()
        bp, bc, hp, hc = self.bones
        for p in range(m.n_people):
            rgb = _rgb8(skeleton.person_rgb(p, m.n_people, bool(self.speaking[p, 0])))
            j = self.joints[p, 0]
            nodes = {
                "body": self.api.add_line_segments(
                    f"/people/person{p}/bones", np.stack([j[bp], j[bc]], axis=1), rgb,
                    thickness=0.036),
                "hands": self.api.add_line_segments(
                    f"/people/person{p}/fingers", np.stack([j[hp], j[hc]], axis=1), rgb,
                    thickness=0.01),
                "head": self.api.add_icosphere(
                    f"/people/person{p}/head", radius=skeleton.HEAD_RADIUS, color=rgb,
                    subdivisions=2, position=self.heads[p, 0], cast_shadow=False,
                    receive_shadow=False),
                "label": self.api.add_label(
                    f"/labels/person{p}", self._person_text(p, bool(self.speaking[p, 0])),
                    position=self.heads[p, 0] + np.array([0, 0, 0.2], np.float32)),
            }
            self.people.append(nodes)
        self._drawn_speaking = tuple(bool(s) for s in self.speaking[:, 0])

    def _person_text(self, p: int, speaking: bool) -> str:
        name = self.view.motion.names[p]
        robot = self.robots[p].name if p < len(self.robots) else None
        return f"{name}{f' ({robot})' if robot else ''} · {'speaking' if speaking else 'listening'}"

    # --- posing -----------------------------------------------------------------------------
    def frame_at(self, t: float) -> int | None:
        m = self.view.motion
        if m is None:
            return None
        return int(np.clip(np.rint(t * m.fps), 0, m.n_frames - 1))

    def robot_positions(self, t: float) -> np.ndarray:
        """Every seat's joint positions at time t (robot.toml order, seat by seat)."""
        from sim.tracks import interpolate

        return interpolate(self.times, self.command, np.array([float(t)]))[0]

    def show(self, t: float) -> Moment:
        """Pose robots and people at time t (s from the start); returns what is shown."""
        self.pose_robots(self.robot_positions(t))
        f = self.frame_at(t)
        speaking: tuple[bool, ...] = ()
        if f is not None:
            speaking = tuple(bool(s) for s in self.speaking[:, f])
            self._pose_people(f, speaking)
        self.last = Moment(float(t), f, speaking)
        return self.last

    def pose_robots(self, q: np.ndarray) -> None:
        self.robot_nodes.pose(q)

    def _pose_people(self, f: int, speaking: tuple[bool, ...]) -> None:
        from sim import skeleton

        bp, bc, hp, hc = self.bones
        recolour = speaking != self._drawn_speaking
        n = len(self.people)
        for p, nodes in enumerate(self.people):
            j = self.joints[p, f]
            nodes["body"].points = np.stack([j[bp], j[bc]], axis=1)
            nodes["hands"].points = np.stack([j[hp], j[hc]], axis=1)
            nodes["head"].position = self.heads[p, f]
            nodes["label"].position = self.heads[p, f] + np.array([0, 0, 0.2], np.float32)
            if recolour and speaking[p] != self._drawn_speaking[p]:
                rgb = _rgb8(skeleton.person_rgb(p, n, speaking[p]))
                nodes["body"].colors = np.array(rgb, np.uint8)
                nodes["hands"].colors = np.array(rgb, np.uint8)
                nodes["head"].color = rgb
                nodes["label"].text = self._person_text(p, speaking[p])
        self._drawn_speaking = speaking

    def set_visible(self, kind: str, index: int | None, visible: bool) -> None:
        """Show or hide robot `index` ("robot") or person `index` ("person"), with its
        label; index None: all of that kind. The table stays."""
        if kind == "robot":
            self.robot_nodes.set_visible(index, visible)
        elif kind == "person":
            for p, nodes in enumerate(self.people):
                if index is None or p == index:
                    for node in nodes.values():
                        node.visible = visible
        else:
            raise ValueError(f"kind must be 'robot' or 'person', got {kind!r}")
