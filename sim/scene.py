"""MuJoCo scenes built from robot descriptions with `mujoco.MjSpec`.

The MJCF of a robot holds only shape and mass. Everything that describes the servos comes
from robot.toml and is added here (docs/simulation.md has the numbers):

- joint limits (`range`, `limited`),
- joint damping = stall_torque / no_load_speed (a DC motor's back-EMF: under a
  stall-torque-limited drive the terminal speed is about the no-load speed),
- the reflected rotor inertia as joint armature,
- one position actuator per joint, named like the joint: kp = position_gain,
  forcerange = ±stall_torque, ctrlrange = the joint's limits.

Joints robot.toml lists in `unused_joints` are removed (their bodies stay where the MJCF puts
them; a free joint's body is welded where it is); `passive_joints` keep what the MJCF gives
them and get no actuator. The MJCF's equality constraints (closed chains) stay in the scene;
the passive joints of a closed chain are solved so that it is closed in the rest pose
(`sim.assemble`), where every simulation and every video starts. Contacts between a body and its parent are never simulated or
checked: MuJoCo filters them itself except where the parent is welded to the world (the base
on the table), so those pairs are excluded here (`exclude_parent_contacts`).

`build_scene` stands one or two robots on a table facing each other: seat 0 at
x = -spacing/2 facing +x, seat 1 at x = +spacing/2 turned 180° about z, facing -x. Names
inside the scene carry a per-seat prefix (`s0/`, `s1/`), so two copies of one robot work.
The spacing, the table and the cameras follow the robots' sizes (`sim.reach`,
`spacing_for`): the shipped pair stands 0.26 m apart, larger robots farther.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dyadbot.errors import RobotDescriptionError
from dyadbot.mujoco_env import import_mujoco
from dyadbot.robot import RobotDescription
from dyadbot.robot_joints import literal
from dyadbot.robot_mjcf import check_mjcf, mjcf_joints, mjcf_spec, remove_joints
from sim.assemble import ChainAssembler
from sim.configurations import robot_configurations
from sim.mesh_detail import lighten_meshes
from sim.reach import RobotSize, measure

mujoco = import_mujoco()

TIMESTEP = 0.002  # s, physics step
TABLE_HEIGHT = 0.75  # m, height of the table top above the floor
TABLE_SIZE = (0.80, 0.60, 0.03)  # m, smallest length (x), depth (y), thickness of the top
TABLE_MARGIN = 0.05  # m, table top kept free around each robot's rest footprint
DEFAULT_SPACING = 0.26  # m, base to base: the least spacing, what the shipped pair gets
CLEARANCE = 0.03  # m, kept free between the two robots' rest footprints
CAMERA = "dyad"  # the fixed camera that frames both robots from the side-front
FRONT_CAMERAS = ("front0", "front1")  # each seat's robot seen from the front, from its partner
SIDE_FRAME = (0.36, 0.36)  # m, half-width and height CAMERA frames at its base placement
FRONT_SIDE = 0.3  # the front camera stands this share of the spacing beside the partner's head
FRONT_MARGIN = 1.25  # the front camera frames the robot's height times this
FRONT_MAX_FOVY = 80.0  # degrees; wider looks distorted
MIN_ASPECT = 1.2  # the side camera frames both robots down to this width/height
FLOOR_GRID = 0.25  # m, the floor is drawn as squares this big (0.05 drew 14,400 per image)
SLICES = (16, 10)  # slices and stacks of drawn spheres and capsules (MuJoCo's default 28, 16)
MAX_SEATS = 2
CLOSED_TOLERANCE = 1e-6  # m: the rest pose's closed chains must close this well


@dataclass(frozen=True, eq=False)
class Seat:
    """Where one robot sits in a compiled scene; index arrays follow robot.toml joint order."""

    index: int
    robot: RobotDescription
    prefix: str
    joint_names: tuple[str, ...]  # robot.toml order, without the prefix
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    geom_ids: np.ndarray  # every geom of this robot (collision and visual)
    lower: np.ndarray
    upper: np.ndarray
    rest: np.ndarray
    stall_torque: float


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene: the model plus the addresses of each seat's joints and geoms."""

    model: mujoco.MjModel
    seats: tuple[Seat, ...]
    table_geom_ids: np.ndarray
    geom_seat: np.ndarray  # per geom: seat index, -1 table, -2 anything else
    spacing: float
    sizes: tuple[RobotSize, ...] = ()  # per seat: footprint, reach and height (`sim.reach`)
    table_size: tuple[float, float, float] = TABLE_SIZE
    table_height: float = TABLE_HEIGHT
    camera: str = CAMERA
    front_cameras: tuple[str, ...] = ()  # per seat, the camera that films it from the front
    # per camera: the narrowest width/height its fovy keeps everything in view (renderers
    # widen the fovy for narrower images)
    frame_aspect: dict[str, float] = field(default_factory=dict)
    passive_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # all seats
    eq_seat: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # per equality
    rest_state: np.ndarray | None = None  # qpos at rest with the closed chains closed

    @property
    def assembler(self) -> ChainAssembler:
        """Closes the scene's chains by moving its passive joints (`sim.assemble`)."""
        if "_assembler" not in self.__dict__:
            self.__dict__["_assembler"] = ChainAssembler(self.model, self.passive_dofs)
        return self.__dict__["_assembler"]

    @property
    def qpos_adr(self) -> np.ndarray:
        """qpos addresses of every seat's joints, seat by seat, in robot.toml order."""
        return np.concatenate([s.qpos_adr for s in self.seats])

    @property
    def dof_adr(self) -> np.ndarray:
        return np.concatenate([s.dof_adr for s in self.seats])

    @property
    def actuator_ids(self) -> np.ndarray:
        return np.concatenate([s.actuator_ids for s in self.seats])

    def rest_qpos(self) -> np.ndarray:
        """A full qpos vector with every robot in its rest pose (closed chains closed)."""
        if self.rest_state is not None:
            return self.rest_state.copy()
        q = self.model.qpos0.copy()
        for s in self.seats:
            q[s.qpos_adr] = s.rest
        return q

    def geom_name(self, g: int) -> str:
        """A geom's name, or `<body>:geom<k>` when the MJCF leaves it unnamed."""
        name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, int(g))
        if name:
            return name
        body = int(self.model.geom_bodyid[g])
        first = int(self.model.body_geomadr[body])
        bname = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, body) or "world"
        return f"{bname}:geom{int(g) - first}"


