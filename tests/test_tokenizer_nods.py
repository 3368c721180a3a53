"""Nods survive the shipped model's body tokenizers (the VQ-VAE round trip).

A listener's nod after a phrase end is the clearest thing a listener does; the first default
model's listener-body VQ-VAE shrank it from 0.12 rad to 0.007 rad, so the generated
listener could not nod whatever the transformer chose. The motion here is made by the
corpus's own rules (a listener with nods at known times, wander and breathing), encoded and
decoded with the model's ONNX graphs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dyadbot.corpus.calibration import head_angles
from dyadbot.corpus.identity import make_identities
from dyadbot.corpus.motion_rules import MotionParams, Nod, PersonInput, person_motion
from dyadbot.modelformat.parts import part_features, write_part

MODEL = Path(__file__).resolve().parents[1] / "dyadbot" / "models" / "default"
FPS = 30.0
NOD_TIMES = (2.0, 4.1, 6.3, 8.2, 10.4)
EDGE = 12  # frames either side: a nod is 0.5 s wide, so ±0.4 s is before and after it


def _listener_with_nods(role_speaking: bool) -> np.ndarray:
    who = make_identities(0, 1)[0]
    T = int(12 * FPS)
    speaking = np.full(T, role_speaking)
    inp = PersonInput(who, FPS, np.zeros(T), speaking, ~speaking,
                      np.tile([1.0, 0.0, 0.0], (T, 1)),
                      nods=[Nod(t, 0.12) for t in NOD_TIMES])
    poses, _ = person_motion(inp, MotionParams(), np.random.default_rng(3))
    return poses


def _amplitudes(poses: np.ndarray) -> np.ndarray:
    pitch = head_angles(poses)[:, 0]
    f = np.round(np.asarray(NOD_TIMES) * FPS).astype(int)
    return pitch[f] - 0.5 * (pitch[f - EDGE] + pitch[f + EDGE])


@pytest.mark.skipif(not (MODEL / "manifest.json").is_file(), reason="no shipped model")
# The listener's phrase-end nod is the target (>= 80 % kept); a speaker's nods ride on
# speech-driven head motion and keep less (0.75 measured with the second default model,
# 0.67 with the fourth, whose body codes also carry the forearm's turn; the first kept
# 0.00), so the speaker's bound guards against losing them, not a target.
@pytest.mark.parametrize("stream, keep", [("listener_body", 0.8), ("speaker_body", 0.6)])
def test_nods_keep_most_of_their_size_through_the_body_tokenizer(stream, keep):
    from dyadbot.evaluation.ceiling import _round_trip
    from dyadbot.generator import load_model

    model = load_model(MODEL)
    poses = _listener_with_nods(stream.startswith("speaker"))
    out = poses.copy()
    write_part(out, np.zeros((len(out), model.n_expr)), "body",
               _round_trip(model, stream, part_features(poses, None, "body", model.n_expr)))
    before, after = _amplitudes(poses), _amplitudes(out)
    assert before.mean() > 0.08, before  # the nods are there in the input
    kept = after.mean() / before.mean()
    assert kept >= keep, f"{stream}: nods keep {kept:.2f} of their size ({after.round(3)} vs {before.round(3)})"
