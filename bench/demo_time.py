"""Wall time of `dyadbot demo` end to end: bundled conversation → generate → retarget → check → video (target ≤ 60 s).

Runs the installed command in a fresh process, as a user would after ./scripts/demo.sh, and
prints the wall time; the baseline in the same process is `dyadbot --version` (interpreter
and import start-up alone).

    .venv/bin/python bench/demo_time.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time


def timed(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "osmesa")))
    return time.perf_counter() - t0


def main() -> None:
    exe = [sys.executable, "-m", "dyadbot.cli.main"]
    start = timed(exe + ["--version"])
    with tempfile.TemporaryDirectory() as out:
        demo = timed(exe + ["demo", "-o", out, "--quiet"])
    print(f"dyadbot demo: {demo:.1f} s wall (target ≤ 60 s); start-up alone {start:.2f} s")


if __name__ == "__main__":
    main()