def pose_robots(scene: Scene, data: mujoco.MjData, q: np.ndarray) -> None:
    """Put every seat's joints at `q` (robot.toml order, seat by seat) and compute the pose
    of every body (`mj_forward`). Closed chains are closed by solving their passive joints
    from `data`'s current pose (`sim.assemble`), so consecutive calls follow the mechanism.
    The video and the web viewer pose the robots with it."""
    if scene.assembler.active:
        scene.assembler.move(data, scene.qpos_adr, q)
    else:
        data.qpos[scene.qpos_adr] = q
    mujoco.mj_forward(scene.model, data)


def robot_spec(robot: RobotDescription) -> mujoco.MjSpec:
    """The robot's MJCF as an `MjSpec`, with limits, damping, armature and actuators added.

    The MJCF was parsed and checked when the robot loaded (`dyadbot.robot_mjcf`); this is a
    fresh copy of that parse."""
    check_mjcf(robot.mjcf, robot.mjcf_folder, robot.joint_names,
               tuple(literal(n) for n in robot.unused_joints),
               tuple(literal(n) for n in robot.passive_joints), robot.remove_mjcf_actuators)
    spec = mjcf_spec(robot.mjcf, robot.remove_mjcf_actuators)
    remove_joints(spec, robot.unused_joints)
    exclude_parent_contacts(spec)
    _set_passive_dynamics(spec, robot)
    servo = robot.servo
    to_spec_angle = np.degrees if spec.compiler.degree else (lambda a: a)
    damping = servo.stall_torque / servo.no_load_speed
    on = mujoco.mjtLimited.mjLIMITED_TRUE
    for j in robot.joints:
        jt = spec.joint(j.name)
        jt.range = [float(to_spec_angle(j.lower)), float(to_spec_angle(j.upper))]
        jt.limited = on
        jt.damping = [damping, 0.0, 0.0]  # linear term only (MuJoCo ≥ 3.5 takes a polynomial)
        jt.armature = servo.armature
        if servo.frictionloss is not None:
            jt.frictionloss = servo.frictionloss
        act = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=servo.position_gain)
        act.ctrlrange, act.ctrllimited = [j.lower, j.upper], on
        act.forcerange, act.forcelimited = [-servo.stall_torque, servo.stall_torque], on
    return spec


