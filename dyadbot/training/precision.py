"""Mixed precision for the training loop: `--precision auto|fp32|bf16|fp16`.

    amp = Precision.of("auto", device)       # bf16 on a GPU that has it, fp16 on an older
    with amp.autocast():                     # GPU, fp32 on CPU
        out = step(model, batch)             # forward and loss under torch.autocast
    amp.backward(out.loss)                   # scaled for fp16 (GradScaler), plain otherwise
    amp.step(opt, params, grad_clip)         # unscale, clip, step, update the scale

Parameters, optimiser state and the EMA codebook stay float32; autocast computes the
matmuls and convolutions (and what follows them element-wise) in 16 bits, forward and so
backward, and layer norms, softmax and the losses in float32. fp32 is the plain path
of before (no autocast context, no scaler), so a CPU run gives exactly the bytes it always
did. bf16 and fp16 also run on CPU (slow; the tests use them to exercise the code path).
fp16 needs loss scaling: its GradScaler's state is checkpointed, so a resumed fp16 run
continues exactly.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch
from torch import nn

from dyadbot.errors import InputError

CHOICES = ("auto", "fp32", "bf16", "fp16")
_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


class PrecisionError(InputError):
    """A --precision the device cannot run."""


def resolve(name: str, device: torch.device) -> str:
    """'auto' → bf16 on a CUDA GPU that computes it natively (compute capability 8.0 and
    later: A100, H100, RTX 30xx…), fp16 on an older one, fp32 on CPU."""
    if name not in CHOICES:
        raise PrecisionError(f"--precision {name!r}: use one of {', '.join(CHOICES)}")
    if name != "auto":
        if name == "bf16" and device.type == "cuda" and not native_bf16(device):
            raise PrecisionError(f"--precision bf16: {torch.cuda.get_device_name(device)} has no "
                                 "native bfloat16; use --precision fp16 (or auto)")
        return name
    if device.type != "cuda":
        return "fp32"
    return "bf16" if native_bf16(device) else "fp16"


def native_bf16(device: torch.device) -> bool:
    """Whether this CUDA device has bfloat16 tensor cores (not emulated in float32)."""
    return bool(torch.version.hip) or torch.cuda.get_device_properties(device).major >= 8


@dataclass
class Precision:
    """One run's precision: its autocast context, loss scaling and optimiser step."""

    name: str  # fp32 | bf16 | fp16 (resolved)
    device_type: str
    scaler: torch.amp.GradScaler | None = None

    @classmethod
    def of(cls, name: str, device: torch.device) -> Precision:
        resolved = resolve(name, device)
        scaler = torch.amp.GradScaler(device.type) if resolved == "fp16" else None
        return cls(resolved, device.type, scaler)

    @property
    def mixed(self) -> bool:
        return self.name != "fp32"

    def autocast(self):
        """torch.autocast in 16 bits; nothing at all for fp32 (the old path, same bytes)."""
        if not self.mixed:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=_DTYPES[self.name])

    def backward(self, loss: torch.Tensor) -> None:
        (self.scaler.scale(loss) if self.scaler is not None else loss).backward()

    def step(self, opt: torch.optim.Optimizer, params, grad_clip: float) -> None:
        """Clip the (unscaled) gradients to `grad_clip` (0: no clipping) and step."""
        if self.scaler is not None:
            self.scaler.unscale_(opt)
        if grad_clip > 0:
            nn.utils.clip_grad_norm_(params, grad_clip)
        if self.scaler is None:
            opt.step()
            return
        self.scaler.step(opt)  # skipped when a gradient overflowed; the scale then shrinks
        self.scaler.update()

    def state_dict(self) -> dict | None:
        """The scaler's state for a checkpoint (None without a scaler)."""
        return None if self.scaler is None else self.scaler.state_dict()

    def load_state_dict(self, state: dict | None) -> None:
        if self.scaler is not None and state:
            self.scaler.load_state_dict(state)

