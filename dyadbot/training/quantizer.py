"""Quantisers of a VQ-VAE's latent: the EMA vector quantiser (one code a step) and finite
scalar quantisation (`FSQuantizer`, one small number per latent dimension a step).

EMA vector quantiser, with dead-code reset and codebook-usage statistics.

Codes are the nearest codebook rows (L2). The codebook is not learned by gradient: it is the
exponential moving average (decay ~0.99) of the encoder outputs assigned to each code, with
Laplace smoothing of the counts. A code that no encoder output picked for `dead_after`
consecutive training steps is re-initialised from a random encoder output of the current
batch. The codebook starts from random encoder outputs of the first training batch. The
encoder gets a commitment loss β·‖z - sg(q)‖² and the straight-through gradient.

Under DDP the per-step counts and sums are all-reduced and resets are broadcast from rank 0,
so every replica keeps the same codebook. Everything lives in buffers, so `state_dict()`
(and a checkpoint) holds the whole EMA state.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn


@dataclass
class QuantOut:
    quantized: torch.Tensor  # (B, C, N) straight-through output
    indices: torch.Tensor  # (B, N) int64
    commit_loss: torch.Tensor  # scalar
    perplexity: torch.Tensor  # scalar, of this batch's code histogram
    used_fraction: torch.Tensor  # scalar, share of codes picked in this batch
    resets: int  # codes re-initialised in this step


class EMAQuantizer(nn.Module):
    def __init__(self, codebook_size: int, code_dim: int, decay: float = 0.99,
                 dead_after: int = 100, eps: float = 1e-5):
        super().__init__()
        self.codebook_size, self.code_dim = codebook_size, code_dim
        self.decay, self.dead_after, self.eps = decay, dead_after, eps
        self.register_buffer("codebook", torch.randn(codebook_size, code_dim) * 0.1)
        self.register_buffer("ema_count", torch.ones(codebook_size))
        self.register_buffer("ema_sum", self.codebook.clone())
        self.register_buffer("unused_steps", torch.zeros(codebook_size, dtype=torch.long))
        self.register_buffer("total_resets", torch.zeros((), dtype=torch.long))
        self.register_buffer("initialised", torch.zeros((), dtype=torch.bool))

    def distances(self, flat: torch.Tensor) -> torch.Tensor:
        """(M, K) squared distances of each row of (M, C) to every code."""
        return (flat.pow(2).sum(1, keepdim=True) - 2 * flat @ self.codebook.t()
                + self.codebook.pow(2).sum(1)[None, :])

    def nearest(self, flat: torch.Tensor) -> torch.Tensor:
        """Index of the nearest code for each row of (M, C)."""
        return self.distances(flat).argmin(dim=1)

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """(B, N) indices → (B, C, N) code vectors."""
        return F.embedding(indices, self.codebook).permute(0, 2, 1)

    def forward(self, z: torch.Tensor) -> QuantOut:
        if torch.is_autocast_enabled(z.device.type):  # mixed precision (loop.py, --precision)
            # nearest codes, EMA sums and the commitment loss in float32: bf16 distances
            # would pick wrong codes, and the float32 buffers cannot add 16-bit sums
            with torch.autocast(z.device.type, enabled=False):
                return self._quantize(z.float())
        return self._quantize(z)

    def _quantize(self, z: torch.Tensor) -> QuantOut:
        b, c, n = z.shape
        flat = z.permute(0, 2, 1).reshape(-1, c)
        resets = 0
        if self.training and not bool(self.initialised):
            self._initialise(flat.detach())
        idx = self.nearest(flat.detach())
        counts = torch.bincount(idx, minlength=self.codebook_size).to(flat.dtype)
        q = self.codebook[idx]
        if self.training:
            resets = self._update(flat.detach(), idx, counts)
        commit = F.mse_loss(flat, q.detach())
        q_st = flat + (q - flat).detach()
        p = counts / counts.sum().clamp_min(1)
        perplexity = torch.exp(-(p * torch.log(p.clamp_min(1e-10))).sum())
        return QuantOut(q_st.reshape(b, n, c).permute(0, 2, 1), idx.reshape(b, n), commit,
                        perplexity.detach(), (counts > 0).float().mean(), resets)

    @torch.no_grad()
    def _initialise(self, flat: torch.Tensor) -> None:
        pick = flat[torch.randint(0, flat.shape[0], (self.codebook_size,), device=flat.device)]
        pick = _broadcast(pick)
        self.codebook.copy_(pick)
        self.ema_sum.copy_(pick)
        self.ema_count.fill_(1.0)
        self.initialised.fill_(True)

    @torch.no_grad()
    def _update(self, flat: torch.Tensor, idx: torch.Tensor, counts: torch.Tensor) -> int:
        sums = torch.zeros_like(self.ema_sum).index_add_(0, idx, flat)
        counts = counts.clone()
        if _distributed():
            dist.all_reduce(counts)
            dist.all_reduce(sums)
        self.ema_count.mul_(self.decay).add_(counts, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(sums, alpha=1 - self.decay)
        total = self.ema_count.sum()
        smoothed = (self.ema_count + self.eps) / (total + self.codebook_size * self.eps) * total
        self.codebook.copy_(self.ema_sum / smoothed[:, None])
        self.unused_steps.add_(1).masked_fill_(counts > 0, 0)
        dead = self.unused_steps >= self.dead_after
        n_dead = int(dead.sum())
        if n_dead:
            pick = _broadcast(flat[torch.randint(0, flat.shape[0], (n_dead,), device=flat.device)])
            self.codebook[dead] = pick
            self.ema_sum[dead] = pick
            self.ema_count[dead] = 1.0
            self.unused_steps[dead] = 0
            self.total_resets.add_(n_dead)
        return n_dead


def _distributed() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def _broadcast(t: torch.Tensor) -> torch.Tensor:
    if _distributed():
        t = t.contiguous()
        dist.broadcast(t, src=0)
    return t


class FSQuantizer(nn.Module):
    """Finite scalar quantisation (Mentzer et al., 2023): each latent dimension is squashed
    by tanh to (−1, 1) and rounded to one of `levels` evenly spaced values (odd, so 0 is
    one), with the straight-through gradient. No codebook to learn, none to die: a step's
    code is `dim` level indices in [0, levels). The same interface as EMAQuantizer, except
    that indices carry a last axis of `dim`."""

    def __init__(self, dim: int, levels: int):
        super().__init__()
        if levels < 3 or levels % 2 == 0:
            raise ValueError(f"FSQ levels must be odd and >= 3, got {levels}")
        self.code_dim, self.levels, self.half = dim, levels, (levels - 1) / 2

    def nearest(self, flat: torch.Tensor) -> torch.Tensor:
        """(M, C) latents → (M, C) int64 level indices."""
        return (torch.round(torch.tanh(flat) * self.half) + self.half).long()

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """(B, N, C) level indices → (B, C, N) quantised latents in [−1, 1]."""
        return ((indices.to(torch.float32) - self.half) / self.half).permute(0, 2, 1)

    def forward(self, z: torch.Tensor) -> QuantOut:
        b, c, n = z.shape
        t = torch.tanh(z.float()) * self.half
        hard = torch.round(t)
        q = (t + (hard - t).detach()) / self.half  # straight through the rounding
        idx = (hard + self.half).long().permute(0, 2, 1)  # (B, N, C)
        counts = F.one_hot(idx.reshape(-1, c), self.levels).sum(0).to(torch.float32)  # (C, L)
        p = counts / counts.sum(1, keepdim=True).clamp_min(1)
        perplexity = torch.exp(-(p * torch.log(p.clamp_min(1e-10))).sum(1)).mean()
        return QuantOut(q.to(z.dtype), idx, z.new_zeros(()), perplexity.detach(),
                        (counts > 0).float().mean(), 0)
