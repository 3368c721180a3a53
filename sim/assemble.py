"""Close a scene's kinematic loops: place the passive joints so the equality constraints hold.

A robot with closed chains (Reachy Mini's Stewart platform: six rods on ball joints, five
of them closed onto the head by `connect` constraints) has no pose from its servo angles
alone: the passive joints must be solved. `ChainAssembler` does it with damped Gauss-Newton
steps on the passive joints' degrees of freedom only, driving the equality constraints'
residual (`efc_pos` of MuJoCo's equality rows) to zero; the servo joints stay as given.
To go from one servo pose to another it moves the servos in steps of at most STEP and
re-closes the loops after each, so it follows the mechanism's own branch instead of jumping
to another solution. Scenes without equality constraints need none of this (`active` is
False and every call is a plain `mj_kinematics`).

The simulator uses it for the first sample (the physics then keeps the loops closed), the
renderer for every video frame (a kinematic replay), and `sim.reach` to measure robots.
"""

from __future__ import annotations

import contextlib

import numpy as np

from dyadbot.mujoco_env import import_mujoco

mujoco = import_mujoco()

STEP = 0.1  # rad: largest servo step between two closures
ITERATIONS = 30  # Gauss-Newton iterations per closure, at most
TOLERANCE = 1e-9  # m (or rad): the residual a closure aims for
DAMPING = 1e-6  # Levenberg-Marquardt damping of the normal equations
MAX_MOVE = 0.2  # rad: largest change of the passive joints per iteration


class ChainAssembler:
    """Solves the passive joints of `model` for given servo angles (module docstring)."""

    def __init__(self, model, passive_dofs: np.ndarray):
        self.model = model
        self.dofs = np.asarray(passive_dofs, dtype=np.int64)
        self.active = bool(model.neq) and len(self.dofs) > 0
        self._dense = np.zeros(0)

    def residual(self, data) -> float:
        """Largest equality-constraint residual of `data` as it is (m for `connect`)."""
        if not self.model.neq:
            return 0.0
        with _no_contacts(self.model):
            mujoco.mj_fwdPosition(self.model, data)
        return float(np.max(np.abs(self._rows(data)[1]), initial=0.0))

    def close(self, data) -> float:
        """Move the passive joints until the loops close; returns the residual left."""
        m = self.model
        if not self.active:
            mujoco.mj_kinematics(m, data)
            return 0.0
        dq = np.zeros(m.nv)
        with _no_contacts(m):
            for k in range(ITERATIONS + 1):
                mujoco.mj_fwdPosition(m, data)
                rows, r = self._rows(data)
                worst = float(np.max(np.abs(r), initial=0.0))
                if worst < TOLERANCE or k == ITERATIONS:
                    return worst
                J = self._jacobian(data)[rows][:, self.dofs]
                step = -J.T @ np.linalg.solve(J @ J.T + DAMPING * np.eye(len(r)), r)
                size = np.linalg.norm(step)
                if size > MAX_MOVE:
                    step *= MAX_MOVE / size
                dq[self.dofs] = step
                mujoco.mj_integratePos(m, data.qpos, dq, 1.0)
        return worst

    @staticmethod
    def _rows(data) -> tuple[np.ndarray, np.ndarray]:
        rows = np.flatnonzero(data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        return rows, data.efc_pos[rows]

    def move(self, data, qpos_adr: np.ndarray, target: np.ndarray) -> float:
        """Take the servos at `qpos_adr` to `target`, closing the loops on the way."""
        target = np.asarray(target, dtype=float)
        if not self.active:
            data.qpos[qpos_adr] = target
            mujoco.mj_kinematics(self.model, data)
            return 0.0
        start = data.qpos[qpos_adr].copy()
        n = max(1, int(np.ceil(np.max(np.abs(target - start), initial=0.0) / STEP)))
        residual = 0.0
        for k in range(1, n + 1):
            data.qpos[qpos_adr] = start + (target - start) * (k / n)
            residual = self.close(data)
        return residual

    def _jacobian(self, data) -> np.ndarray:
        m = self.model
        if not mujoco.mj_isSparse(m):
            return data.efc_J.reshape(data.nefc, m.nv)
        if self._dense.shape != (data.nefc, m.nv):
            self._dense = np.zeros((data.nefc, m.nv))
        mujoco.mju_sparse2dense(self._dense, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr,
                                data.efc_J_colind)
        return self._dense


@contextlib.contextmanager
def _no_contacts(model):
    """Contacts off while closing the loops: only the equality constraints matter, and
    collision detection is most of what a forward pass costs."""
    flags = model.opt.disableflags
    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        yield
    finally:
        model.opt.disableflags = flags
