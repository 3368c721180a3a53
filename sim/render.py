"""Offscreen MP4 of the robots acting out a trajectory, optionally beside the people.

Kinematic playback: per video frame the robots' qpos is set from the trajectory (linear
interpolation at the video frame's time; or from the simulated qpos with `simulated=True`),
closed chains are closed by solving their passive joints from the previous frame's
(`sim.assemble`), and `mj_forward` poses the scene, which the scene's fixed cameras film: `view="side"` is the
side camera `sim.scene.CAMERA`, `"front"` each robot from the front (`FRONT_CAMERAS`, side by
side, seat 0 left), `"both"` (the default) the side view beside the two fronts. With a
`DyadMotion`, the frame is split: people as stick figures on the left (capsules added to
the renderer's scene of a second, nearly empty model), robots on the right.

MuJoCo chooses its OpenGL backend when first imported, so this module sets
`MUJOCO_GL=osmesa` (software rendering, works headless) unless it is set already; set
`MUJOCO_GL=egl` before starting Python to render on a GPU.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import contextlib  # noqa: E402
from pathlib import Path  # noqa: E402

import imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from dyadbot import smplx_layout as L  # noqa: E402
from dyadbot.atomic import atomic_output  # noqa: E402
from dyadbot.errors import InputError  # noqa: E402
from dyadbot.motion import DyadMotion  # noqa: E402
from dyadbot.robot import RobotDescription  # noqa: E402
from dyadbot.trajectory import Trajectory  # noqa: E402
from sim import skeleton  # noqa: E402
from sim.scene import (  # noqa: E402
    CAMERA,
    FLOOR_GRID,
    MIN_ASPECT,
    Scene,
    build_scene,
    look_at_quat,
    pose_robots,
)
from sim.simulate import simulate  # noqa: E402
from sim.tracks import interpolate, match_tracks  # noqa: E402

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov")
VIDEO_MESH_FACES = 3000  # faces per visual-only mesh in video scenes (`sim.mesh_detail`)
PEOPLE_CAMERA = "people"
VIEWS = ("side", "front", "both")  # what the robot panel shows (`view_layout`)
DEFAULT_VIEW = "both"


def render_video(traj: Trajectory, out_path: str | os.PathLike,
                 robots: list[RobotDescription] | None = None,
                 motion: DyadMotion | None = None, fps: float = 30, size: tuple[int, int] = (640, 360),
                 progress: bool = True, simulated: bool = False,
                 spacing: float | None = None,
                 audio: str | os.PathLike | None = None, view: str = DEFAULT_VIEW) -> Path:
    """Write an MP4 of `traj` (and the people of `motion`) to `out_path`, atomically.

    `size` is the whole frame (width, height), even numbers; with `motion`, people take
    the left half and robots the right. `view` (one of VIEWS) picks the robots' cameras.
    `spacing` overrides the base-to-base distance the robots' sizes need
    (`sim.scene.spacing_for`). `audio` (a sound file, e.g. the conversation the motion was
    generated from) becomes the video's sound track, cut to the video's length.
    Returns the output path.
    """
    out = Path(out_path)
    width, height = _check_size(size)
    _check_view(view)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(f"{out}: video must end in {', '.join(VIDEO_SUFFIXES)}")
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise InputError(f"video fps must be between 1 and 240, got {fps}")
    if audio is not None and not Path(audio).is_file():
        raise InputError(f"{audio}: sound track not found")
    matched = match_tracks(traj, robots)
    scene = build_scene([mt.robot for mt in matched], spacing=spacing, max_mesh_faces=VIDEO_MESH_FACES)
    command = np.concatenate([mt.positions for mt in matched], axis=1)
    times = traj.times - traj.times[0]
    if simulated:
        command = simulate(scene, command, traj.times).qpos
    n_frames = max(1, int(round(traj.duration * fps)))
    t_video = np.arange(n_frames) / fps
    qpos = interpolate(times, command, t_video)

    robot_w = width if motion is None else _even(width // 2)
    with contextlib.ExitStack() as stack:
        robots_panel = stack.enter_context(contextlib.closing(_RobotPanel(scene, robot_w, height, view)))
        people = None if motion is None else stack.enter_context(
            contextlib.closing(_PeoplePanel(motion, t_video, width - robot_w, height)))
        bar = stack.enter_context(tqdm(total=n_frames, unit="frame", desc="render", delay=0.5,
                                       disable=not (progress and sys.stderr.isatty())))
        tmp = stack.enter_context(atomic_output(out))
        sound = {} if audio is None else {"audio_path": str(audio), "audio_codec": "aac"}
        writer = stack.enter_context(contextlib.closing(imageio.get_writer(
            str(tmp), format="FFMPEG", mode="I", fps=fps, codec="libx264",
            pixelformat="yuv420p", macro_block_size=2, quality=7,
            output_params=["-preset", "veryfast", "-shortest"], ffmpeg_log_level="error",
            **sound)))
        for k in range(n_frames):
            frame = robots_panel.render(qpos[k])
            if people is not None:
                frame = np.concatenate([people.render(k), frame], axis=1)
            writer.append_data(frame)
            bar.update()
    return out


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise InputError(f"video size must be (width, height), got {size!r}") from None
    if w < 32 or h < 32 or w > 1920 or h > 1080 or w % 2 or h % 2:
        raise InputError(f"video size {w}x{h} must be even numbers from 32x32 up to 1920x1080")
    return w, h


def _check_view(view: str) -> None:
    if view not in VIEWS:
        raise InputError(f"video view must be one of {', '.join(VIEWS)}, got {view!r}")


def _even(n: int) -> int:
    return n - n % 2


def fovy_for(fovy: float, aspect: float, frame_aspect: float = MIN_ASPECT) -> float:
    """Widen a camera's vertical field of view for images narrower than what it frames
    (`frame_aspect`, width/height), so everything it frames stays in view (the video's cameras
    and the web viewer's presets)."""
    if aspect >= frame_aspect:
        return fovy
    half = np.arctan(np.tan(np.radians(fovy) / 2) * frame_aspect / aspect)
    return float(min(np.degrees(2 * half), 100.0))


def _make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A renderer of exactly width × height: its offscreen buffer is made that size, not the
    model's 1920×1080 (a multisampled buffer that size costs ~0.1 s to start and tens of MB
    per renderer, and a view has up to three)."""
    full = model.vis.global_
    keep = (full.offwidth, full.offheight)
    full.offwidth, full.offheight = width, height
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:
        raise InputError(
            f"cannot open an offscreen OpenGL context ({' '.join(str(e).split())}); install "
            "libosmesa6 (Debian/Ubuntu) and set MUJOCO_GL=osmesa, or MUJOCO_GL=egl on a GPU, "
            "before starting Python"
        ) from None
    finally:
        full.offwidth, full.offheight = keep


Box = tuple[str, int, int, int, int]  # camera, x, y, width, height in the panel's pixels


def view_layout(scene: Scene, view: str, width: int, height: int) -> list[Box]:
    """Where each camera of `view` goes in a width × height panel.

    "side": CAMERA fills the panel; "front": the seats' front cameras side by side, seat 0
    on the left (as in the side view); "both": the side view in one half, the fronts in the
    other, halved along the panel's longer side (a wide panel: side view left, fronts stacked
    on the right; a tall one: side view on top, fronts side by side below)."""
    fronts = scene.front_cameras
    if view == "side":
        return [(CAMERA, 0, 0, width, height)]
    if view == "front":
        return _split(fronts, 0, 0, width, height, across=True)
    if width >= height:
        half = width // 2
        return [(CAMERA, 0, 0, half, height)] + _split(fronts, half, 0, width - half, height, across=False)
    half = height // 2
    return [(CAMERA, 0, 0, width, half)] + _split(fronts, 0, half, width, height - half, across=True)


def _split(cameras: tuple[str, ...], x: int, y: int, width: int, height: int, across: bool) -> list[Box]:
    """Cameras side by side (`across`) or stacked in one box, sharing it as evenly as pixels allow."""
    n = len(cameras)
    start, length = (x, width) if across else (y, height)
    edges = [start + round(k * length / n) for k in range(n + 1)]
    if across:
        return [(cam, a, y, b - a, height) for cam, a, b in zip(cameras, edges[:-1], edges[1:], strict=True)]
    return [(cam, x, a, width, b - a) for cam, a, b in zip(cameras, edges[:-1], edges[1:], strict=True)]


def _partner_geoms(scene: Scene, seat: int) -> np.ndarray:
    """The geoms a seat's front view leaves out: its partner's, whose head the camera is in."""
    others = [s.geom_ids for s in scene.seats if s.index != seat]
    return np.concatenate(others) if others else np.zeros(0, np.int64)


class _RobotPanel:
    """Poses the robot scene from qpos and films it with the cameras of one view."""

    def __init__(self, scene: Scene, width: int, height: int, view: str = DEFAULT_VIEW):
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = scene.rest_qpos()
        self.frame = np.zeros((height, width, 3), np.uint8)
        self.fovy = self.model.cam_fovy.copy()  # widened below for the view, restored on close
        self.views = []  # (camera, rows, columns, renderer)
        self.hidden = {cam: _partner_geoms(scene, i) for i, cam in enumerate(scene.front_cameras)}
        try:
            for cam, x, y, w, h in view_layout(scene, view, width, height):
                cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
                self.model.cam_fovy[cid] = fovy_for(float(self.model.cam_fovy[cid]), w / h,
                                                     scene.frame_aspect.get(cam, MIN_ASPECT))
                self.views.append((cam, slice(y, y + h), slice(x, x + w), _make_renderer(self.model, w, h)))
        except BaseException:
            self.close()
            raise

    def render(self, q: np.ndarray) -> np.ndarray:
        """The panel's image for joint positions `q`; the next call may reuse its buffer."""
        pose_robots(self.scene, self.data, q)
        if len(self.views) == 1:
            return self._film(self.views[0][0], self.views[0][3])
        for cam, rows, cols, renderer in self.views:
            self.frame[rows, cols] = self._film(cam, renderer)
        return self.frame

    def _film(self, camera: str, renderer: mujoco.Renderer) -> np.ndarray:
        """One camera's image; geoms the view leaves out get alpha 0 (which MuJoCo skips)
        while the renderer's scene is built."""
        hide = self.hidden.get(camera)
        if hide is None or not len(hide):
            renderer.update_scene(self.data, camera=camera)
            return renderer.render()
        alpha = self.model.geom_rgba[hide, 3].copy()
        self.model.geom_rgba[hide, 3] = 0.0
        try:
            renderer.update_scene(self.data, camera=camera)
        finally:
            self.model.geom_rgba[hide, 3] = alpha
        return renderer.render()

    def close(self) -> None:
        for *_, renderer in self.views:
            renderer.close()
        self.views = []
        self.model.cam_fovy[:] = self.fovy


