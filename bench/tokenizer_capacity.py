"""How far one code a step can carry a stream: a VQ-VAE's held-out error against linear codes.

    python bench/tokenizer_capacity.py --vq RUNS_DIR --data CORPUS [--stream speaker_body ...]
                                       [--window-ks 9,16,32,64]

For each trained VQ-VAE run (`dyadbot train vq` output folders under RUNS_DIR) this rebuilds
the run's own train/validation split of CORPUS and prints its validation reconstruction error
against the mean-pose baseline (L1 in normalised units, exactly the `val_ratio` the trainer
logs; issue target <= 0.25), next to a linear reference: PCA of the same normalised
features over one code's window (`vq.window` frames), fitted on the training windows and
keeping k components. A k-component linear code carries k real numbers a step where the
VQ-VAE carries log2(codebook) bits, so the k at which PCA reaches the target says how much
a step's code must hold. Needs the `train` extra (torch).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _windows(clips, segments, stream: str, n_expr: int, seq_len: int) -> np.ndarray:
    from dyadbot.training.data import stream_windows

    arrays, windows = stream_windows(clips, segments, stream, n_expr, seq_len, seq_len)
    return np.stack([arrays[s][a - segments[s].start: a - segments[s].start + seq_len]
                     for s, a in windows]).astype(np.float32)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vq", required=True, type=Path, help="folder of `dyadbot train vq` runs")
    ap.add_argument("--data", required=True, type=Path, help="the corpus the runs trained on")
    ap.add_argument("--stream", action="append", help="stream(s) to measure (default: all found)")
    ap.add_argument("--window-ks", default="9,16,32,64", help="PCA sizes per code window")
    args = ap.parse_args()
    import torch

    from dyadbot.training.config import TrainConfig
    from dyadbot.training.data import split_clips
    from dyadbot.training.sources import read_clips
    from dyadbot.training.train_vqvae import load_vqvae

    ks = [int(k) for k in args.window_ks.split(",")]
    runs = sorted(p for p in args.vq.iterdir() if (p / "meta.json").exists())
    if args.stream:
        runs = [p for p in runs if p.name in args.stream]
    clips = list(read_clips(args.data))
    print(f"{args.data}: L1 / mean-pose L1 on each run's validation windows (normalised units)")
    for run in runs:
        model, ck = load_vqvae(run)
        cfg = TrainConfig.from_dict(ck.meta["config"], str(ck.path))
        split = split_clips(clips, cfg.val_fraction, cfg.seed)
        v, stream = cfg.vq, run.name
        tr = _windows(clips, split.train, stream, cfg.n_expr, v.seq_len)
        va = _windows(clips, split.val, stream, cfg.n_expr, v.seq_len)
        mu, sd = model.mean.numpy(), model.std.numpy()
        with torch.no_grad():
            rec = model(torch.from_numpy(va)).recon.numpy()
        trn, van, recn = (tr - mu) / sd, (va - mu) / sd, (rec - mu) / sd
        base = float(np.abs(van).mean())
        bits = np.log2(v.codebook_size)
        line = [f"{stream:16s} VQ {v.codebook_size} codes ({bits:.0f} bits / {v.window} frames): "
                f"{np.abs(recn - van).mean() / base:.3f}"]
        d, w = va.shape[-1], v.window
        xt, xv = trn.reshape(-1, w * d), van.reshape(-1, w * d)
        centre = xt.mean(0)
        _, _, vt = np.linalg.svd(xt - centre, full_matrices=False)
        for k in ks:
            p = vt[:k]
            lin = (xv - centre) @ p.T @ p + centre
            line.append(f"PCA k={k} {np.abs(lin - xv).mean() / base:.3f}")
        print("  " + " | ".join(line) + f"  ({len(va)} val windows)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
