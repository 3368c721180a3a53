"""The FGD feature extractor: a small motion autoencoder trained on our corpus, shipped as ONNX.

Fréchet Gesture Distance (Yoon et al. 2020) compares the distributions of an autoencoder's
latent codes of real and generated motion windows. No pretrained gesture autoencoder can be
had here, so this one is trained on the training corpus:

    input   a window of 32 frames (1.07 s at 30 fps) of the upper body and both hands as 6D
            rotations (`dyadbot.evaluation.features.gesture_features`, 43 joints × 6 = 258)
    encode  per-column normalisation (training-window mean/std) → Conv1d 258→H (k3) →
            2 × [Conv1d H→H, k4, stride 2] (32 → 8 steps) → Conv1d H→H (k3) → flatten →
            Linear → latent (64): the FGD feature of the window
    decode  Linear → 8 steps × H → 2 × [ConvTranspose1d, stride 2] → Conv1d H→258
    loss    L1 of the normalised features + L1 of their frame-to-frame differences

It trains through the shared loop (`dyadbot.training.loop`: seeded, checkpoints, --resume)
and `export_extractor` writes `encoder.onnx` (raw features in, latent out) plus
`manifest.json` (data, seed, steps, reconstruction figures, ONNX parity) into a folder,
built beside the target and renamed into place. The evaluation runtime reads it with
onnxruntime only (`dyadbot.evaluation.extractor`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from torch.utils.data import Dataset

from dyadbot import __version__
from dyadbot.atomic import atomic_dir
from dyadbot.errors import InputError
from dyadbot.evaluation.extractor import FORMAT, FORMAT_VERSION, GRAPH_FILE, MANIFEST_FILE
from dyadbot.evaluation.features import GESTURE_6D_DIM, GESTURE_JOINTS, gesture_features
from dyadbot.modelformat.rotation6d import sixd_to_matrix
from dyadbot.smplx_layout import JOINT_NAMES
from dyadbot.training import checkpoint as ck
from dyadbot.training.config import OptimConfig
from dyadbot.training.data import data_description, split_clips
from dyadbot.training.loop import LoopSettings, StepResult, TrainResult, TrainTask, train
from dyadbot.training.sources import Clip

KIND = "fgd"
STD_FLOOR = 0.01  # 6D columns that barely move in the corpus are not blown up into noise


@dataclass(frozen=True)
class FgdConfig:
    window: int = 32
    hop: int = 8
    hidden: int = 128
    latent: int = 64
    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    val_fraction: float = 0.1
    seed: int = 0
    log_every: int = 100
    val_every: int = 1000

    def check(self) -> None:
        if self.window < 8 or self.window % 4:
            raise InputError(f"FGD window must be a multiple of 4 and >= 8, got {self.window}")
        if self.hop < 1 or self.steps < 1 or self.batch_size < 1:
            raise InputError("FGD hop, steps and batch size must be >= 1")
        if not 0 <= self.val_fraction < 1:
            raise InputError(f"FGD val_fraction must be in [0, 1), got {self.val_fraction}")

    def optim(self) -> OptimConfig:
        return OptimConfig(steps=self.steps, batch_size=self.batch_size, lr=self.lr,
                           weight_decay=0.0, warmup=100, min_lr_ratio=0.05, grad_clip=1.0)

    def loop(self, progress: bool, device: str = "auto", precision: str = "auto",
             workers: int | None = None) -> LoopSettings:
        every = max(1, min(self.val_every, self.steps))
        return LoopSettings(self.seed, self.log_every, every, every, 2, progress, device,
                            precision, workers)


class MotionAutoencoder(nn.Module):
    def __init__(self, mean: np.ndarray, std: np.ndarray, window: int = 32, hidden: int = 128,
                 latent: int = 64):
        super().__init__()
        dim = GESTURE_6D_DIM
        self.window, self.steps = window, window // 4
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        act = nn.LeakyReLU(0.2)
        self.enc = nn.Sequential(
            nn.Conv1d(dim, hidden, 3, padding=1), act,
            nn.Conv1d(hidden, hidden, 4, stride=2, padding=1), act,
            nn.Conv1d(hidden, hidden, 4, stride=2, padding=1), act,
            nn.Conv1d(hidden, hidden, 3, padding=1), act)
        self.to_latent = nn.Linear(hidden * self.steps, latent)
        self.from_latent = nn.Linear(latent, hidden * self.steps)
        self.dec = nn.Sequential(
            act, nn.ConvTranspose1d(hidden, hidden, 4, stride=2, padding=1), act,
            nn.ConvTranspose1d(hidden, hidden, 4, stride=2, padding=1), act,
            nn.Conv1d(hidden, dim, 3, padding=1))
        self.hidden = hidden

    def normalise(self, motion: torch.Tensor) -> torch.Tensor:
        return (motion - self.mean) / self.std

    def encode(self, motion: torch.Tensor) -> torch.Tensor:
        """(B, window, 258) raw 6D features → (B, latent)."""
        h = self.enc(self.normalise(motion).transpose(1, 2))
        return self.to_latent(h.flatten(1))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """(B, latent) → (B, window, 258) normalised features."""
        h = self.from_latent(z).view(z.shape[0], self.hidden, self.steps)
        return self.dec(h).transpose(1, 2)

    def forward(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decode(self.encode(motion)), self.normalise(motion)


class _Encoder(nn.Module):
    """What is exported: raw features in, latent out."""

    def __init__(self, ae: MotionAutoencoder):
        super().__init__()
        self.ae = ae

    def forward(self, motion: torch.Tensor) -> torch.Tensor:
        return self.ae.encode(motion)


class WindowSet(Dataset):
    """Every window of `window` frames (hop `hop`) of every person of the given segments."""

    def __init__(self, feats: Sequence[np.ndarray], window: int, hop: int):
        self.feats = [np.ascontiguousarray(f, dtype=np.float32) for f in feats]
        self.index = [(i, s) for i, f in enumerate(self.feats)
                      for s in range(0, len(f) - window + 1, hop)]
        self.window = window

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        i, s = self.index[k]
        return {"motion": torch.from_numpy(self.feats[i][s:s + self.window])}

    def stack(self, limit: int | None = None) -> torch.Tensor:
        idx = range(len(self)) if limit is None else np.linspace(0, len(self) - 1, min(limit, len(self))).astype(int)
        return torch.stack([self[int(k)]["motion"] for k in idx])


def _loss(rec: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    l1 = F.l1_loss(rec, target)
    vel = F.l1_loss(rec[:, 1:] - rec[:, :-1], target[:, 1:] - target[:, :-1])
    return l1 + vel, l1


def _geodesic_error(model: MotionAutoencoder, rec: torch.Tensor, motion: torch.Tensor) -> float:
    """Mean angle (rad) between the original and the reconstructed joint rotations."""
    raw = (rec * model.std + model.mean).cpu().numpy().reshape(-1, 6)
    want = motion.cpu().numpy().reshape(-1, 6)
    a, b = sixd_to_matrix(raw), sixd_to_matrix(want)
    cos = np.clip((np.einsum("nij,nij->n", a, b) - 1) / 2, -1.0, 1.0)
    return float(np.arccos(cos).mean())


def fgd_task(cfg: FgdConfig, clips: Sequence[Clip], source: str) -> tuple[TrainTask, WindowSet]:
    """The shared loop's task and the validation windows."""
    cfg.check()
    split = split_clips(clips, cfg.val_fraction, cfg.seed)

    def feats(segments):
        return [gesture_features(clips[s.clip].motion.poses[s.person, s.start:s.end])
                for s in segments if s.end - s.start >= cfg.window]

    train_set = WindowSet(feats(split.train), cfg.window, cfg.hop)
    val_set = WindowSet(feats(split.val), cfg.window, cfg.hop)
    if len(train_set) < cfg.batch_size:
        raise InputError(f"--data {source}: only {len(train_set)} training windows of "
                         f"{cfg.window} frames for a batch of {cfg.batch_size}; add data")
    allf = np.concatenate(train_set.feats)
    mean, std = allf.mean(axis=0), np.maximum(allf.std(axis=0), STD_FLOOR)
    val = val_set.stack(limit=2048) if len(val_set) else train_set.stack(limit=512)

    def step(model, batch):
        rec, target = model(batch["motion"])
        loss, l1 = _loss(rec, target)
        return StepResult(loss, {"rec_l1": float(l1.detach())})

    def evaluate(model):
        x = val.to(model.mean.device)
        rec, target = model(x)
        _, l1 = _loss(rec, target)
        base = (target - target.mean(dim=(0, 1), keepdim=True)).abs().mean()
        return {"val_rec_l1": float(l1), "val_mean_pose_l1": float(base),
                "val_rec_rad": _geodesic_error(model, rec, x),
                "val_mean_pose_rad": _geodesic_error(model, torch.zeros_like(rec), x)}

    data = data_description(clips, source)
    data.update(train_windows=len(train_set), val_windows=len(val_set), val_clips=list(split.val_clips))
    meta = {"fgd": asdict(cfg), "data": data, "corpus": _corpus_info(source),
            "mean": mean.tolist(), "std": std.tolist()}
    task = TrainTask(kind=KIND, dataset=train_set, step=step, optim=cfg.optim(), meta=meta,
                     evaluate=evaluate,
                     build_model=lambda: MotionAutoencoder(mean, std, cfg.window, cfg.hidden, cfg.latent))
    return task, val_set


