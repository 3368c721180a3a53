"""`dyadbot train face`: the speaker face regressor on speaker windows with their audio.

Clips whose clip.json marks the face absent (Seamless: zero expressions, jaw at rest) give
no windows: the regressor would learn a still, closed face.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch

from dyadbot.audio import FeatureConfig
from dyadbot.errors import InputError
from dyadbot.modelformat.parts import part_dim, stream
from dyadbot.training import checkpoint as ck
from dyadbot.training.config import TrainConfig
from dyadbot.training.data import (
    UNKNOWN_IDENTITY,
    IdentityTable,
    MotionStats,
    WindowDataset,
    content_columns,
    data_description,
    fit_feature_stats,
    role_windows,
    segment_features,
    segment_part,
    split_clips,
)
from dyadbot.training.ddp import unwrap
from dyadbot.training.face import FaceRegressor
from dyadbot.training.loop import LoopSettings, StepResult, TrainResult, TrainTask, train
from dyadbot.training.sources import Clip

KIND = "face"
STREAM = "speaker_face"
MAX_VAL_WINDOWS = 512


def face_task(cfg: TrainConfig, clips: Sequence[Clip], data_note: str = "",
              feature_config: FeatureConfig | None = None) -> TrainTask:
    if any(c.features is None for c in clips):
        raise InputError("the face regressor needs audio: every clip needs its audio.wav")
    f = cfg.face
    split = split_clips(clips, cfg.val_fraction, cfg.seed)
    stats = fit_feature_stats(clips, split.train)
    cols = content_columns(stats, f.features)
    ids = IdentityTable.of(clips)

    def fields(segments):
        motion, audio = [], []
        for seg in segments:
            motion.append(segment_part(clips, seg, "face", cfg.n_expr))
            full = stats.apply(segment_features(clips[seg.clip].features[seg.person], seg.start, seg.end))
            audio.append(full[:, cols])
        return {"motion": motion, "audio": audio}

    def id_of(segments):
        return [ids.id(clips[s.clip].motion.names[s.person]) for s in segments]

    windows = role_windows(clips, split.train, "speaker", f.seq_len, f.hop, part="face")
    if not windows:
        raise InputError(f"no speaker windows of {f.seq_len} frames with a real face in the "
                         "training clips; check the 'speaking' flags and clip.json's \"face\", "
                         "or lower face.seq_len")
    train_fields = fields(split.train)
    used = sorted({s for s, _ in windows})
    target = MotionStats.fit([train_fields["motion"][s] for s in used])
    dataset = WindowDataset(train_fields, windows, f.seq_len, [s.start for s in split.train],
                            id_of(split.train))
    val_windows = role_windows(clips, split.val, "speaker", f.seq_len, f.seq_len,
                               part="face")[:MAX_VAL_WINDOWS]
    val_batch = None
    if val_windows:
        vds = WindowDataset(fields(split.val), val_windows, f.seq_len,
                            [s.start for s in split.val], id_of(split.val))
        val_batch = torch.utils.data.default_collate([vds[i] for i in range(len(vds))])
    dim = part_dim("face", cfg.n_expr)

    def step(model, batch) -> StepResult:
        identity = batch["identity"]
        if f.id_dropout > 0:
            drop = torch.rand(identity.shape, device=identity.device) < f.id_dropout
            identity = identity.masked_fill(drop, UNKNOWN_IDENTITY)
        pred = model(batch["audio"], identity)  # through the DDP wrapper, if any
        out = unwrap(model).loss_from_prediction(pred, batch["motion"])
        return StepResult(out.loss, out.metrics)

    def evaluate(model) -> dict[str, float]:
        if val_batch is None:
            return {}
        b = {k: v.to(model.mean.device) for k, v in val_batch.items()}
        return evaluate_face(model, b["audio"], b["identity"], b["motion"])

    meta = {"config": cfg.to_dict(), "stream": STREAM, "role": stream(STREAM).role,
            "part": "face", "dim": dim, "n_expr": cfg.n_expr, "in_dim": int(cols.size),
            "features": list(f.features), "feature_stats": stats.to_dict(),
            "feature_config": (feature_config or FeatureConfig()).to_dict(),
            "identities": list(ids.names), "target_stats": target.to_dict(),
            "lookahead": f.lookahead,
            "data": {**data_description(clips, data_note), "train_windows": len(windows),
                     "val_windows": len(val_windows), "val_clips": list(split.val_clips)}}
    return TrainTask(KIND, lambda: FaceRegressor(int(cols.size), dim, len(ids), f, target.mean,
                                                 target.std), dataset, step, f.optim, meta,
                     evaluate)


def evaluate_face(model: FaceRegressor, audio, identity, target) -> dict[str, float]:
    pred = model(audio, identity)
    tn = (target - model.mean) / model.std
    pn = (pred - model.mean) / model.std
    rec, base = float((pn - tn).abs().mean()), float(tn.abs().mean())
    return {"val_rec_l1": rec, "val_mean_face_l1": base, "val_ratio": rec / max(base, 1e-12)}


def run(cfg: TrainConfig, clips: Sequence[Clip], run_dir: Path, settings: LoopSettings,
        resume: bool = False, data_note: str = "",
        feature_config: FeatureConfig | None = None) -> TrainResult:
    return train(face_task(cfg, clips, data_note, feature_config), run_dir, settings, resume)


def load_face(path: str | Path, device: str = "cpu") -> tuple[FaceRegressor, ck.Checkpoint]:
    """A trained face regressor (eval mode) and its checkpoint."""
    c = ck.load(path, map_location=device)
    if c.kind != KIND:
        raise InputError(f"{c.path}: is a {c.kind!r} checkpoint, not a face regressor")
    cfg = TrainConfig.from_dict(c.meta["config"], str(c.path))
    model = FaceRegressor(int(c.meta["in_dim"]), int(c.meta["dim"]),
                          len(c.meta["identities"]) + 1, cfg.face)
    model.load_state_dict(c.model)
    return model.eval().to(device), c