def _set_passive_dynamics(spec: mujoco.MjSpec, robot: RobotDescription) -> None:
    """robot.toml's `[passive]` values, where given, replace the MJCF's on passive joints."""
    p = robot.passive
    if p.damping is None and p.frictionloss is None and p.armature is None:
        return
    wanted = set(robot.passive_joints)
    for label, joint in mjcf_joints(spec):
        if label.label not in wanted:
            continue
        if p.damping is not None:
            joint.damping = [p.damping, 0.0, 0.0]
        if p.frictionloss is not None:
            joint.frictionloss = p.frictionloss
        if p.armature is not None:
            joint.armature = p.armature


def exclude_parent_contacts(spec: mujoco.MjSpec) -> None:
    """Exclude contacts between each body welded to the world (the base, and bodies fixed to
    it) and its children that move, as MuJoCo already does for every other parent and child.

    Pairs the MJCF already excludes are left alone; unnamed bodies involved get a name
    (`~body<k>`), since an exclusion names its bodies."""
    have = {frozenset((e.bodyname1, e.bodyname2)) for e in spec.excludes}
    stack = [b for b in spec.worldbody.bodies if not b.joints]
    count = 0
    while stack:
        body = stack.pop()
        for child in body.bodies:
            if not child.joints:
                stack.append(child)  # welded as well
                continue
            for b in (body, child):
                if not b.name:
                    count += 1
                    b.name = f"~body{count}"
            if frozenset((body.name, child.name)) not in have:
                spec.add_exclude(bodyname1=body.name, bodyname2=child.name)
                have.add(frozenset((body.name, child.name)))


def build_scene(robots: list[RobotDescription], spacing: float | None = None,
                max_mesh_faces: int | None = None) -> Scene:
    """Stand one or two robots on a table facing each other and compile the scene.

    `spacing` (m, base to base) overrides the spacing their sizes need (`spacing_for`).
    `max_mesh_faces` lightens visual-only meshes to that many faces each, for video
    (`sim.mesh_detail`; the check never passes it)."""
    robots = list(robots)
    if not 1 <= len(robots) <= MAX_SEATS:
        raise RobotDescriptionError(f"a scene holds 1 or 2 robots, got {len(robots)}")
    sizes = tuple(robot_size(r) for r in robots)
    spacing = spacing_for(sizes) if spacing is None else _checked_spacing(spacing)
    table = table_size(sizes, spacing)
    spec = mujoco.MjSpec()
    spec.modelname = "dyad"
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.numslices, spec.visual.quality.numstacks = SLICES
    _add_environment(spec, table)
    aspects = _add_cameras(spec, sizes, spacing)
    for i, (robot, x) in enumerate(zip(robots, seat_x(len(robots), spacing), strict=True)):
        yaw = 0.0 if i == 0 else np.pi
        frame = spec.worldbody.add_frame(pos=[x, 0.0, TABLE_HEIGHT], quat=_yaw_quat(yaw))
        child = robot_spec(robot)
        if max_mesh_faces is not None:
            lighten_meshes(child, max_mesh_faces, key=(robot, robot.mjcf.stat().st_mtime_ns))
        root_name = child.worldbody.first_body().name
        spec.attach(child, prefix=f"s{i}/", frame=frame)
        spec.add_exclude(bodyname1=f"s{i}/{root_name}", bodyname2="table")
    model = spec.compile()
    scene = _index(model, robots, spacing, sizes, table, aspects)
    return _close_rest(scene)


def _close_rest(scene: Scene) -> Scene:
    """The scene with its closed chains closed in the rest pose (unchanged without any)."""
    if not scene.assembler.active:
        return scene
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.model.qpos0
    residual = scene.assembler.move(data, scene.qpos_adr, np.concatenate([s.rest for s in scene.seats]))
    if residual > CLOSED_TOLERANCE:
        names = ", ".join(s.robot.name for s in scene.seats)
        raise RobotDescriptionError(
            f"{names}: the MJCF's closed chains (equality constraints) do not close in the rest pose "
            f"(residual {residual:.2g}); check the rest angles and the MJCF's constraints")
    object.__setattr__(scene, "rest_state", data.qpos.copy())
    return scene