def people_model() -> mujoco.MjModel:
    """An empty room with a floor, lights and the camera `people`; figures are added per frame."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.numslices, spec.visual.quality.numstacks = 12, 6  # ~100 capsules a frame
    spec.add_texture(name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.32, 0.33, 0.36], rgb2=[0.26, 0.27, 0.30], width=256, height=256)
    mat = spec.add_material(name="floor", texrepeat=[4, 4])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    spec.add_material(name="wall", rgba=[0.58, 0.63, 0.70, 1.0])
    w = spec.worldbody
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4, 4, FLOOR_GRID], material="floor")
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[5, 0.02, 2.5], pos=[0, 3.5, 2.5], material="wall")
    w.add_light(pos=[-1.5, -2.0, 3.5], dir=[0.4, 0.5, -0.75], diffuse=[0.75, 0.75, 0.72],
                castshadow=False)
    w.add_light(pos=[1.5, 1.5, 2.5], dir=[-0.4, -0.4, -0.8], diffuse=[0.3, 0.32, 0.36],
                castshadow=False)
    pos, target = np.array([0.0, -2.6, 1.65]), np.array([0.0, 0.0, 0.95])
    w.add_camera(name=PEOPLE_CAMERA, pos=pos.tolist(), quat=look_at_quat(pos, target).tolist(), fovy=40)
    return spec.compile()


class _PeoplePanel:
    """Draws each person as capsules (bones) and a sphere (head) into an empty scene."""

    def __init__(self, motion: DyadMotion, t_video: np.ndarray, width: int, height: int):
        self.model = people_model()
        cam = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, PEOPLE_CAMERA)
        self.model.cam_fovy[cam] = fovy_for(float(self.model.cam_fovy[cam]), width / height)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.frame_of = np.clip(np.rint(t_video * motion.fps).astype(int), 0, motion.n_frames - 1)
        self.pos, rot = skeleton.world_joints(motion)
        self.head = self.pos[:, :, skeleton.HEAD] + rot[:, :, skeleton.HEAD] @ skeleton.HEAD_CENTRE
        self.speaking = np.asarray(motion.speaking)
        self.n_people = motion.n_people
        self.renderer = _make_renderer(self.model, width, height)
        self._eye = np.eye(3).reshape(-1)
        self._zero = np.zeros(3)

    def render(self, k: int) -> np.ndarray:
        f = self.frame_of[k]
        self.renderer.update_scene(self.data, camera=PEOPLE_CAMERA)
        scn = self.renderer.scene
        for p in range(self.pos.shape[0]):
            rgba = np.append(skeleton.person_rgb(p, self.n_people, bool(self.speaking[p, f])),
                             1.0).astype(np.float32)
            joints = self.pos[p, f]
            for j, radius in skeleton.BONES:
                self._add(scn, mujoco.mjtGeom.mjGEOM_CAPSULE, rgba, radius,
                          joints[L.PARENTS[j]], joints[j])
            self._add(scn, mujoco.mjtGeom.mjGEOM_SPHERE, rgba, skeleton.HEAD_RADIUS,
                      self.head[p, f], None)
        return self.renderer.render()

    def _add(self, scn, kind, rgba, radius, a, b) -> None:
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        if b is None:
            mujoco.mjv_initGeom(g, kind, np.array([radius, 0, 0]), a, self._eye, rgba)
        else:
            mujoco.mjv_initGeom(g, kind, self._zero, self._zero, self._eye, rgba)
            mujoco.mjv_connector(g, kind, radius, a, b)
        scn.ngeom += 1

    def close(self) -> None:
        self.renderer.close()
