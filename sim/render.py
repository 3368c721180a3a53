"""Offscreen MP4 of the robots acting out a trajectory, optionally beside the people.

Kinematic playback: per video frame the robots' qpos is set from the trajectory (linear
interpolation at the video frame's time; or from the simulated qpos with `simulated=True`)
and `mj_forward` poses the scene, which the fixed camera `sim.scene.CAMERA` films. With a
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
from sim.scene import CAMERA, DEFAULT_SPACING, Scene, build_scene, look_at_quat  # noqa: E402
from sim.simulate import simulate  # noqa: E402
from sim.tracks import match_tracks  # noqa: E402

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov")
PEOPLE_CAMERA = "people"
_MIN_ASPECT = 1.2  # the cameras' fovy frames everything down to this width/height
_PERSON_RGBA = (np.array([0.93, 0.55, 0.25, 1.0]), np.array([0.30, 0.58, 0.90, 1.0]))


def render_video(traj: Trajectory, out_path: str | os.PathLike,
                 robots: list[RobotDescription] | None = None,
                 motion: DyadMotion | None = None, fps: float = 30, size: tuple[int, int] = (640, 360),
                 progress: bool = True, simulated: bool = False,
                 spacing: float = DEFAULT_SPACING,
                 audio: str | os.PathLike | None = None) -> Path:
    """Write an MP4 of `traj` (and the people of `motion`) to `out_path`, atomically.

    `size` is the whole frame (width, height), even numbers; with `motion`, people take
    the left half and robots the right. `audio` (a sound file, e.g. the conversation the
    motion was generated from) becomes the video's sound track, cut to the video's length.
    Returns the output path.
    """
    out = Path(out_path)
    width, height = _check_size(size)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(f"{out}: video must end in {', '.join(VIDEO_SUFFIXES)}")
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise InputError(f"video fps must be between 1 and 240, got {fps}")
    if audio is not None and not Path(audio).is_file():
        raise InputError(f"{audio}: sound track not found")
    matched = match_tracks(traj, robots)
    scene = build_scene([mt.robot for mt in matched], spacing=spacing)
    command = np.concatenate([mt.positions for mt in matched], axis=1)
    times = traj.times - traj.times[0]
    if simulated:
        command = simulate(scene, command, traj.times).qpos
    n_frames = max(1, int(round(traj.duration * fps)))
    t_video = np.arange(n_frames) / fps
    qpos = _interpolate(times, command, t_video)

    robot_w = width if motion is None else _even(width // 2)
    with contextlib.ExitStack() as stack:
        robots_panel = stack.enter_context(contextlib.closing(_RobotPanel(scene, robot_w, height)))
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


def _even(n: int) -> int:
    return n - n % 2


def _interpolate(times: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of q (N, J) at times t (held at the ends)."""
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = times[idx + 1] - times[idx]
    w = np.clip((t - times[idx]) / span, 0.0, 1.0)[:, None]
    return q[idx] * (1 - w) + q[idx + 1] * w


def _fovy_for(fovy: float, aspect: float) -> float:
    """Widen a camera's vertical field of view for frames narrower than _MIN_ASPECT."""
    if aspect >= _MIN_ASPECT:
        return fovy
    half = np.arctan(np.tan(np.radians(fovy) / 2) * _MIN_ASPECT / aspect)
    return float(min(np.degrees(2 * half), 100.0))


def _make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:
        raise InputError(
            f"cannot open an offscreen OpenGL context ({' '.join(str(e).split())}); install "
            "libosmesa6 (Debian/Ubuntu) and set MUJOCO_GL=osmesa, or MUJOCO_GL=egl on a GPU, "
            "before starting Python"
        ) from None


class _RobotPanel:
    """Poses the robot scene from qpos and films it with the fixed camera."""

    def __init__(self, scene: Scene, width: int, height: int):
        self.scene = scene
        self.model = scene.model
        cam = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
        self.model.cam_fovy[cam] = _fovy_for(float(self.model.cam_fovy[cam]), width / height)
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = scene.rest_qpos()
        self.adr = scene.qpos_adr
        self.renderer = _make_renderer(self.model, width, height)

    def render(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[self.adr] = q
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=CAMERA)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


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
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4, 4, 0.05], material="floor")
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
        self.model.cam_fovy[cam] = _fovy_for(float(self.model.cam_fovy[cam]), width / height)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.frame_of = np.clip(np.rint(t_video * motion.fps).astype(int), 0, motion.n_frames - 1)
        self.pos, rot = skeleton.world_joints(motion)
        self.head = self.pos[:, :, skeleton.HEAD] + rot[:, :, skeleton.HEAD] @ skeleton.HEAD_CENTRE
        self.speaking = np.asarray(motion.speaking)
        self.seat_colour = [_PERSON_RGBA[p if motion.n_people == 2 else 0] for p in range(motion.n_people)]
        self.renderer = _make_renderer(self.model, width, height)
        self._eye = np.eye(3).reshape(-1)
        self._zero = np.zeros(3)

    def render(self, k: int) -> np.ndarray:
        f = self.frame_of[k]
        self.renderer.update_scene(self.data, camera=PEOPLE_CAMERA)
        scn = self.renderer.scene
        for p in range(self.pos.shape[0]):
            rgba = self.seat_colour[p].copy()
            if not self.speaking[p, f]:
                rgba[:3] = 0.55 * rgba[:3] + 0.25  # listeners are drawn paler
            rgba = rgba.astype(np.float32)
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
