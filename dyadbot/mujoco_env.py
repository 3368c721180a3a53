"""Import MuJoCo the way dyadbot runs it: headless rendering, and nothing written to the cwd.

MuJoCo picks its OpenGL backend when first imported, so `MUJOCO_GL=osmesa` is set on Linux
unless the environment names one. By default MuJoCo also appends every warning (e.g. "Nan,
Inf or huge value in QACC ... The simulation is unstable") to `MUJOCO_LOG.TXT` in the
current folder and prints it on stdout. `import_mujoco` turns the log file and the console
print off and routes warnings to Python's `warnings` as `MujocoNote`, which the CLI prints as
one `note:` line on stderr.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from types import ModuleType

_configured = False


class MujocoNote(UserWarning):
    """A warning MuJoCo raised while compiling or simulating."""


def _warn(message: str) -> None:
    with contextlib.suppress(Exception):  # never raise into MuJoCo's C code
        warnings.warn(f"MuJoCo: {' '.join(str(message).split())}", MujocoNote, stacklevel=2)


def import_mujoco() -> ModuleType:
    """The `mujoco` module, configured once per process as described above."""
    global _configured
    if sys.platform.startswith("linux"):
        os.environ.setdefault("MUJOCO_GL", "osmesa")
    import mujoco

    if not _configured:
        if hasattr(mujoco, "MjLogConfig"):  # MuJoCo >= 4: the default log handler's settings
            config = mujoco.MjLogConfig.get()
            config.logto_file = False
            config.logto_console = False
            config.set()
        mujoco.set_mju_user_warning(_warn)
        _configured = True
    return mujoco
