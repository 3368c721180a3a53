"""Chain transformer step latency: onnxruntime (fp32 and int8) vs torch eager, per preset.

Weights are untrained (random init): latency does not depend on them. For each preset the
KV-cache step graph is exported and one window is generated token by token (past length
0 .. block-1); we report per-token p50/p99 and the time of one window step (5 tokens = 4
motion frames = 133 ms of motion) as a multiple of real time.

    .venv/bin/python bench/transformer_step.py [--presets default paper] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from dyadbot.audio import FeatureConfig
from dyadbot.training.config import preset
from dyadbot.training.export_transformer import export_step, quantize_int8
from dyadbot.training.train_transformer import chain_config
from dyadbot.training.transformer import ChainGenerator


def feature_dim(names) -> int:
    widths = FeatureConfig().widths()
    return sum(widths[n] for n in names)


def sweep(run_one, n_tokens: int, repeats: int) -> np.ndarray:
    times = []
    for _ in range(repeats):
        state = None
        for p in range(n_tokens):
            t0 = time.perf_counter()
            state = run_one(p, state)
            times.append(time.perf_counter() - t0)
    return np.asarray(times[n_tokens // 10:])  # drop a little warm-up


def bench_preset(name: str, threads: int, repeats: int, out: Path) -> None:
    cfg = preset(name)
    mcfg = chain_config(cfg, feature_dim(cfg.transformer.features), 8)
    torch.manual_seed(0)
    net = ChainGenerator(mcfg).eval().stages[0]
    c = mcfg
    n = net.block_tokens
    path = export_step(net, out / f"{name}.onnx")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    shape = (c.n_layers, 1, c.n_heads, 0, c.head_dim)
    cond = np.zeros((1, 1, c.d_model), np.float32)

    def ort_runner(sess):
        def one(p, state):
            pk, pv = state or (np.zeros(shape, np.float32), np.zeros(shape, np.float32))
            _, pk, pv = sess.run(None, {"tokens": np.array([[p % c.vocab_size]], np.int64),
                                        "position": np.array(p, np.int64), "cond": cond,
                                        "past_keys": pk, "past_values": pv})
            return pk, pv
        return one

    def torch_one(p, state):
        with torch.no_grad():
            pk, pv = state or net.empty_cache(1)
            _, pk, pv = net.step(torch.tensor([[p % c.vocab_size]]), torch.tensor(p),
                                 torch.from_numpy(cond), pk, pv)
        return pk, pv

    params = sum(p.numel() for p in net.parameters()) / 1e6
    print(f"\n{name}: d={c.d_model} layers={c.n_layers} heads={c.n_heads} "
          f"block={n} tokens ({c.block_steps} steps) vocab={c.vocab_size} "
          f"params={params:.1f} M  graph={path.stat().st_size / 1e6:.1f} MB")
    runners = {"onnxruntime fp32": ort_runner(ort.InferenceSession(str(path), opts)),
               "torch eager": torch_one}
    q = quantize_int8(path, out / f"{name}.int8.onnx")
    runners["onnxruntime int8"] = ort_runner(ort.InferenceSession(str(q), opts))
    print(f"  {'':18s} {'token p50':>10s} {'token p99':>10s} {'step (5 tok)':>13s} {'× real time':>12s}")
    for label, fn in runners.items():
        t = sweep(fn, n, repeats)
        p50, p99 = np.percentile(t, 50) * 1e3, np.percentile(t, 99) * 1e3
        step_ms = 5 * t.mean() * 1e3
        rt = (4 / 30) / (5 * t.mean())
        print(f"  {label:18s} {p50:8.2f}ms {p99:8.2f}ms {step_ms:11.2f}ms {rt:11.1f}×")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["default", "paper"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"untrained weights; {args.threads} thread(s); torch {torch.__version__}, "
          f"onnxruntime {ort.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.presets:
            bench_preset(name, args.threads, args.repeats, Path(tmp))


if __name__ == "__main__":
    main()
