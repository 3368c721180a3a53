"""The layering written down as import contracts (pyproject.toml, [tool.importlinter];
docs/layers.md), checked with import-linter on the real source, and shown to fail on a
deliberately bad import in a copy of it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

pytest.importorskip("importlinter")

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("dyadbot", "retarget", "sim")


def lint(root: Path) -> subprocess.CompletedProcess:
    """import-linter on the packages under `root`, with root's pyproject.toml."""
    code = "import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports())"
    return subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, timeout=300)


def test_the_source_keeps_every_contract():
    res = lint(REPO)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "0 broken" in res.stdout


@pytest.fixture(scope="module")
def copy(tmp_path_factory) -> Path:
    """The Python source of the three packages and pyproject.toml, nothing else."""
    root = tmp_path_factory.mktemp("layers")
    for pkg in PACKAGES:
        for src in (REPO / pkg).rglob("*.py"):
            dst = root / src.relative_to(REPO)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
    shutil.copyfile(REPO / "pyproject.toml", root / "pyproject.toml")
    return root


@pytest.mark.parametrize("module, line, contract", [
    ("dyadbot/generator/engine.py", "from dyadbot.training import config",
     "the runtime never imports training, evaluation or torch BROKEN"),
    ("dyadbot/bus/limiter.py", "import dyadbot.generator.engine",
     "layers: cli above live above generator above the leaf packages BROKEN"),
    ("dyadbot/motion.py", "import dyadbot.live.loop",
     "core imports none of the packages built on it BROKEN"),
    ("dyadbot/evaluation/metrics.py", "import dyadbot.training.loop",
     "training may use evaluation's extractor, never the other way round BROKEN"),
    ("dyadbot/bus/streamer.py", "import dyadbot.reachy.address",
     "drive picks between reachy and bus; bus imports neither BROKEN"),
    ("dyadbot/servos/framing.py", "import dyadbot.bus.errors",
     "the servo vendors import nothing of dyadbot but dyadbot.errors BROKEN"),
    ("dyadbot/servos/framing.py", "import dyadbot.robot",
     "the servo vendors import nothing of dyadbot but dyadbot.errors BROKEN"),
])
def test_a_bad_import_breaks_its_contract(copy, module, line, contract):
    path = copy / module
    before = path.read_text()
    try:
        path.write_text(before + f"\n{line}  # a deliberate breach\n")
        res = lint(copy)
    finally:
        path.write_text(before)
    assert res.returncode != 0 and contract in res.stdout, res.stdout[-3000:]


def test_the_servo_vendors_contract_names_every_other_module_of_dyadbot():
    """Its forbidden list is written out (import-linter has no 'all but'): a new module or
    package of dyadbot must join it."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    contract = next(c for c in config["contracts"] if c.get("source_modules") == ["dyadbot.servos"])
    top = REPO / "dyadbot"
    others = {f"dyadbot.{p.stem}" for p in top.glob("*.py") if p.stem != "__init__"}
    others |= {f"dyadbot.{p.parent.name}" for p in top.glob("*/__init__.py")}
    assert set(contract["forbidden_modules"]) == others - {"dyadbot.errors", "dyadbot.servos"} | {"retarget", "sim"}
