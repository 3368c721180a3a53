"""Camera presets of the page, taken from the MuJoCo scene's own cameras where it has them.

"Side" is the video's side camera (`sim.scene.CAMERA`), "Front A" and "Front B" the video's
front cameras (each robot seen from where its partner's head is; as in the video, the
partner is hidden while such a preset is on: the camera stands in its head), "Top" looks
down on the table, and "All" frames the robots and the people behind them. Positions are read from the
compiled scene (`data.cam_xpos`, `cam_xmat`), so the page frames the robots as the video does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.view.stage import PEOPLE_OFFSET


@dataclass(frozen=True)
class CameraPreset:
    """Where a preset puts the browser's camera (world frame, metres; fov vertical, rad)."""

    name: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float
    frame_aspect: float = 1.2  # width/height it frames; narrower views get a wider fov
    hides: int | None = None  # the seat left out of this view (the partner of a front view)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def fov_for(self, aspect: float) -> float:
        """The vertical fov (rad) for a view of this width/height: widened, as the video
        widens its cameras (`sim.render.fovy_for`), so a narrow window keeps it all."""
        from sim.render import fovy_for

        if not aspect > 0:
            return self.fov
        return float(np.radians(fovy_for(float(np.degrees(self.fov)), aspect, self.frame_aspect)))


def presets(scene, data, people: bool) -> tuple[CameraPreset, ...]:
    """The presets for a posed scene (`Stage.scene`, `Stage.data`); `people`: the page shows
    people, so "All" and "Top" take them in."""
    import mujoco

    from sim.scene import CAMERA, MIN_ASPECT, TABLE_HEIGHT

    model = scene.model
    height = max(s.height for s in scene.sizes)
    out = []

    def from_camera(label: str, name: str, target: np.ndarray, hides: int | None = None) -> CameraPreset:
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        pos = np.array(data.cam_xpos[cid])
        forward = -np.array(data.cam_xmat[cid]).reshape(3, 3)[:, 2]
        look = pos + forward * max(float(np.dot(target - pos, forward)), 0.05)
        return CameraPreset(label, _t(pos), _t(look), float(np.radians(model.cam_fovy[cid])),
                            float(scene.frame_aspect.get(name, MIN_ASPECT)), hides)

    centre = np.array([0.0, 0.0, TABLE_HEIGHT + height / 2])
    out.append(from_camera("Side", CAMERA, centre))
    for seat, cam in zip(scene.seats, scene.front_cameras, strict=True):
        base = data.xpos[model.body_rootid[model.jnt_bodyid[seat.joint_ids[0]]]]
        target = np.array([base[0], base[1], TABLE_HEIGHT + scene.sizes[seat.index].height / 2])
        partner = 1 - seat.index if len(scene.seats) == 2 else None
        out.append(from_camera(f"Front {'AB'[seat.index]}", cam, target, partner))
    reach = scene.spacing / 2 + max(s.reach for s in scene.sizes)
    if people:
        y_mid = PEOPLE_OFFSET[1] / 2
        out.append(CameraPreset("Top", (0.0, y_mid - 0.2, 3.6), (0.0, y_mid, TABLE_HEIGHT),
                                np.radians(45), 1.0))
        out.append(CameraPreset("All", (0.0, -2.2, 1.9), (0.0, PEOPLE_OFFSET[1] * 0.45, 1.0),
                                np.radians(50), 1.3))
    else:
        h = TABLE_HEIGHT + max(1.6, 4.0 * reach)
        out.append(CameraPreset("Top", (0.0, -0.05 * h, h), (0.0, 0.0, TABLE_HEIGHT),
                                np.radians(45), 1.2))
    return tuple(out)


def _t(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
