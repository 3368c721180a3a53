"""Turn timing: turn lengths and the gaps (or overlaps) between turns.

Levinson & Torreira (2015, *Timing in turn-taking*): turns last about 2 s on average, the
gap between turns is about 200 ms, and a minority of transitions overlap. Turn durations are
log-normal with that mean; gaps are normal around 200 ms, so about a fifth are overlaps.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class TurnTiming:
    """Parameters of the turn-taking sampler (seconds)."""

    turn_mean: float = 2.0  # mean turn duration (Levinson & Torreira 2015)
    turn_sigma: float = 0.45  # shape of the log-normal turn duration
    turn_min: float = 0.6
    turn_max: float = 6.0
    gap_mean: float = 0.2  # modal gap between turns (Levinson & Torreira 2015)
    gap_sd: float = 0.25  # P(gap < 0) = 21 %: overlapping transitions
    gap_min: float = -0.45
    gap_max: float = 1.2
    pause_min: float = 0.25  # pause between phrases inside a turn
    pause_max: float = 0.6
    two_phrases_above: float = 2.0  # a turn longer than this is split into two phrases
    three_phrases_above: float = 3.8
    question_rate: float = 0.2  # share of turns that end in a question (final pitch rise)

    def to_dict(self) -> dict:
        return asdict(self)


def sample_turn_duration(rng: np.random.Generator, p: TurnTiming) -> float:
    """Target speaking time of one turn."""
    mu = np.log(p.turn_mean) - p.turn_sigma ** 2 / 2  # so that the mean is turn_mean
    return float(np.clip(rng.lognormal(mu, p.turn_sigma), p.turn_min, p.turn_max))


def sample_gap(rng: np.random.Generator, p: TurnTiming) -> float:
    """Floor-transfer offset: next turn start minus this turn's end (negative = overlap)."""
    return float(np.clip(rng.normal(p.gap_mean, p.gap_sd), p.gap_min, p.gap_max))


def phrase_count(duration: float, p: TurnTiming) -> int:
    """How many phrases (separated by pauses) a turn of this length has."""
    return 1 + int(duration > p.two_phrases_above) + int(duration > p.three_phrases_above)
