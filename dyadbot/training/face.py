"""Speaker face regressor: content features + identity → jaw (6D) and expression per frame.

A non-causal dilated 1-D CNN (dilations 1, 2, 4, …; look-ahead `FaceConfig.lookahead`
frames) over normalised content features (MFCC/mel by default, columns picked from the
shared `FeatureStats`), with a learned identity embedding added to every frame (id 0 is the
unknown identity; training drops to it with probability `id_dropout`). The output is the
face part's raw features: the model de-normalises with target statistics it holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dyadbot.training.config import FaceConfig


class _Block(nn.Module):
    def __init__(self, ch: int, kernel: int, dilation: int, dropout: float):
        super().__init__()
        self.conv = nn.Conv1d(ch, ch, kernel, padding=dilation * (kernel - 1) // 2,
                              dilation=dilation)
        self.mix = nn.Conv1d(ch, ch, 1)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.drop(self.mix(F.gelu(self.conv(F.gelu(x)))))


@dataclass
class FaceOutput:
    pred: torch.Tensor  # (B, T, D) raw face features
    loss: torch.Tensor
    metrics: dict[str, float]


class FaceRegressor(nn.Module):
    def __init__(self, in_dim: int, out_dim: int, n_identities: int, cfg: FaceConfig,
                 mean: np.ndarray | None = None, std: np.ndarray | None = None):
        super().__init__()
        self.cfg, self.in_dim, self.out_dim = cfg, in_dim, out_dim
        self.register_buffer("mean", torch.as_tensor(np.zeros(out_dim) if mean is None else mean,
                                                     dtype=torch.float32).clone())
        self.register_buffer("std", torch.as_tensor(np.ones(out_dim) if std is None else std,
                                                    dtype=torch.float32).clone())
        self.inp = nn.Conv1d(in_dim, cfg.hidden, cfg.kernel, padding=(cfg.kernel - 1) // 2)
        self.identity = nn.Embedding(n_identities, cfg.hidden)
        self.blocks = nn.Sequential(*[_Block(cfg.hidden, cfg.kernel, 2**i, cfg.dropout)
                                      for i in range(cfg.layers)])
        self.out = nn.Conv1d(cfg.hidden, out_dim, 1)

    def forward_normalised(self, audio: torch.Tensor, identity: torch.Tensor) -> torch.Tensor:
        """(B, T, F) normalised features, (B,) ids → (B, T, D) normalised face features."""
        h = self.inp(audio.transpose(1, 2)) + self.identity(identity)[:, :, None]
        return self.out(F.gelu(self.blocks(h))).transpose(1, 2)

    def forward(self, audio: torch.Tensor, identity: torch.Tensor) -> torch.Tensor:
        """(B, T, F), (B,) → (B, T, D) raw face features (jaw 6D, then expressions)."""
        return self.forward_normalised(audio, identity) * self.std + self.mean

    def loss_from_prediction(self, pred: torch.Tensor, target: torch.Tensor) -> FaceOutput:
        """L1 + velocity L1 of a raw prediction against raw targets, in normalised units."""
        yn, tn = (pred - self.mean) / self.std, (target - self.mean) / self.std
        rec = F.l1_loss(yn, tn)
        vel = F.l1_loss(yn[:, 1:] - yn[:, :-1], tn[:, 1:] - tn[:, :-1])
        loss = rec + self.cfg.vel_weight * vel
        return FaceOutput(pred, loss, {"rec_l1": float(rec.detach()),
                                        "vel_l1": float(vel.detach())})
