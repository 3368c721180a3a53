"""FLOPs of one chain-transformer training step per preset, and what that means on a GPU.

    python bench/train_flops.py [--presets default paper] [--mfu 0.3]

Two counts of one optimiser step (forward + backward, batch × block tokens):

- the estimate: 6 · N · tokens for the weight matmuls (N = the parameters every token
  goes through: the blocks' linear layers and the output head; 2 per parameter and token
  forward, 4 backward) plus 12 · layers · block · d_model per token for attention (QKᵀ
  and AV, forward 4·T·d, ×3 with backward; the full T×T scores are computed, masked or
  not); embeddings cost no multiply-adds and the audio/style encoders run per frame, so
  they are left out of it;
- the count: torch.utils.flop_counter over a real forward and backward of one window
  (batch 1, scaled by the batch; every matmul, convolution and the encoders included).

The expected GPU speed is peak dense bf16 × an assumed model FLOP utilisation (MFU) over the
counted FLOPs. It is an estimate, not a measurement: nothing here runs on a GPU. Figures
are printed, never checked.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import torch
from torch.utils.flop_counter import FlopCounterMode

from dyadbot.audio import FeatureConfig
from dyadbot.training.config import TrainConfig, preset
from dyadbot.training.train_transformer import chain_config
from dyadbot.training.transformer import ChainGenerator, stream_loss

# peak dense (no sparsity) bf16 tensor-core FLOP/s, from NVIDIA's data sheets
PEAK_BF16 = {"A100 (SXM/PCIe)": 312e12, "H100 SXM": 989e12, "H100 PCIe": 756e12}
N_IDENTITIES = 8  # identity embeddings: rows only, no FLOPs
# a step of eager PyTorch launches some hundreds of kernels, each with microseconds of
# host overhead, and the loop reads its metrics back every step: a few ms whatever the FLOPs
OVERHEAD_FLOOR_S = 0.005


@dataclass(frozen=True)
class StepFlops:
    preset: str
    params: int  # every parameter of the model
    matmul_params: int  # N of 6·N·tokens: blocks' linear layers and the head
    tokens: int  # per step: batch × block tokens
    estimate: float  # 6·N·tokens + attention
    counted: float  # flop_counter, forward + backward


def build(cfg: TrainConfig) -> ChainGenerator:
    """The preset's chain transformer with the default features (untrained)."""
    widths = FeatureConfig().widths()
    feat = sum(widths[n] for n in cfg.transformer.features)
    return ChainGenerator(chain_config(cfg, feat, N_IDENTITIES))


def matmul_params(model: ChainGenerator) -> int:
    """Parameters of the linear layers every token passes: the blocks and the output head."""
    n = 0
    for stage in model.stages:
        for m in [*stage.blocks.modules(), stage.head]:
            if isinstance(m, torch.nn.Linear):
                n += m.weight.numel() + (m.bias.numel() if m.bias is not None else 0)
    return n


def stage_tokens(model: ChainGenerator) -> list[int]:
    """Tokens per window of each stage (one stage but for the `split` ablation)."""
    return [stage.block_tokens for stage in model.stages]


def estimate(cfg: TrainConfig, model: ChainGenerator) -> float:
    """6·N·tokens + 12·layers·T·d per token, per training step (module docstring)."""
    t, b = cfg.transformer, cfg.transformer.optim.batch_size
    tokens = b * sum(stage_tokens(model))
    attention = b * sum(12 * t.n_layers * n * t.d_model * n for n in stage_tokens(model))
    return 6 * matmul_params(model) * tokens + attention


def counted(cfg: TrainConfig, model: ChainGenerator) -> float:
    """flop_counter's forward + backward FLOPs of one window, times the batch size."""
    c = model.cfg
    steps = c.block_steps
    frames = steps * c.condition.window
    g = torch.Generator().manual_seed(0)
    codes = torch.stack([torch.randint(0, k, (1, steps), generator=g) for k in c.codebook_sizes], -1)
    features = torch.randn(1, frames, c.condition.feature_dim, generator=g)
    mel = torch.randn(1, frames, c.condition.n_mels, generator=g)
    ids = torch.tensor([1]), torch.tensor([2])
    with FlopCounterMode(display=False) as fc:
        logits = model(codes, features, *ids, mel)
        stream_loss(logits, codes)[0].backward()
    return float(fc.get_total_flops()) * cfg.transformer.optim.batch_size


def step_flops(name: str) -> StepFlops:
    cfg = preset(name)
    torch.manual_seed(0)
    model = build(cfg).train()
    n_tok = cfg.transformer.optim.batch_size * sum(stage_tokens(model))
    return StepFlops(name, sum(p.numel() for p in model.parameters()), matmul_params(model),
                     n_tok, estimate(cfg, model), counted(cfg, model))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["default", "paper"])
    ap.add_argument("--mfu", type=float, default=0.3,
                    help="assumed model FLOP utilisation of the GPU (default 0.3)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for name in args.presets:
        f = step_flops(name)
        cfg = preset(name)
        t = cfg.transformer
        print(f"\n{name}: d={t.d_model} layers={t.n_layers} heads={t.n_heads} block={t.block_size} "
              f"batch={t.optim.batch_size} steps={t.optim.steps}")
        print(f"  parameters {f.params / 1e6:.2f} M, of them {f.matmul_params / 1e6:.2f} M in the "
              f"blocks and head; {f.tokens} tokens per step")
        print(f"  FLOPs per step: estimate {f.estimate / 1e12:.3f} T (6·N·tokens "
              f"{6 * f.matmul_params * f.tokens / 1e12:.3f} T + attention), counted "
              f"{f.counted / 1e12:.3f} T")
        for gpu, peak in PEAK_BF16.items():
            rate = peak * args.mfu / f.counted
            print(f"  {gpu:16s} bf16 at {args.mfu:.0%} MFU: {rate:7.1f} steps/s "
                  f"({1e3 / rate:6.2f} ms/step), {t.optim.steps} steps ≈ "
                  f"{_duration(t.optim.steps / rate)} (estimate, not measured)")
            if 1 / rate < OVERHEAD_FLOOR_S:
                print(f"  {'':16s} below ~{OVERHEAD_FLOOR_S * 1e3:.0f} ms per step eager PyTorch's "
                      "per-operation overhead, not FLOPs, sets the pace: an upper bound")


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.2f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


if __name__ == "__main__":
    main()
