"""How many bits a step a tokenizer needs: quantised window codes of a stream, measured.

    python bench/tokenizer_bits.py --data CORPUS [--stream speaker_body] [--steps 3000]
                                   [--fsq 32x7,64x5,64x7] [--rvq 8] [--plain] [--overlap]

Each variant is a window-linear autoencoder (one linear map of a code window's `vq.window`
frames to a latent and one back, the shape of a PCA code) trained with the VQ-VAE trainer's
loss (L1 + velocity L1 in normalised units, the neck and head weighted `vq.head_weight`) on
the training split of CORPUS, then scored on its validation windows as the trainer scores a
tokenizer: L1 / mean-pose L1 (issue 10's target <= 0.25). The latent is quantised by
- `--fsq DxL`: finite scalar quantisation, D dimensions of L levels each (D·log2 L bits);
- `--rvq N`: a residual EMA quantiser of N 512-code levels (9 bits each; the score is given
  for the first 1..N levels);
- `--plain`: not at all (what the autoencoder itself allows).
With `--overlap` the decoder spans two windows (a transposed conv of kernel 2·window, stride
window), so each frame is decoded from its own step's code and a neighbour's and step
boundaries need not jump; without it each window is decoded alone. Beside each score:
"boundary", the velocity error across step boundaries over the velocity error within steps
(1 = boundaries no worse; a decoder that jumps at them gives more).
Needs the `train` extra (torch). The figures are in docs/decisions.md, decision 23.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from tokenizer_capacity import _windows  # the validation windows, as that bench cuts them


def _model(dim: int, window: int, latent: int, fsq: int, rvq: int, overlap: bool = False):
    import torch
    from torch import nn

    from dyadbot.training.quantizer import EMAQuantizer, FSQuantizer

    class WindowCode(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = nn.Conv1d(dim, latent, window, stride=window)
            self.dec = (nn.ConvTranspose1d(latent, dim, 2 * window, stride=window, padding=window // 2)
                        if overlap else nn.ConvTranspose1d(latent, dim, window, stride=window))
            self.levels = nn.ModuleList(EMAQuantizer(512, latent) for _ in range(rvq))
            self.fsq = FSQuantizer(latent, fsq) if fsq else None

        def forward(self, x, upto=None):  # (B, D, T) normalised → (B, D, T), commitment
            z = self.enc(x)
            if self.fsq is not None:
                return self.dec(self.fsq(z).quantized), 0.0
            rest, total, commit = z, torch.zeros_like(z), 0.0
            for q in self.levels[:upto]:
                out = q(rest)
                hard = out.quantized.detach()
                total, rest, commit = total + hard, rest - hard, commit + out.commit_loss
            return self.dec(z + (total - z).detach() if rvq else z), commit

    return WindowCode()


def _train_and_score(name, model, train, val, weights, steps, seed, levels=None,
                     window: int = 4) -> str:
    import torch

    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 1e-3, total_steps=steps, pct_start=0.02)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        x = train[torch.randint(0, len(train), (32,), generator=gen)]
        y, commit = model(x.transpose(1, 2))
        y = y.transpose(1, 2)
        rec = ((y - x).abs() * weights).mean()
        vel = (((y[:, 1:] - y[:, :-1]) - (x[:, 1:] - x[:, :-1])).abs() * weights).mean()
        opt.zero_grad()
        (rec + vel + 0.25 * commit).backward()
        opt.step()
        sched.step()
    model.eval()
    scores = []
    with torch.no_grad():
        for k in levels or [None]:
            y = model(val.transpose(1, 2), upto=k)[0].transpose(1, 2)
            scores.append(float((y - val).abs().mean() / val.abs().mean()))
        dv = ((y[:, 1:] - y[:, :-1]) - (val[:, 1:] - val[:, :-1])).abs().mean(dim=(0, 2))
        across = (torch.arange(dv.numel()) + 1) % window == 0  # frame pairs across a boundary
        boundary = float(dv[across].mean() / dv[~across].mean())
    took = time.perf_counter() - t0
    return (f"  {name:34s} " + " ".join(f"{s:.3f}" for s in scores)
            + f"   boundary {boundary:.2f}   ({took:.0f} s)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path, help="a corpus folder")
    ap.add_argument("--stream", default="speaker_body")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--fsq", default="32x7,64x5,64x7", help="DxL list ('' for none)")
    ap.add_argument("--rvq", type=int, default=0, help="levels of a residual quantiser (0: none)")
    ap.add_argument("--plain", action="store_true", help="also the unquantised autoencoder")
    ap.add_argument("--overlap", action="store_true",
                    help="decoders spanning two windows (smooth step boundaries)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    import torch

    from dyadbot.modelformat.parts import stream as stream_of
    from dyadbot.training.config import load_config
    from dyadbot.training.data import split_clips
    from dyadbot.training.sources import read_clips
    from dyadbot.training.train_vqvae import loss_weights

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = load_config("default")
        v, part = cfg.vq, stream_of(args.stream).part
        clips = list(read_clips(args.data))
        split = split_clips(clips, cfg.val_fraction, cfg.seed)
        tr = _windows(clips, split.train, args.stream, cfg.n_expr, v.seq_len)
        va = _windows(clips, split.val, args.stream, cfg.n_expr, v.seq_len)[:512]
        flat = tr.reshape(-1, tr.shape[-1])
        mu, sd = flat.mean(0), flat.std(0) + 1e-6
        train, val = torch.from_numpy((tr - mu) / sd), torch.from_numpy((va - mu) / sd)
        w = torch.tensor(loss_weights(part, cfg.n_expr, v.head_weight), dtype=torch.float32)
        weights, dim = w / w.mean(), tr.shape[-1]
        kind = "overlapping decoder" if args.overlap else "each window decoded alone"
        print(f"{args.data} {args.stream}: window-linear codes of {v.window} frames ({kind}), {args.steps} "
              f"steps; L1 / mean-pose L1 on {len(va)} validation windows")
        variants = []
        if args.plain:
            variants.append(("no quantiser, 64 dims", 64, 0, 0, None))
        for item in filter(None, args.fsq.split(",")):
            d, lv = (int(x) for x in item.lower().split("x"))
            variants.append((f"FSQ {d}x{lv} ({d * math.log2(lv):.0f} bits)", d, lv, 0, None))
        if args.rvq:
            variants.append((f"RVQ {args.rvq}x512 ({9 * args.rvq} bits), levels 1..{args.rvq}",
                             64, 0, args.rvq, list(range(1, args.rvq + 1))))
        for name, latent, fsq, rvq, levels in variants:
            torch.manual_seed(args.seed)
            model = _model(dim, v.window, latent, fsq, rvq, args.overlap)
            print(_train_and_score(name, model, train, val, weights, args.steps, args.seed, levels,
                                   v.window), flush=True)
    finally:
        torch.set_num_threads(threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
