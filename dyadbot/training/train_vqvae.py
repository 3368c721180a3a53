"""`dyadbot train vqvae`: one stream's VQ-VAE on role windows of the training clips.

Windows follow the clips' markers (`data.stream_windows`): a speaker-only clip trains only
the speaker streams, on all of its windows; a part marked absent trains none of its streams.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from dyadbot.errors import InputError
from dyadbot.modelformat.parts import VQ_STREAMS, part_dim, part_layout, stream
from dyadbot.training import checkpoint as ck
from dyadbot.training.config import TrainConfig
from dyadbot.training.data import (
    MotionStats,
    WindowDataset,
    data_description,
    split_clips,
    stream_windows,
)
from dyadbot.training.loop import LoopSettings, StepResult, TrainResult, TrainTask, train
from dyadbot.training.sources import Clip
from dyadbot.training.vqvae import MotionVQVAE

KIND = "vqvae"
HEAD_JOINTS = ("neck", "head")  # the joints `vq.head_weight` weighs
MAX_VAL_WINDOWS = 512


def vqvae_task(cfg: TrainConfig, clips: Sequence[Clip], stream_name: str,
               data_note: str = "") -> TrainTask:
    """The TrainTask of one stream's VQ-VAE on `clips`."""
    if stream_name not in VQ_STREAMS:
        raise InputError(f"--stream {stream_name!r} has no VQ-VAE; choose one of "
                         f"{', '.join(VQ_STREAMS)} (the speaker face is `dyadbot train face`)")
    st, v = stream(stream_name), cfg.vq
    split = split_clips(clips, cfg.val_fraction, cfg.seed)
    arrays, windows = stream_windows(clips, split.train, stream_name, cfg.n_expr, v.seq_len, v.hop)
    used = sorted({s for s, _ in windows})
    if not used:
        raise InputError(f"no {st.role} windows of {v.seq_len} frames with real {st.part} data in "
                         "the training clips; check the 'speaking' flags of the motion and "
                         "clip.json (speaker-only clips have no listener), or lower vq.seq_len")
    stats = MotionStats.fit([arrays[s] for s in used])
    offsets = [seg.start for seg in split.train]
    dataset = WindowDataset({"motion": arrays}, windows, v.seq_len, offsets)
    val_arrays, val_windows = stream_windows(clips, split.val, stream_name, cfg.n_expr,
                                             v.seq_len, v.seq_len)
    val_windows = val_windows[:MAX_VAL_WINDOWS]
    val_x = (torch.stack([torch.from_numpy(val_arrays[s][a - split.val[s].start:
                                                         a - split.val[s].start + v.seq_len])
                          for s, a in val_windows]) if val_windows else None)
    dim = part_dim(st.part, cfg.n_expr)

    def step(model, batch) -> StepResult:
        out = model(batch["motion"])
        return StepResult(out.loss, out.metrics)

    def evaluate(model) -> dict[str, float]:
        if val_x is None:
            return {}
        return evaluate_vq(model, val_x.to(model.mean.device))

    meta = {"config": cfg.to_dict(), "stream": stream_name, "role": st.role, "part": st.part,
            "dim": dim, "n_expr": cfg.n_expr, "motion_stats": stats.to_dict(),
            "data": {**data_description(clips, data_note), "train_windows": len(windows),
                     "val_windows": len(val_windows), "val_clips": list(split.val_clips)}}
    weights = loss_weights(st.part, cfg.n_expr, v.head_weight)
    return TrainTask(KIND, lambda: MotionVQVAE(dim, v, stats.mean, stats.std, weights), dataset,
                     step, v.optim, meta, evaluate)


def loss_weights(part: str, n_expr: int, head_weight: float) -> np.ndarray:
    """Per-column loss weights: `head_weight` on the neck and head of a body part, else 1."""
    w = np.ones(part_dim(part, n_expr))
    for name, a, b in part_layout(part, n_expr):
        if name in HEAD_JOINTS:
            w[a:b] = head_weight
    return w


