"""Mixture heads for vector codes (decision 32): a step's D numbers from one of K components.

With one factorised distribution per number (decision 26), a step whose numbers could go
two ways — a listener nodding or holding still — draws each number on its own and lands
between the two: half a nod that does not come back. A mixture head gives each stream K
factorised components and K mixture logits; a step first picks one component (which way),
then draws every number from that component's own distributions.

A stream's logits are packed as (..., K, 1 + D·L): per component its mixture logit, then
its D × L number logits. These functions are the one place that layout is read.
"""

from __future__ import annotations

import torch


def split(packed: torch.Tensor, dims: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., K, 1 + D·L) → mixture logits (..., K) and component logits (..., K, D, L)."""
    weights = packed[..., 0]
    comps = packed[..., 1:]
    return weights, comps.reshape(*comps.shape[:-1], dims, comps.shape[-1] // dims)


def pack(weights: torch.Tensor, comps: torch.Tensor) -> torch.Tensor:
    """The inverse of `split`."""
    flat = comps.reshape(*comps.shape[:-2], -1)
    return torch.cat([weights.unsqueeze(-1), flat], dim=-1)


def with_prior(packed: torch.Tensor, prior: torch.Tensor, dims: int) -> torch.Tensor:
    """Add (..., D, L) transition-prior logits to every component's number logits."""
    weights, comps = split(packed, dims)
    return pack(weights, comps + prior.unsqueeze(-3))


def component_log_likelihood(packed: torch.Tensor, levels: torch.Tensor,
                             dims: int) -> torch.Tensor:
    """(..., K, 1 + D·L) and (..., D) true levels → (..., K): log π_k + Σ_d log p_k(level_d)."""
    weights, comps = split(packed, dims)
    at = levels.unsqueeze(-2).unsqueeze(-1).expand(*comps.shape[:-1], 1)
    per_number = comps.log_softmax(dim=-1).gather(-1, at).squeeze(-1)  # (..., K, D)
    return weights.log_softmax(dim=-1) + per_number.sum(dim=-1)


def nll_per_number(packed: torch.Tensor, levels: torch.Tensor, dims: int) -> torch.Tensor:
    """(...,) negative log-likelihood of each step's code under the mixture, divided by D so
    it reads on the scale of a factorised head's per-number cross-entropy."""
    return -torch.logsumexp(component_log_likelihood(packed, levels, dims), dim=-1) / dims


def responsible(packed: torch.Tensor, levels: torch.Tensor, dims: int) -> torch.Tensor:
    """(..., K, D, L) number logits of the component likeliest to have made each code."""
    best = component_log_likelihood(packed, levels, dims).argmax(dim=-1)  # (...,)
    _, comps = split(packed, dims)
    at = best[..., None, None, None].expand(*comps.shape[:-3], 1, *comps.shape[-2:])
    return comps.gather(-3, at).squeeze(-3)


def marginal_logits(packed: torch.Tensor, dims: int) -> torch.Tensor:
    """(..., D, L) log of each number's marginal Σ_k π_k p_k(level): its likeliest level is
    the mixture's top-1 guess for that number."""
    weights, comps = split(packed, dims)
    logp = weights.log_softmax(dim=-1)[..., None, None] + comps.log_softmax(dim=-1)
    return torch.logsumexp(logp, dim=-3)
