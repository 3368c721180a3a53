"""Training speed of the default preset on this CPU: VQ-VAE (per part) and face regressor.

    python bench/train_speed.py [--config default] [--steps 30] [--threads N]

Times full optimiser steps (batch from the dataset, forward, backward, AdamW) on toy clips
after a few warm-up steps, and projects the preset's step counts to wall time.
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.utils.data import default_collate

from dyadbot.training.config import load_config
from dyadbot.training.loop import lr_lambda, seed_everything
from dyadbot.training.parts import VQ_STREAMS, stream
from dyadbot.training.toy import toy_clips
from dyadbot.training.train_face import face_task
from dyadbot.training.train_vqvae import vqvae_task


def time_task(task, steps: int, warmup: int = 3) -> float:
    seed_everything(0)
    model = task.build_model()
    opt = torch.optim.AdamW(model.parameters(), lr=task.optim.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(task.optim))
    g = torch.Generator().manual_seed(0)
    bs = task.optim.batch_size
    t0 = 0.0
    for i in range(warmup + steps):
        if i == warmup:
            t0 = time.perf_counter()
        idx = torch.randint(0, len(task.dataset), (bs,), generator=g).tolist()
        out = task.step(model.train(), default_collate([task.dataset[j] for j in idx]))
        opt.zero_grad(set_to_none=True)
        out.loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), task.optim.grad_clip)
        opt.step()
        sched.step()
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    clips = toy_clips(6, 20.0, seed=0, audio=True)
    print(f"config {cfg.preset}: torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    total = 0.0
    rows = [(s, vqvae_task(cfg, clips, s), cfg.vq.optim.steps) for s in VQ_STREAMS]
    rows.append(("speaker_face (regressor)", face_task(cfg, clips), cfg.face.optim.steps))
    for name, task, n in rows:
        sec = time_task(task, args.steps)
        total += sec * n
        part = stream(name.split()[0]).part
        print(f"{name:26s} {part:5s} batch {task.optim.batch_size:3d}: {1 / sec:6.2f} steps/s "
              f"({sec * 1000:6.1f} ms/step); {n} steps ≈ {sec * n / 60:5.1f} min")
    print(f"all VQ-VAEs + face regressor at the preset's steps ≈ {total / 60:.1f} min")


if __name__ == "__main__":
    main()
