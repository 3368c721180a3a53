"""Conditioning of the chain transformer: causal audio encoder, style encoder, identities.

Both encoders read 30 fps frames and emit one vector per token step (`window` frames). They
are causal with a fixed look-ahead: the output for step t depends only on frames
< window·(t+1) + lookahead_frames (a negative look-ahead, down to −window, answers a step
before all of its audio is heard). The audio encoder is a stack of dilated causal
convolutions (finite receptive field, `ConditionConfig.audio_receptive_field` frames); the
style encoder averages a convolution of the mel spectrum over a sliding window of
`style_window_steps` steps, so a style sequence (or its mean) can be taken from another
clip for emotion editing. Identity id 0 means "unknown person"; known people are 1..N.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from dyadbot.errors import InputError


@dataclass(frozen=True)
class ConditionConfig:
    """Inputs and sizes of the conditioning encoders."""

    feature_dim: int = 354  # width of AudioFeatures.stack() with the default FeatureConfig
    n_mels: int = 80  # the first n_mels feature columns are the mel spectrum
    window: int = 4  # motion frames per token step
    lookahead_frames: int = 2
    audio_width: int = 256
    audio_kernel: int = 3
    audio_dilations: tuple[int, ...] = (1, 2, 4, 8)
    style_width: int = 64
    style_dim: int = 64
    style_kernel: int = 5
    style_window_steps: int = 16  # ≈ 2.1 s at 4 frames per step and 30 fps
    n_identities: int = 32
    identity_dim: int = 32
    identity_dropout: float = 0.1

    def __post_init__(self) -> None:
        if min(self.feature_dim, self.n_mels, self.window, self.audio_width,
               self.style_dim, self.style_window_steps, self.audio_kernel) < 1:
            raise InputError("condition config: sizes and window must be ≥ 1")
        if self.lookahead_frames < -self.window or self.n_identities < 0:
            raise InputError("condition config: lookahead_frames must be ≥ -window (a step "
                             "answered before its own audio is heard, at most) and "
                             "n_identities ≥ 0")
        if self.n_mels > self.feature_dim:
            raise InputError("condition config: n_mels exceeds feature_dim")

    @property
    def audio_receptive_field(self) -> int:
        """Frames of past (including the current frame) one audio output sees; a negative
        look-ahead (a delay) reaches that much further back."""
        return 1 + (self.audio_kernel - 1) * sum(self.audio_dilations) + max(0, -self.lookahead_frames)


class _CausalConv(nn.Module):
    """Residual dilated causal 1-D convolution over (B, T, C)."""

    def __init__(self, width: int, kernel: int, dilation: int):
        super().__init__()
        self.pad = (kernel - 1) * dilation
        self.conv = nn.Conv1d(width, width, kernel, dilation=dilation)
        self.norm = nn.LayerNorm(width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(F.pad(self.norm(x).transpose(1, 2), (self.pad, 0)))
        return x + F.gelu(y.transpose(1, 2))


def _lookahead(x: torch.Tensor, frames: int) -> torch.Tensor:
    """Shift (B, T, C) so frame f holds frame f+frames (zeros past either end).

    Negative `frames` delay the input: each step is then answered from audio that ends
    before the step does (a live model that moves with the voice, not after it)."""
    if frames > 0:
        return F.pad(x, (0, 0, 0, frames))[:, frames:]
    if frames < 0:
        return F.pad(x, (0, 0, -frames, 0))[:, :x.shape[1]]
    return x


def _to_steps(x: torch.Tensor, window: int) -> torch.Tensor:
    """(B, T, C) frames → (B, T/window, C) step means; T must be a multiple of window."""
    if not torch.jit.is_tracing() and x.shape[1] % window:
        raise InputError(f"{x.shape[1]} frames is not a multiple of the step window "
                         f"{window}; pad the features first (encoders.pad_frames)")
    return x.reshape(x.shape[0], -1, window, x.shape[2]).mean(dim=2)


def pad_frames(x: torch.Tensor, window: int) -> torch.Tensor:
    """Repeat the last frame of (B, T, C) up to a multiple of `window` frames."""
    extra = (-x.shape[1]) % window
    return torch.cat([x, x[:, -1:].expand(-1, extra, -1)], dim=1) if extra else x


class AudioEncoder(nn.Module):
    """(B, T, feature_dim) normalised features → (B, T/window, d_out) per-step vectors."""

    def __init__(self, cfg: ConditionConfig, d_out: int):
        super().__init__()
        self.cfg = cfg
        self.inp = nn.Linear(cfg.feature_dim, cfg.audio_width)
        self.convs = nn.ModuleList(_CausalConv(cfg.audio_width, cfg.audio_kernel, d)
                                   for d in cfg.audio_dilations)
        self.out = nn.Linear(cfg.audio_width, d_out)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        x = self.inp(_lookahead(features, self.cfg.lookahead_frames))
        for conv in self.convs:
            x = conv(x)
        return self.out(_to_steps(x, self.cfg.window))


class StyleEncoder(nn.Module):
    """(B, T, n_mels) mel → (B, T/window, style_dim): a causal sliding-window style vector."""

    def __init__(self, cfg: ConditionConfig):
        super().__init__()
        self.cfg = cfg
        self.inp = nn.Linear(cfg.n_mels, cfg.style_width)
        self.conv = _CausalConv(cfg.style_width, cfg.style_kernel, 1)
        self.out = nn.Linear(cfg.style_width, cfg.style_dim)
        self.norm = nn.LayerNorm(cfg.style_dim)

    def forward(self, mel: torch.Tensor) -> torch.Tensor:
        x = self.conv(self.inp(_lookahead(mel, self.cfg.lookahead_frames)))
        steps = _to_steps(x, self.cfg.window)  # (B, S, C)
        w = self.cfg.style_window_steps
        summed = F.avg_pool1d(F.pad(steps.transpose(1, 2), (w - 1, 0)), w, stride=1) * w
        count = torch.clamp(torch.arange(steps.shape[1], device=mel.device) + 1, max=w)
        mean = summed.transpose(1, 2) / count[None, :, None].to(steps.dtype)
        return self.norm(self.out(mean))


class Conditioner(nn.Module):
    """Per-step conditioning added to every token of a step: audio + style + identities.

    features (B, 4T, F), style (B, T or 1, style_dim), speaker_id and listener_id (B,) int64
    → (B, T, d_model). A style of length 1 is broadcast over the clip (a clip-level style).
    """

    def __init__(self, cfg: ConditionConfig, d_model: int, dropout: float = 0.0):
        super().__init__()
        self.cfg = cfg
        self.audio = AudioEncoder(cfg, d_model)
        self.style = nn.Linear(cfg.style_dim, d_model)
        self.person = nn.Embedding(cfg.n_identities + 1, cfg.identity_dim)
        self.as_speaker = nn.Linear(cfg.identity_dim, d_model)
        self.as_listener = nn.Linear(cfg.identity_dim, d_model)
        self.norm = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, features: torch.Tensor, style: torch.Tensor, speaker_id: torch.Tensor,
                listener_id: torch.Tensor) -> torch.Tensor:
        if self.training and self.cfg.identity_dropout > 0:
            keep = torch.rand(speaker_id.shape, device=speaker_id.device)
            speaker_id = torch.where(keep < self.cfg.identity_dropout, 0, speaker_id)
            keep = torch.rand(listener_id.shape, device=listener_id.device)
            listener_id = torch.where(keep < self.cfg.identity_dropout, 0, listener_id)
        who = (self.as_speaker(self.person(speaker_id))
               + self.as_listener(self.person(listener_id)))[:, None, :]
        x = self.audio(features) + self.style(style) + who
        return self.drop(self.norm(x))