def evaluate_vq(model: MotionVQVAE, x: torch.Tensor) -> dict[str, float]:
    """Held-out reconstruction L1 (normalised units) against the mean-pose baseline."""
    xn = (x - model.mean) / model.std
    recon = model(x).recon
    rn = (recon - model.mean) / model.std
    rec = float((rn - xn).abs().mean())
    base = float(xn.abs().mean())  # the training mean pose is 0 in normalised units
    if model.scalar:  # per latent dimension, over its levels; then the mean over dimensions
        idx = model.encode(x).reshape(-1, model.cfg.code_dim)
        counts = torch.nn.functional.one_hot(idx, model.cfg.fsq_levels).sum(0).double()
    else:
        idx = model.encode(x).reshape(1, -1)
        counts = torch.bincount(idx[0], minlength=model.cfg.codebook_size).double()[None]
    p = counts / counts.sum(1, keepdim=True)
    perplexity = float(torch.exp(-(p * torch.log(p.clamp_min(1e-12))).sum(1)).mean())
    out = {"val_rec_l1": rec, "val_mean_pose_l1": base, "val_ratio": rec / max(base, 1e-12),
           "val_rec_l1_raw": float((recon - x).abs().mean()), "val_perplexity": perplexity,
           "val_used": float((counts > 0).double().mean())}
    levels = model.encode_levels(x)
    residual = 1 if model.scalar else levels.shape[-1]  # FSQ's last axis is dims, not levels
    for k in range(1, residual):  # a residual tokenizer decoded from its first k levels
        rk = (model.decode(levels[..., :k]) - model.mean) / model.std
        out[f"val_ratio_l{k}"] = float((rk - xn).abs().mean()) / max(base, 1e-12)
    return out


def run(cfg: TrainConfig, clips: Sequence[Clip], stream_name: str, run_dir: Path,
        settings: LoopSettings, resume: bool = False, data_note: str = "") -> TrainResult:
    return train(vqvae_task(cfg, clips, stream_name, data_note), run_dir, settings, resume)


def codebook_fingerprint(model: MotionVQVAE) -> str:
    """A short hash of the codebook: which codes a transformer was trained on. A scalar
    (FSQ) tokenizer has no codebook; its code is the encoder that picks the levels, so the
    hash is of the encoder's weights."""
    import hashlib

    if model.scalar:
        parts = [t.detach().cpu().contiguous().numpy().tobytes()
                 for t in model.encoder.state_dict().values()]
        data = b"".join([str(model.cfg.fsq_levels).encode(), *parts])
    else:
        data = model.quantizer.codebook.detach().cpu().contiguous().numpy().tobytes()
    return hashlib.sha1(data).hexdigest()[:16]


def chain_tokenizer(vq: MotionVQVAE, path: str | Path, use: str) -> MotionVQVAE:
    """`vq`, or InputError where it is a residual tokenizer: the chain transformer and the
    runtime read one code a step, or one vector of FSQ level indices (decisions 23, 26)."""
    if vq.cfg.levels > 1:
        raise InputError(f"{path}: is a residual tokenizer (vq.levels = {vq.cfg.levels}); "
                         f"{use} reads one code a step (or one FSQ vector), so train it with "
                         "vq.levels = 1 (residual levels are for measuring capacity, decision 23)")
    return vq


def load_vqvae(path: str | Path, device: str = "cpu") -> tuple[MotionVQVAE, ck.Checkpoint]:
    """A trained VQ-VAE (eval mode) and its checkpoint, from a file or a run folder."""
    c = ck.load(path, map_location=device)
    if c.kind != KIND:
        raise InputError(f"{c.path}: is a {c.kind!r} checkpoint, not a VQ-VAE")
    cfg = TrainConfig.from_dict(c.meta["config"], str(c.path))
    stats = MotionStats.from_dict(c.meta["motion_stats"])
    model = MotionVQVAE(int(c.meta["dim"]), cfg.vq, np.asarray(stats.mean), np.asarray(stats.std))
    model.load_state_dict(c.model)
    return model.eval().to(device), c
