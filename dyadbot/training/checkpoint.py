"""Checkpoints: everything needed to continue a run bit-for-bit, in one torch file.

A checkpoint holds the model's state (buffers included, so the EMA codebook), optimiser,
scheduler, step, every rank's RNG states (python, numpy, torch, CUDA), the run's `meta`
(config, stream, statistics… JSON-ready), the latest metrics and, for an fp16 run only, the
GradScaler's state (`scaler`; other checkpoints have no such key, as before fp16 existed). Files are
`RUN_DIR/checkpoints/step_NNNNNNN.pt`, written atomically; `latest()` finds the newest.
They load with `torch.load(weights_only=True)`: no pickled code.
"""

from __future__ import annotations

import random
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dyadbot.atomic import atomic_output
from dyadbot.errors import InputError

FORMAT = "dyadbot.checkpoint/1"
_NAME = re.compile(r"step_(\d+)\.pt$")


@dataclass
class Checkpoint:
    kind: str  # "vqvae", "face", "transformer", ...
    step: int
    model: dict
    meta: dict
    optimizer: dict | None = None
    scheduler: dict | None = None
    rng: list | None = None  # one capture_rng() per rank
    metrics: dict | None = None
    path: Path | None = None
    scaler: dict | None = None  # fp16 loss scaling (precision.py)

    def to_dict(self) -> dict:
        out = {"format": FORMAT, "kind": self.kind, "step": self.step, "model": self.model,
               "meta": self.meta, "optimizer": self.optimizer, "scheduler": self.scheduler,
               "rng": self.rng, "metrics": self.metrics or {}}
        if self.scaler is not None:
            out["scaler"] = self.scaler
        return out


def capture_rng() -> dict:
    """This process's RNG states in a weights_only-loadable form."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    out = {"python": _tuples_to_lists(random.getstate()), "torch": torch.get_rng_state(),
           "numpy": {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                     "has_gauss": int(has_gauss), "gauss": float(gauss)}}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def restore_rng(state: dict) -> None:
    random.setstate(_lists_to_tuples(state["python"]))
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"],
                         n["has_gauss"], n["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save(ckpt: Checkpoint, run_dir: Path, keep: int = 3) -> Path:
    """Write `checkpoints/step_N.pt` atomically and keep only the newest `keep` files."""
    folder = Path(run_dir) / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{ckpt.step:07d}.pt"
    with atomic_output(path) as tmp:
        torch.save(ckpt.to_dict(), tmp)
    for old in all_checkpoints(run_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def all_checkpoints(run_dir: Path) -> list[Path]:
    """The run's checkpoint files, oldest first."""
    folder = Path(run_dir) / "checkpoints"
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME.search(p.name))]
    return [p for _, p in sorted(found)]


def latest(run_dir: Path) -> Path | None:
    found = all_checkpoints(run_dir)
    return found[-1] if found else None


def expand_runs(paths: Sequence[str | Path]) -> list[Path]:
    """Paths with every folder of run folders (e.g. `train vqvae --stream all -o DIR`) opened."""
    out: list[Path] = []
    for item in map(Path, paths):
        subs = sorted(p for p in item.iterdir() if p.is_dir() and latest(p) is not None) \
            if item.is_dir() and latest(item) is None else []
        out += subs or [item]
    return out


def resolve(path: str | Path) -> Path:
    """A checkpoint file, or a run folder (its newest checkpoint)."""
    p = Path(path)
    if p.is_dir():
        found = latest(p)
        if found is None:
            raise InputError(f"{p}: no checkpoints in this run folder (expected checkpoints/step_*.pt)")
        return found
    if not p.is_file():
        raise InputError(f"{p}: no such checkpoint file or run folder")
    return p


def load(path: str | Path, map_location: str | torch.device = "cpu") -> Checkpoint:
    """Read a checkpoint file (or a run folder's newest) with one-line errors."""
    p = resolve(path)
    try:
        d = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises many types for a bad file
        first = (str(e).splitlines() or [type(e).__name__])[0][:200]
        raise InputError(f"{p}: not a readable dyadbot checkpoint ({first})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputError(f"{p}: not a dyadbot checkpoint (format "
                         f"{d.get('format') if isinstance(d, dict) else type(d).__name__!r})")
    return Checkpoint(d["kind"], int(d["step"]), d["model"], d["meta"], d.get("optimizer"),
                      d.get("scheduler"), d.get("rng"), d.get("metrics"), p, d.get("scaler"))


def _tuples_to_lists(x):
    return [_tuples_to_lists(v) for v in x] if isinstance(x, tuple | list) else x


def _lists_to_tuples(x):
    return tuple(_lists_to_tuples(v) for v in x) if isinstance(x, list | tuple) else x
