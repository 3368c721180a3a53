"""Who speaks, live: the generator's voice activity and turn logic, taken causally."""

from __future__ import annotations

import numpy as np
import pytest
from live_helpers import MODEL, SR, conversation

from dyadbot.generator import GenerationSettings, SamplingSettings, load_model
from dyadbot.generator.roles import RoleTracker, step_flags
from dyadbot.live.generator import LiveGenerator


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def _live(model, audio, block=160):
    g = LiveGenerator(model, GenerationSettings(SamplingSettings(seed=0)), sr=SR)
    wins = []
    for i in range(0, audio.shape[1], block):
        wins += g.push(audio[:, i:i + block])[0]
    wins += g.finish()
    speaker = np.concatenate([w.speaker for w in wins])
    speaking = np.concatenate([w.speaking for w in wins], axis=1)
    return speaker, speaking, np.concatenate([w.features for w in wins], axis=1)


def test_a_cough_does_not_swap_roles_but_a_real_turn_does(model):
    # A talks; B makes a 0.3 s sound while A pauses (a cough, an "mm"); then B takes the turn
    audio = conversation(7.0, [(0, 0.2, 1.9), (1, 2.0, 2.3), (0, 2.5, 3.8), (1, 4.1, 6.8)])
    speaker, speaking, _ = _live(model, audio)
    t = np.arange(speaker.size) / 30.0
    assert speaking[1, (t > 2.05) & (t < 2.25)].any(), "the burst should be heard as B's voice"
    assert np.all(speaker[t < 4.1] == 0), "a 0.3 s burst must not take the turn"
    swap = t[np.flatnonzero(speaker == 1)[0]]
    # the turn is B's once B has spoken alone for min_turn_steps (4 steps = 0.53 s) and the
    # voice activity has decided (0.2-0.5 s); a step is made 0.3 s of audio after its frames
    # (look-ahead), so in motion time the swap lands 0.53 + 0.2 - 0.3 s or more after B starts
    assert 4.1 + 0.2 <= swap <= 4.1 + 1.1, swap
    assert np.all(speaker[t > swap] == 1)


def test_live_turn_comes_min_turn_steps_after_the_offline_one(model):
    """Same flags, same tracker: live takes the swap at the step it is decided, offline dates
    it back to the first step of the run."""
    flags = np.zeros((2, 120), bool)
    flags[0, :40] = True
    flags[1, 44:48] = True  # one step alone: no turn
    flags[1, 60:] = True
    steps = step_flags(flags, 4)
    offline = RoleTracker(4).push(steps, final=True)
    tr, live = RoleTracker(4), []
    for k in range(steps.shape[1]):
        tr.push(steps[:, k:k + 1])
        live.append(tr.speaker)
    assert offline.index(1) == 15 and live.index(1) == 15 + 3
    assert 1 not in offline[:15] and 1 not in live[:18]


def test_live_motion_does_not_depend_on_how_the_audio_arrives(model):
    audio = conversation(3.0, [(0, 0.2, 2.8)])
    _, _, a = _live(model, audio, block=160)
    _, _, b = _live(model, audio, block=997)
    assert a.shape == b.shape == (2, 90, a.shape[2])
    np.testing.assert_array_equal(a, b)