# --- sizes and layout ---------------------------------------------------------------------

_sizes: dict[tuple, RobotSize] = {}


def robot_size(robot: RobotDescription) -> RobotSize:
    """The room `robot` takes on the table (`sim.reach`), measured on its spec compiled alone
    (kept for the process: a check and its video measure a robot once)."""
    st = robot.mjcf.stat()
    key = (robot, st.st_mtime_ns, st.st_size)
    if key not in _sizes:
        model = robot_spec(robot).compile()
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names]
        servo_dofs = set(model.jnt_dofadr[jid].tolist())
        passive = np.array([d for d in range(model.nv) if d not in servo_dofs], dtype=np.int64)
        assembler = ChainAssembler(model, passive)
        poses = robot_configurations(robot, closed=assembler.active)
        _sizes[key] = measure(model, model.jnt_qposadr[jid], poses, assembler)
    return _sizes[key]


def spacing_for(sizes: tuple[RobotSize, ...]) -> float:
    """The base-to-base spacing two robots of these sizes need, never below DEFAULT_SPACING.

    Their rest footprints stay CLEARANCE apart, and neither robot reaches past its partner's
    base axis (arms may still meet the partner: the check reports any contact). One robot is
    spaced as if it faced a copy of itself. Rounded up to the millimetre."""
    a, b = sizes[0], sizes[-1]
    need = max(a.rest_radius + b.rest_radius + CLEARANCE, a.reach, b.reach)
    return max(DEFAULT_SPACING, float(np.ceil(round(need * 1000, 6)) / 1000))


def _checked_spacing(spacing: float) -> float:
    try:
        value = float(spacing)
    except (TypeError, ValueError):
        raise RobotDescriptionError(f"robot spacing must be a number of metres, got {spacing!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise RobotDescriptionError(f"robot spacing must be a finite number of metres > 0, got {spacing}")
    return value


def seat_x(n_seats: int, spacing: float) -> tuple[float, ...]:
    """x of each seat's base: one robot at the centre, two at ∓spacing/2."""
    return (0.0,) if n_seats == 1 else (-spacing / 2, spacing / 2)


def table_size(sizes: tuple[RobotSize, ...], spacing: float) -> tuple[float, float, float]:
    """The table top: TABLE_SIZE, grown so every rest footprint stands TABLE_MARGIN inside it."""
    foot = max(s.rest_radius for s in sizes) + TABLE_MARGIN
    half_x = max(abs(x) for x in seat_x(len(sizes), spacing)) + foot
    return (max(TABLE_SIZE[0], 2 * half_x), max(TABLE_SIZE[1], 2 * foot), TABLE_SIZE[2])


# --- environment --------------------------------------------------------------------------

def _add_environment(spec: mujoco.MjSpec, table_dims: tuple[float, float, float]) -> None:
    """Floor, walls, table and lights.

    No shadows, reflections or skybox: with software OpenGL (OSMesa) they would cost
    3-5x the render time of the scene itself. The coarse floor grid and tessellation
    (FLOOR_GRID, SLICES) pay for the extra cameras of the front and both views.
    """
    spec.add_texture(name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.32, 0.33, 0.36], rgb2=[0.26, 0.27, 0.30], width=256, height=256)
    floor_mat = spec.add_material(name="floor", texrepeat=[6, 6])
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    spec.add_material(name="table", rgba=[0.62, 0.45, 0.30, 1.0])
    spec.add_material(name="wall", rgba=[0.58, 0.63, 0.70, 1.0])
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]

    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, FLOOR_GRID],
                   material="floor", contype=0, conaffinity=0)
    world.add_geom(name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[3, 0.02, 1.5],
                   pos=[0, 1.6, 1.5], material="wall", contype=0, conaffinity=0)
    for k, x in enumerate((-3.0, 3.0)):  # behind the robots in the front views
        world.add_geom(name=f"end_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 3, 1.5],
                       pos=[x, 0, 1.5], material="wall", contype=0, conaffinity=0)
    L, D, T = table_dims
    table = world.add_body(name="table", pos=[0, 0, TABLE_HEIGHT])
    table.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[L / 2, D / 2, T / 2],
                   pos=[0, 0, -T / 2], material="table")
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        table.add_geom(name=f"table_leg{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[0.025, 0.025, (TABLE_HEIGHT - T) / 2],
                       pos=[sx * (L / 2 - 0.05), sy * (D / 2 - 0.05), -T - (TABLE_HEIGHT - T) / 2],
                       material="table", contype=0, conaffinity=0)
    world.add_light(name="key", pos=[-0.6, -0.8, TABLE_HEIGHT + 1.4], dir=[0.4, 0.55, -0.75],
                    diffuse=[0.75, 0.75, 0.72], castshadow=False)
    world.add_light(name="fill", pos=[0.8, 0.6, TABLE_HEIGHT + 1.0], dir=[-0.5, -0.4, -0.75],
                    diffuse=[0.30, 0.32, 0.36], castshadow=False)


