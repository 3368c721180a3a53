"""The Gaussian copula of a vector-code model's numbers (decision 27).

A vector-code step is 64 numbers per stream, and the chain's heads give each its own
distribution (factorised, decision 26). Drawn one by one, their errors are independent,
and the decoder sums 64 independent small walks into drift. The model's real errors are
not independent: where the numbers of a nod move, they move together. This module measures
that: for every true level of held-out (or training) windows it takes the randomised
probability-integral transform under the model's teacher-forced distribution,
u = F(level − 1) + v · p(level) with v uniform, turns it into a normal score Φ⁻¹(u), and
takes the correlation of the scores across a stream's numbers. Sampling then draws one
standard normal per number, correlates them with the correlation's Cholesky factor L and
draws each number at the uniform Φ(L z): each number keeps exactly its model distribution,
and together they move the way the model's errors do. With a mixture head (decision 32)
the transform is taken under the component likeliest to have made each code, the one a
draw of that code would have picked.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from dyadbot.training import mixture
from dyadbot.training.transformer import N_STREAMS, ChainGenerator

RIDGE = 1e-3  # correlation pulled this far towards the identity: always positive definite
_EPS = 1e-6  # uniforms kept inside (0, 1) before Φ⁻¹


def normal_scores(logits: torch.Tensor, levels: torch.Tensor,
                  generator: torch.Generator) -> torch.Tensor:
    """(N, D, L) logits and (N, D) true level indices → (N, D) normal scores of the
    randomised probability-integral transform (standard normal where the model is right
    about its uncertainty)."""
    p = logits.double().softmax(dim=-1)
    cdf = p.cumsum(dim=-1)
    at = levels.unsqueeze(-1)
    p_level = p.gather(-1, at).squeeze(-1)
    below = cdf.gather(-1, at).squeeze(-1) - p_level
    v = torch.rand(p_level.shape, generator=generator, dtype=torch.float64)
    u = (below + v * p_level).clamp(_EPS, 1.0 - _EPS)
    return torch.special.ndtri(u)


def cholesky_factor(scores: torch.Tensor) -> torch.Tensor:
    """(N, D) normal scores → (D, D) lower Cholesky factor of their correlation (ridged)."""
    d = scores.shape[1]
    eye = torch.eye(d, dtype=torch.float64)
    if scores.shape[0] < 2:
        return eye
    corr = torch.corrcoef(scores.T)
    corr = torch.nan_to_num(corr, nan=0.0)  # a constant score column: uncorrelated
    corr = (1.0 - RIDGE) * corr + RIDGE * eye
    corr.diagonal().fill_(1.0)
    return torch.linalg.cholesky(corr)


@torch.no_grad()
def estimate_copula(model: ChainGenerator, batch: Mapping[str, torch.Tensor],
                    seed: int = 0) -> torch.Tensor:
    """(5, D, D) copula factors of `model` on `batch` (token windows: codes, features,
    speaker_id, listener_id, mel, present). A stream no window carries keeps the identity.
    Uses its own seeded generator: the caller's random state is left alone."""
    gen = torch.Generator().manual_seed(seed)
    present = batch.get("present")
    codes = batch["codes"]
    logits = model(codes, batch["features"], batch["speaker_id"], batch["listener_id"],
                   batch["mel"], present)
    d = model.cfg.code_dims
    out = torch.eye(d, dtype=torch.float64).repeat(N_STREAMS, 1, 1)
    for s in range(N_STREAMS):
        if s not in logits:
            continue
        lg, lv = logits[s].cpu(), codes[:, :, s].cpu()
        if present is not None:
            keep = present[:, s].cpu()
            lg, lv = lg[keep], lv[keep]
        if lg.shape[0] == 0:
            continue
        if model.cfg.mixture:  # a mixture head: the errors within each code's own component
            lg = mixture.responsible(lg, lv, d)
        out[s] = cholesky_factor(normal_scores(lg.reshape(-1, d, lg.shape[-1]),
                                               lv.reshape(-1, d), gen))
    return out.to(model.copula.dtype)


def refresh_copula(model: ChainGenerator, batch: Mapping[str, torch.Tensor]) -> None:
    """Re-estimate `model.copula` in place (eval mode for the pass, the mode restored)."""
    was = model.training
    model.eval()
    dev = model.copula.device
    factor = estimate_copula(model, {k: v.to(dev) for k, v in batch.items()})
    model.train(was)
    model.copula.copy_(factor.to(dev))
