"""Training speed of a preset on this CPU: VQ-VAE (per part), face regressor, chain transformer.

    python bench/train_speed.py [--config default] [--steps 30] [--transformer-steps 5]
                                [--warmup 2] [--threads N] [--only vq,face,transformer]
                                [--device cpu] [--precision auto] [--set KEY=VALUE ...]

Times full optimiser steps (batch from the dataset, forward, backward, AdamW) after a few
warm-up steps, and projects the preset's step counts to wall time. VQ-VAEs and the face
regressor train on toy clips; the transformer on random token clips of the preset's shape
(speed does not depend on the codes), with the feature width of the preset's features.
For the transformer it also prints the step's FLOPs (`train_flops.py`, counted) and the
rate they were computed at. `--device cuda` times a GPU (synchronised, under the loop's
`--precision`); `--set` overrides the preset like the train commands' option (e.g. a
smaller `transformer.optim.batch_size` where a step does not fit in memory). The peak memory
is printed at the end. Figures are printed, never checked.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch
from torch.utils.data import default_collate
from train_flops import counted

from dyadbot.audio import FeatureConfig
from dyadbot.modelformat.parts import VQ_STREAMS, stream
from dyadbot.training.config import load_config
from dyadbot.training.ddp import pick_device
from dyadbot.training.loop import lr_lambda, seed_everything, to_device
from dyadbot.training.precision import Precision
from dyadbot.training.toy import toy_clips
from dyadbot.training.train_face import face_task
from dyadbot.training.train_transformer import TokenClip, chain_config, token_task
from dyadbot.training.train_vqvae import vqvae_task

CPU = torch.device("cpu")


def time_task(task, steps: int, warmup: int = 3, device: torch.device = CPU,
              precision: str = "auto") -> tuple[float, torch.nn.Module]:
    """Seconds per optimiser step (after `warmup` steps) and the model."""
    seed_everything(0)
    model = task.build_model().to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=task.optim.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(task.optim))
    amp = Precision.of(precision, device)
    g = torch.Generator().manual_seed(0)
    bs = task.optim.batch_size
    t0 = 0.0
    for i in range(warmup + steps):
        if i == warmup:
            _sync(device)
            t0 = time.perf_counter()
        idx = torch.randint(0, len(task.dataset), (bs,), generator=g).tolist()
        batch = to_device(default_collate([task.dataset[j] for j in idx]), device)
        with amp.autocast():
            out = task.step(model.train(), batch)
        opt.zero_grad(set_to_none=True)
        amp.backward(out.loss)
        amp.step(opt, model.parameters(), task.optim.grad_clip)
        sched.step()
    _sync(device)
    return (time.perf_counter() - t0) / steps, model


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def transformer_task(cfg, n_clips: int = 8, seconds: float = 30.0):
    """The preset's chain transformer on random token clips (5 identities)."""
    widths = FeatureConfig().widths()
    feat_dim = sum(widths[n] for n in cfg.transformer.features)
    mcfg = chain_config(cfg, feat_dim, 5)
    rng = np.random.default_rng(0)
    steps = int(seconds * cfg.fps) // mcfg.condition.window
    frames = steps * mcfg.condition.window
    clips = [TokenClip(np.stack([rng.integers(0, k, steps) for k in mcfg.codebook_sizes], 1),
                       rng.normal(size=(frames, feat_dim)).astype(np.float32),
                       rng.normal(size=(frames, mcfg.condition.n_mels)).astype(np.float32), 1, 2)
             for _ in range(n_clips)]
    return token_task(mcfg, cfg.transformer.optim, clips)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--transformer-steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--only", default="vq,face,transformer", help="comma-separated subset")
    ap.add_argument("--warmup", type=int, default=2, help="untimed steps first (default 2)")
    ap.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N")
    ap.add_argument("--precision", default="auto", help="auto, fp32, bf16 or fp16 (loop.py)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config value (repeatable)")
    args = ap.parse_args()
    only = set(args.only.split(","))
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_config(args.config, args.set)
    device = pick_device(args.device)
    amp = Precision.of(args.precision, device)
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else \
        f"CPU, {torch.get_num_threads()} thread(s)"
    print(f"config {cfg.preset}: torch {torch.__version__}, {where}, {amp.name}")
    total = 0.0
    rows = []
    if only & {"vq", "face"}:
        clips = toy_clips(6, 20.0, seed=0, audio=True)
        if "vq" in only:
            rows += [(s, stream(s).part, vqvae_task(cfg, clips, s), cfg.vq.optim.steps, args.steps)
                     for s in VQ_STREAMS]
        if "face" in only:
            rows.append(("speaker_face (regressor)", "face", face_task(cfg, clips),
                         cfg.face.optim.steps, args.steps))
    if "transformer" in only:
        t = cfg.transformer
        rows.append((f"transformer d{t.d_model} L{t.n_layers}", f"{t.block_size}tok",
                     transformer_task(cfg), t.optim.steps, args.transformer_steps))
    for name, part, task, n, timed in rows:
        sec, model = time_task(task, timed, args.warmup, device, args.precision)
        total += sec * n
        print(f"{name:26s} {part:6s} batch {task.optim.batch_size:3d}: {1 / sec:6.3g} steps/s "
              f"({sec * 1000:7.1f} ms/step); {n} steps ≈ {sec * n / 60:5.1f} min", flush=True)
        if part.endswith("tok"):
            flops = counted(cfg, model.cpu())
            print(f"{'':26s} {flops / 1e12:.3f} TFLOP per step (counted) → "
                  f"{flops / sec / 1e9:.1f} GFLOP/s", flush=True)
    print(f"all of the above at the preset's steps ≈ {total / 60:.1f} min")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    gpu = (f", GPU {torch.cuda.max_memory_allocated(device) / 2**30:.1f} GiB allocated"
           if device.type == "cuda" else "")
    print(f"peak memory: process {peak:.1f} GiB{gpu}")


if __name__ == "__main__":
    main()