def train_fgd(cfg: FgdConfig, clips: Sequence[Clip], run_dir: Path, source: str,
              resume: bool = False, progress: bool = True, device: str = "auto",
              precision: str = "auto", workers: int | None = None) -> TrainResult:
    task, _ = fgd_task(cfg, clips, source)
    return train(task, run_dir, cfg.loop(progress, device, precision, workers), resume)


def _corpus_info(source: str) -> dict:
    """Seed, hours and clip count from the corpus's corpus.json, when there is one."""
    p = Path(source) / "corpus.json"
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {k: d.get(k) for k in ("format", "seed", "hours", "n_clips", "clip_seconds")}


def load_extractor(run: str | Path) -> tuple[MotionAutoencoder, ck.Checkpoint]:
    c = ck.load(run)
    if c.kind != KIND:
        raise InputError(f"{c.path}: a {c.kind!r} checkpoint, not an FGD extractor run")
    f = FgdConfig(**c.meta["fgd"])
    model = MotionAutoencoder(np.array(c.meta["mean"]), np.array(c.meta["std"]), f.window,
                              f.hidden, f.latent)
    model.load_state_dict(c.model)
    return model.eval(), c


def export_extractor(run: str | Path, out_dir: str | Path, val_windows: torch.Tensor | None = None) -> dict:
    """Write `encoder.onnx` + `manifest.json` for the run's newest checkpoint into `out_dir`."""
    from dyadbot.training.export import export_onnx, ort_session

    model, c = load_extractor(run)
    f = FgdConfig(**c.meta["fgd"])
    out_dir = Path(out_dir)
    parent = out_dir.parent if str(out_dir.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--export {out_dir}: folder {parent} does not exist; create it first")
    if val_windows is None:  # windows of the training data's scale (mean ± std)
        g = torch.Generator().manual_seed(0)
        val_windows = model.mean + model.std * torch.randn(16, f.window, GESTURE_6D_DIM, generator=g)
    probe = val_windows
    with atomic_dir(out_dir) as tmp:
        export_onnx(_Encoder(model), (probe[:2],), tmp / GRAPH_FILE, ["motion"], ["feature"],
                    {"motion": {0: "batch"}, "feature": {0: "batch"}})
        with torch.no_grad():
            want = model.encode(probe).numpy()
        got = ort_session(tmp / GRAPH_FILE).run(None, {"motion": probe.numpy()})[0]
        parity = float(np.abs(got - want).max())
        if parity > 1e-3:
            raise InputError(f"ONNX export of {c.path} differs from torch by {parity:.3g}")
        manifest = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "created_with": f"dyadbot {__version__}",
            "graph": GRAPH_FILE, "fps": 30.0, "window": f.window, "input": "motion",
            "output": "feature", "input_dim": GESTURE_6D_DIM, "latent_dim": f.latent,
            "features": "6D rotations (first two matrix columns) of the upper body then both hands",
            "joints": [JOINT_NAMES[j] for j in GESTURE_JOINTS],
            "training": {"config": c.meta["fgd"], "seed": f.seed, "steps": c.step,
                         "data": c.meta["data"], "corpus": c.meta.get("corpus", {}),
                         "checkpoint": c.path.name if c.path else None},
            "reconstruction": {k: (c.metrics or {}).get(k) for k in
                               ("val_rec_l1", "val_mean_pose_l1", "val_rec_rad",
                                "val_mean_pose_rad")},
            "parity_max_abs": parity,
        }
        (tmp / MANIFEST_FILE).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return manifest
