"""Motion VQ-VAE: 1-D conv encoder (time ÷ window), EMA quantiser, 1-D conv decoder.

One instance per stream (speaker body, speaker hands, listener face, listener body, listener
hands). With `vq.levels` > 1 the quantiser is residual: level 0 is the plain codebook, and
each further level quantises what the levels before it left of the encoder's output, so a
step carries `levels` codes and the decoder reads their sum (decision 23). With
`vq.quantizer = "fsq"` a step's code is instead `code_dim` level indices (FSQuantizer), and
with `vq.arch = "window"` the encoder and decoder are linear maps of whole windows, the
decoder's spanning two (decision 23's candidate tokenizer). Input and output are a part's raw 6D(+expression) features (B, T, D); the model
normalises with the training statistics it holds as buffers, so exported graphs take and
give raw features. Loss: L1 reconstruction + `vel_weight` × L1 of frame differences +
β × commitment, all in normalised units; the reconstruction and velocity terms weigh each
column by `weights` (mean 1; the trainer gives the neck and head `vq.head_weight`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dyadbot.training.config import VQConfig
from dyadbot.training.quantizer import EMAQuantizer, FSQuantizer


class ResBlock(nn.Module):
    """x + conv(relu(conv(relu(x)))) with a dilated first conv."""

    def __init__(self, ch: int, dilation: int = 1):
        super().__init__()
        self.c1 = nn.Conv1d(ch, ch, 3, padding=dilation, dilation=dilation)
        self.c2 = nn.Conv1d(ch, ch, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.c2(F.relu(self.c1(F.relu(x))))


def _res_stack(ch: int, n: int) -> list[nn.Module]:
    return [ResBlock(ch, 3**i) for i in range(n)]


class MotionEncoder(nn.Module):
    """(B, D, T) → (B, code_dim, T / window)."""

    def __init__(self, dim: int, cfg: VQConfig):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(dim, cfg.hidden, 3, padding=1)]
        for _ in range(int(np.log2(cfg.window))):
            layers += [nn.ReLU(), nn.Conv1d(cfg.hidden, cfg.hidden, 4, stride=2, padding=1),
                       *_res_stack(cfg.hidden, cfg.res_blocks)]
        layers += [nn.ReLU(), nn.Conv1d(cfg.hidden, cfg.code_dim, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class MotionDecoder(nn.Module):
    """(B, code_dim, N) → (B, D, N × window)."""

    def __init__(self, dim: int, cfg: VQConfig):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(cfg.code_dim, cfg.hidden, 3, padding=1)]
        for _ in range(int(np.log2(cfg.window))):
            layers += [*_res_stack(cfg.hidden, cfg.res_blocks), nn.ReLU(),
                       nn.Upsample(scale_factor=2, mode="nearest"),
                       nn.Conv1d(cfg.hidden, cfg.hidden, 3, padding=1)]
        layers += [nn.ReLU(), nn.Conv1d(cfg.hidden, dim, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


class WindowEncoder(nn.Module):
    """(B, D, T) → (B, code_dim, T / window): one linear map of each window's frames."""

    def __init__(self, dim: int, cfg: VQConfig):
        super().__init__()
        self.net = nn.Conv1d(dim, cfg.code_dim, cfg.window, stride=cfg.window)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class WindowDecoder(nn.Module):
    """(B, code_dim, N) → (B, D, N × window), linear; each frame is decoded from its own
    step's code and the nearer neighbour's (kernel 2 · window), so steps blend at their
    boundaries instead of jumping."""

    def __init__(self, dim: int, cfg: VQConfig):
        super().__init__()
        w = cfg.window
        self.net = nn.ConvTranspose1d(cfg.code_dim, dim, 2 * w, stride=w, padding=w // 2)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


@dataclass
class VQOutput:
    recon: torch.Tensor  # (B, T, D) raw features
    loss: torch.Tensor
    metrics: dict[str, float]
    indices: torch.Tensor  # (B, T / window) level 0's codes; all levels: `level_indices`
    level_indices: torch.Tensor  # (B, T / window, levels); FSQ: (B, T / window, code_dim)


class MotionVQVAE(nn.Module):
    def __init__(self, dim: int, cfg: VQConfig, mean: np.ndarray | None = None,
                 std: np.ndarray | None = None, weights: np.ndarray | None = None):
        super().__init__()
        w = np.ones(dim) if weights is None else np.asarray(weights, dtype=np.float64)
        # loss only: not part of the state, so checkpoints without it still load
        self.register_buffer("weights", torch.as_tensor(w / w.mean(), dtype=torch.float32),
                             persistent=False)
        self.dim, self.cfg = dim, cfg
        self.register_buffer("mean", torch.as_tensor(np.zeros(dim) if mean is None else mean,
                                                     dtype=torch.float32).clone())
        self.register_buffer("std", torch.as_tensor(np.ones(dim) if std is None else std,
                                                    dtype=torch.float32).clone())
        window = cfg.arch == "window"
        self.encoder = WindowEncoder(dim, cfg) if window else MotionEncoder(dim, cfg)
        self.quantizer = (FSQuantizer(cfg.code_dim, cfg.fsq_levels) if cfg.quantizer == "fsq"
                          else EMAQuantizer(cfg.codebook_size, cfg.code_dim, cfg.decay, cfg.dead_after))
        self.decoder = WindowDecoder(dim, cfg) if window else MotionDecoder(dim, cfg)
        # levels 1.. of a residual quantiser (none for one code a step, so its state and
        # random draws are those of the plain tokenizer)
        self.residual = nn.ModuleList(
            EMAQuantizer(cfg.codebook_size, cfg.code_dim, cfg.decay, cfg.dead_after)
            for _ in range(cfg.levels - 1))

    @property
    def scalar(self) -> bool:
        """Whether a step's code is a vector of FSQ level indices rather than one code."""
        return isinstance(self.quantizer, FSQuantizer)

    @property
    def quantizers(self) -> list[EMAQuantizer]:
        """Level 0 first, then each residual level."""
        return [self.quantizer, *self.residual]

    def latents(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, D) raw features → (B, T / window, code_dim) encoder outputs."""
        return self.encoder(((x - self.mean) / self.std).transpose(1, 2)).permute(0, 2, 1)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, D) raw features → (B, T / window) level-0 code indices (T a multiple of
        window); FSQ: (B, T / window, code_dim) level indices."""
        codes = self.encode_levels(x)
        return codes if self.scalar else codes[..., 0]

    def encode_levels(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, D) raw features → (B, T / window, levels) code indices, level 0 first
        (FSQ: (B, T / window, code_dim) level indices)."""
        z = self.latents(x)
        b, n, c = z.shape
        if self.scalar:
            return self.quantizer.nearest(z.reshape(-1, c)).reshape(b, n, c)
        rest, codes = z.reshape(-1, c), []
        for q in self.quantizers:
            idx = q.nearest(rest)
            codes.append(idx)
            rest = rest - q.codebook[idx]
        return torch.stack(codes, dim=1).reshape(b, n, len(codes))

    def decode(self, indices: torch.Tensor) -> torch.Tensor:
        """(B, N) level-0 codes, or (B, N, L) codes of the first L levels → (B, N × window, D)
        raw features; FSQ: (B, N, code_dim) level indices."""
        if self.scalar:
            y = self.decoder(self.quantizer.lookup(indices)).transpose(1, 2)
            return y * self.std + self.mean
        if indices.dim() == 2:
            indices = indices[..., None]
        if indices.shape[-1] > len(self.quantizers):
            raise ValueError(f"{indices.shape[-1]} code levels given; this tokenizer has "
                             f"{len(self.quantizers)}")
        z = sum(q.lookup(indices[..., k]) for k, q in enumerate(self.quantizers[:indices.shape[-1]]))
        y = self.decoder(z).transpose(1, 2)
        return y * self.std + self.mean

    def forward(self, x: torch.Tensor) -> VQOutput:
        xn = (x - self.mean) / self.std
        z = self.encoder(xn.transpose(1, 2))
        rest, total, outs = z, torch.zeros_like(z), []
        for quantizer in self.quantizers:
            q = quantizer(rest)
            hard = q.quantized.detach()  # the chosen codes' vectors
            outs.append(q)
            total, rest = total + hard, rest - hard
        quantized = outs[0].quantized if len(outs) == 1 else z + (total - z).detach()
        yn = self.decoder(quantized).transpose(1, 2)
        rec = ((yn - xn).abs() * self.weights).mean()
        vel = (((yn[:, 1:] - yn[:, :-1]) - (xn[:, 1:] - xn[:, :-1])).abs() * self.weights).mean()
        commit = sum(q.commit_loss for q in outs)
        loss = rec + self.cfg.vel_weight * vel + self.cfg.beta * commit
        first = outs[0]
        metrics = {"rec_l1": float(rec.detach()), "vel_l1": float(vel.detach()),
                   "commit": float(commit.detach()),
                   "perplexity": float(first.perplexity), "used": float(first.used_fraction),
                   "resets": float(sum(q.resets for q in outs))}
        for k, q in enumerate(outs[1:], start=1):
            metrics[f"perplexity_l{k}"] = float(q.perplexity)
        level_indices = first.indices if self.scalar else torch.stack([q.indices for q in outs], -1)
        return VQOutput(yn * self.std + self.mean, loss, metrics, first.indices, level_indices)
