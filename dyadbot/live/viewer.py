"""`--view`: MuJoCo's passive viewer showing both robots at their commanded positions.

Needs a display (an X11 or Wayland session); without one, or when the viewer cannot open,
`LiveViewer.open` returns None with one note saying why, and the run goes on with
telemetry only.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping

import numpy as np

from dyadbot.robot import RobotDescription
from dyadbot.seats import seat_keys


class LiveViewer:
    def __init__(self, robots: list[RobotDescription]):
        import mujoco
        import mujoco.viewer

        from sim.scene import build_scene

        self.mujoco = mujoco
        self.scene = build_scene(robots)
        self.data = mujoco.MjData(self.scene.model)
        self.data.qpos[:] = self.scene.rest_qpos()
        mujoco.mj_forward(self.scene.model, self.data)
        self.seats = dict(zip(seat_keys([s.robot.name for s in self.scene.seats]), self.scene.seats, strict=True))
        self.handle = mujoco.viewer.launch_passive(self.scene.model, self.data,
                                                   show_left_ui=False, show_right_ui=False)

    @classmethod
    def open(cls, robots: list[RobotDescription], note: Callable[[str], None]) -> LiveViewer | None:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            note("--view: no display here (DISPLAY is not set), so no viewer; telemetry only")
            return None
        try:
            return cls(robots)
        except Exception as e:  # GLFW / OpenGL problems are reported, not fatal
            note(f"--view: MuJoCo's viewer could not open ({' '.join(str(e).split())[:120]}); "
                 "telemetry only")
            return None

    @property
    def running(self) -> bool:
        return bool(self.handle.is_running())

    def show(self, positions: Mapping[str, np.ndarray]) -> None:
        for name, q in positions.items():
            seat = self.seats.get(name)
            if seat is not None and q is not None:
                self.data.qpos[seat.qpos_adr] = q
        self.mujoco.mj_kinematics(self.scene.model, self.data)
        self.handle.sync()

    def close(self) -> None:
        self.handle.close()
