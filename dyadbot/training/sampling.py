"""Reference sampler in torch: the chain schedule stepped through the KV cache.

This is the schedule the onnxruntime runtime follows (docs/chain-transformer.md): for each
step t, for each stage, for each slot k, feed the slot's content token at position
t·n_slots + k with step t's conditioning, then draw every target stream of that slot from
its slice of the logits. Tests use it to check the cache against the full forward pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dyadbot.training import mixture
from dyadbot.training.transformer import N_STREAMS, ChainGenerator, ChainTransformer


@dataclass(frozen=True)
class SamplingConfig:
    """temperature 0 means greedy; top_k 0 means the whole codebook."""

    temperature: float = 1.0
    top_k: int = 0
    seed: int = 0


def draw(logits: torch.Tensor, cfg: SamplingConfig, gen: torch.Generator) -> torch.Tensor:
    """(B, K) logits → (B,) codes by temperature / top-k sampling; (B, D, L) logits of
    vector codes → (B, D) level indices, each number drawn on its own."""
    if logits.dim() == 3:
        b, d, k = logits.shape
        return draw(logits.reshape(b * d, k), cfg, gen).reshape(b, d)
    if cfg.temperature <= 0:
        return logits.argmax(dim=-1)
    return torch.multinomial(_tempered(logits, cfg).softmax(dim=-1), 1, generator=gen)[:, 0]


def _tempered(logits: torch.Tensor, cfg: SamplingConfig) -> torch.Tensor:
    """Logits / temperature, everything below the k-th largest of each row masked (top-k)."""
    z = logits / cfg.temperature
    if 0 < cfg.top_k < z.shape[-1]:
        kth = z.topk(cfg.top_k, dim=-1).values[..., -1:]
        z = z.masked_fill(z < kth, float("-inf"))
    return z


def draw_at(logits: torch.Tensor, cfg: SamplingConfig, uniform: torch.Tensor) -> torch.Tensor:
    """(B, D, L) logits of vector codes and (B, D) uniforms (the copula's, decision 27) →
    (B, D) level indices: each number the level where its cumulative probability (after
    temperature and top-k) passes its uniform."""
    if cfg.temperature <= 0:
        return logits.argmax(dim=-1)
    z = _tempered(logits.double(), cfg)
    cdf = (z - z.amax(dim=-1, keepdim=True)).exp().cumsum(dim=-1)
    hit = (cdf <= uniform.double().unsqueeze(-1) * cdf[..., -1:]).sum(dim=-1)
    return hit.clamp_max(z.shape[-1] - 1)


def pick_component(packed: torch.Tensor, dims: int, cfg: SamplingConfig,
                   gen: torch.Generator) -> torch.Tensor:
    """(B, K, 1 + D·L) packed mixture logits (decision 32) → (B, D, L) the number logits of
    one component each, picked from the mixture logits at the temperature (greedy: the
    likeliest)."""
    weights, comps = mixture.split(packed, dims)
    if cfg.temperature <= 0:
        k = weights.argmax(dim=-1)
    else:
        k = torch.multinomial((weights / cfg.temperature).softmax(dim=-1), 1, generator=gen)[:, 0]
    return comps[torch.arange(comps.shape[0]), k]


def _content(net: ChainTransformer, codes: torch.Tensor, t: int, k: int) -> torch.Tensor:
    slot = net.layout.slots[k]
    rest = codes.shape[3:]  # () or (D,) with vector codes
    if t - slot.lag < 0:
        return torch.full((codes.shape[0], 1, *rest), net.cfg.bos_id, dtype=torch.long)
    code = codes[:, t - slot.lag, slot.content:slot.content + 1]
    return code if net.cfg.vector else code + net.cfg.offsets[slot.content]


@torch.no_grad()
def run_schedule(model: ChainGenerator, cond: torch.Tensor, codes: torch.Tensor | None = None,
                 given: tuple[int, ...] = (), cfg: SamplingConfig | None = None):
    """Step the cache over cond's T steps; returns (codes (B,T,5), {stream: (B,T,K) logits});
    with vector codes (B,T,5,D) and (B,T,D,L); with a mixture head (B,T,K,1+D·L) packed.

    Streams in `given` (or all, when `codes` is given and `given` is empty) are teacher-forced
    from `codes`; the others are sampled. With `codes` and no `given`, every stream is forced
    and the logits are the cache's version of the full forward pass.
    """
    cfg = cfg or SamplingConfig()
    b, t_steps, _ = cond.shape
    forced = set(given) if given or codes is None else set(range(N_STREAMS))
    c = model.cfg
    rest = (c.code_dims,) if c.vector else ()
    out = torch.zeros(b, t_steps, N_STREAMS, *rest, dtype=torch.long)
    if codes is not None:
        out[:, :, sorted(forced)] = codes[:, :t_steps, sorted(forced)]
    gen = torch.Generator().manual_seed(cfg.seed)
    caches = [net.empty_cache(b) for net in model.stages]
    logits: dict[int, list[torch.Tensor]] = {}
    for t in range(t_steps):
        prior = uniform = None
        if c.code_copula and cfg.temperature > 0:  # one correlated uniform per number
            uniform = model.copula_uniform(torch.randn(b, N_STREAMS, c.code_dims,
                                                       generator=gen))
        if c.code_prior:  # the transition logits from the previous step's codes (or BOS)
            prev = out[:, t - 1] if t else torch.full_like(out[:, 0], c.bos_id)
            prior = model.prior_logits(prev)
        for i, net in enumerate(model.stages):
            pk, pv = caches[i]
            for k, slot in enumerate(net.layout.slots):
                pos = torch.tensor(t * net.layout.n_slots + k)
                lg, pk, pv = net.step(_content(net, out, t, k), pos, cond[:, t:t + 1], pk, pv)
                for s in slot.targets:
                    off, size = net.cfg.offsets[s], net.cfg.widths[s]
                    row = lg[:, 0, off:off + size]
                    if c.mixture:
                        row = row.reshape(b, c.code_mixture, -1)
                        if prior is not None:
                            row = mixture.with_prior(row, prior[:, s], c.code_dims)
                    elif c.vector:
                        row = row.reshape(b, c.code_dims, -1)
                        if prior is not None:
                            row = row + prior[:, s]
                    logits.setdefault(s, []).append(row)
                    if s not in forced:
                        numbers = pick_component(row, c.code_dims, cfg, gen) if c.mixture else row
                        out[:, t, s] = (draw(numbers, cfg, gen) if uniform is None
                                        else draw_at(numbers, cfg, uniform[:, s]))
            caches[i] = (pk, pv)
    return out, {s: torch.stack(v, dim=1) for s, v in logits.items()}
