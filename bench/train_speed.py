"""Training speed of a preset on this CPU: VQ-VAE (per part), face regressor, chain transformer.

    python bench/train_speed.py [--config default] [--steps 30] [--transformer-steps 5]
                                [--threads N] [--only vq,face,transformer]

Times full optimiser steps (batch from the dataset, forward, backward, AdamW) after a few
warm-up steps, and projects the preset's step counts to wall time. VQ-VAEs and the face
regressor train on toy clips; the transformer on random token clips of the preset's shape
(speed does not depend on the codes), with the feature width of the preset's features.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch.utils.data import default_collate

from dyadbot.audio import FeatureConfig
from dyadbot.modelformat.parts import VQ_STREAMS, stream
from dyadbot.training.config import load_config
from dyadbot.training.loop import lr_lambda, seed_everything
from dyadbot.training.toy import toy_clips
from dyadbot.training.train_face import face_task
from dyadbot.training.train_transformer import TokenClip, chain_config, token_task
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
    args = ap.parse_args()
    only = set(args.only.split(","))
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    print(f"config {cfg.preset}: torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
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
        sec = time_task(task, timed, warmup=2)
        total += sec * n
        print(f"{name:26s} {part:6s} batch {task.optim.batch_size:3d}: {1 / sec:6.2f} steps/s "
              f"({sec * 1000:7.1f} ms/step); {n} steps ≈ {sec * n / 60:5.1f} min", flush=True)
    print(f"all of the above at the preset's steps ≈ {total / 60:.1f} min")


if __name__ == "__main__":
    main()