# --- cameras ------------------------------------------------------------------------------

_SIDE_POS = np.array([0.0, -0.62, 0.38])  # CAMERA's base placement, from the table's centre
_SIDE_TARGET = np.array([0.0, 0.0, 0.13])
_SIDE_FOVY = 45.0


def _add_cameras(spec: mujoco.MjSpec, sizes: tuple[RobotSize, ...], spacing: float) -> dict[str, float]:
    """The side camera CAMERA, then one front camera per seat (FRONT_CAMERAS); returns each
    camera's frame aspect (`Scene.frame_aspect`)."""
    views = [(CAMERA, *side_camera(sizes, spacing), MIN_ASPECT)]
    views += [(FRONT_CAMERAS[i], *cam) for i, cam in enumerate(front_cameras(sizes, spacing))]
    for name, pos, target, fovy, _ in views:
        spec.worldbody.add_camera(name=name, pos=pos.tolist(),
                                  quat=look_at_quat(pos, target).tolist(), fovy=fovy)
    return {name: aspect for name, *_, aspect in views}


def side_camera(sizes: tuple[RobotSize, ...], spacing: float) -> tuple[np.ndarray, np.ndarray, float]:
    """CAMERA's position, target and fovy: its base placement while the robots fit SIDE_FRAME
    (the shipped pair does), moved back and up in proportion for larger scenes."""
    half_width = max(abs(x) for x in seat_x(len(sizes), spacing)) + max(s.reach for s in sizes)
    height = max(s.height for s in sizes)
    scale = max(1.0, half_width / SIDE_FRAME[0], height / SIDE_FRAME[1])
    origin = np.array([0.0, 0.0, TABLE_HEIGHT])
    return origin + scale * _SIDE_POS, origin + scale * _SIDE_TARGET, _SIDE_FOVY


def front_cameras(sizes: tuple[RobotSize, ...],
                  spacing: float) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """Per seat, a camera where its partner's head is, looking at the robot:
    (position, target, fovy, frame aspect).

    It stands on the partner's base line at the height of the partner's top (a little above
    its eyes; the robot's own top if that is higher, so a face is never filmed from below),
    FRONT_SIDE × spacing to the side camera's side (-y), so head pitch shows as well as yaw
    and roll; renderers leave the partner out of this view (`sim.render`). Seen from there it
    frames the robot from the table to its top (`_frame_axis`), and a width halfway
    between its rest footprint and its full reach (an arm stretched straight out sideways may
    leave the frame), with FRONT_MARGIN. A robot alone is filmed from where a copy of itself
    would face it."""
    cams = []
    for i, (size, x) in enumerate(zip(sizes, seat_x(len(sizes), spacing), strict=True)):
        partner = sizes[1 - i] if len(sizes) == 2 else size
        facing = 1.0 if i == 0 else -1.0
        eye = max(partner.height, size.height)
        pos = np.array([x + facing * spacing, -FRONT_SIDE * spacing, TABLE_HEIGHT + eye])
        target, fovy = _frame_axis(pos, np.array([x, 0.0, TABLE_HEIGHT]), size)
        cams.append((pos, target, fovy, (size.rest_radius + size.reach) / size.height))
    return cams


