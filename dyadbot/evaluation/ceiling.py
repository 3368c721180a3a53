"""The tokenizer ceiling: held-out motion encoded and decoded by a model's VQ-VAEs.

Every variant of the chain transformer predicts VQ codes, so no variant can make motion the
VQ-VAEs cannot decode. This row shows what is left of the ground truth after the round trip:
each person's whole sequence goes through the speaker VQ-VAEs (body, hands) and through the
listener VQ-VAEs (body, hands, face); frames where the person is the ground truth's speaker
take the first, all others the second. The speaker's face is regressed from audio, not
tokenised, so it stays as it is on speaker frames.
"""

from __future__ import annotations

import numpy as np

from dyadbot.modelformat.parts import part_features, write_part
from dyadbot.motion import DyadMotion

ROLE_PARTS = {"speaker": ("body", "hands"), "listener": ("body", "hands", "face")}


def _round_trip(model, stream: str, feats: np.ndarray) -> np.ndarray:
    T = feats.shape[0]
    pad = (-T) % model.window
    x = np.concatenate([feats, np.repeat(feats[-1:], pad, axis=0)]) if pad else feats
    codes = model.run(model.encoder(stream), {"motion": x[None].astype(np.float32)})[0]
    return model.run(model.decoder(stream), {"indices": codes})[0][0, :T]


def vq_round_trip(model, motion: DyadMotion, speaker_frames: np.ndarray) -> DyadMotion:
    """`motion` through `model`'s VQ-VAEs; speaker_frames (P, T) bool: the ground truth's
    speaker frames of each person."""
    poses = np.array(motion.poses)
    expr = np.array(motion.expressions)
    for p in range(motion.n_people):
        by_role = {}
        for role, parts in ROLE_PARTS.items():
            q, e = poses[p].copy(), expr[p].copy()
            for part in parts:
                f = part_features(poses[p], expr[p], part, model.n_expr)
                write_part(q, e, part, _round_trip(model, f"{role}_{part}", f))
            by_role[role] = (q, e)
        k = np.asarray(speaker_frames[p], bool)
        poses[p] = np.where(k[:, None], by_role["speaker"][0], by_role["listener"][0])
        expr[p] = np.where(k[:, None], by_role["speaker"][1], by_role["listener"][1])
    return DyadMotion(motion.fps, poses, expr, motion.trans, motion.betas, motion.speaking,
                      motion.names, f"{motion.source} through the VQ-VAEs")