def _frame_axis(pos: np.ndarray, base: np.ndarray, size: RobotSize) -> tuple[np.ndarray, float]:
    """Target and fovy (degrees) for a camera at `pos` to see a robot standing on `base`
    whole, centred, with FRONT_MARGIN: its height, half its rest footprint in front of its
    base axis (its nearest parts look largest), at most FRONT_MAX_FOVY."""
    ahead = np.hypot(*(base - pos)[:2])
    near = max(ahead - size.rest_radius / 2, ahead / 2)
    low, high = (np.arctan2(base[2] + z - pos[2], near) for z in (0.0, size.height))
    middle = (low + high) / 2
    target = np.array([base[0], base[1], pos[2] + ahead * np.tan(middle)])
    return target, float(min(np.degrees(FRONT_MARGIN * (high - low)), FRONT_MAX_FOVY))


def look_at_quat(pos: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion of a MuJoCo camera at `pos` looking at `target` (camera looks along -z)."""
    f = np.asarray(target, float) - np.asarray(pos, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    mat = np.column_stack([x, y, -f]).reshape(-1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat)
    return quat


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


# --- indexing -----------------------------------------------------------------------------

def _index(model: mujoco.MjModel, robots: list[RobotDescription], spacing: float,
           sizes: tuple[RobotSize, ...], table: tuple[float, float, float],
           frame_aspect: dict[str, float]) -> Scene:
    seats = []
    geom_seat = np.full(model.ngeom, -2, dtype=np.int64)
    root_of_geom = model.body_rootid[model.geom_bodyid]
    for i, robot in enumerate(robots):
        prefix = f"s{i}/"
        jid = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + n)
                        for n in robot.joint_names])
        aid = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, prefix + n)
                        for n in robot.joint_names])
        root = model.body_rootid[model.jnt_bodyid[jid[0]]]
        geoms = np.flatnonzero(root_of_geom == root)
        geom_seat[geoms] = i
        seats.append(Seat(
            index=i, robot=robot, prefix=prefix, joint_names=robot.joint_names, joint_ids=jid,
            qpos_adr=model.jnt_qposadr[jid].copy(), dof_adr=model.jnt_dofadr[jid].copy(),
            actuator_ids=aid, geom_ids=geoms,
            lower=np.array([j.lower for j in robot.joints]),
            upper=np.array([j.upper for j in robot.joints]),
            rest=np.array([j.rest for j in robot.joints]),
            stall_torque=robot.servo.stall_torque,
        ))
    table_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "table")
    table_geoms = np.flatnonzero(model.geom_bodyid == table_body)
    geom_seat[table_geoms] = -1
    servo_dofs = set(np.concatenate([s.dof_adr for s in seats]).tolist())
    passive = np.array([d for d in range(model.nv) if d not in servo_dofs], dtype=np.int64)
    return Scene(model=model, seats=tuple(seats), table_geom_ids=table_geoms,
                 geom_seat=geom_seat, spacing=float(spacing), sizes=sizes, table_size=table,
                 front_cameras=FRONT_CAMERAS[:len(robots)], frame_aspect=frame_aspect,
                 passive_dofs=passive, eq_seat=_equality_seats(model, seats))


def _equality_seats(model: mujoco.MjModel, seats: list[Seat]) -> np.ndarray:
    """Per equality constraint, the seat whose robot it belongs to (-1 for none)."""
    roots = {int(model.body_rootid[model.jnt_bodyid[s.joint_ids[0]]]): s.index for s in seats}
    out = np.full(model.neq, -1, dtype=np.int64)
    for e in range(model.neq):
        kind, obj = int(model.eq_objtype[e]), int(model.eq_obj1id[e])
        if kind == mujoco.mjtObj.mjOBJ_SITE:
            body = int(model.site_bodyid[obj])
        elif kind == mujoco.mjtObj.mjOBJ_JOINT:
            body = int(model.jnt_bodyid[obj])
        elif kind == mujoco.mjtObj.mjOBJ_BODY:
            body = obj
        else:  # tendons, flexes: not part of a robot's closed chains here
            continue
        out[e] = roots.get(int(model.body_rootid[body]), -1)
    return out

