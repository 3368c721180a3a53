"""Per-person identities: an espeak-ng voice and an individual motion style, drawn from the seed."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

EMOTIONS = ("neutral", "happy", "sad")

# espeak-ng voices (language + variant) the identities are drawn from; all ship with Debian's
# espeak-ng-data. Male variants get a lower base pitch than female ones (see make_identities).
VOICES = (
    "en-us+m3", "en-us+f2", "en-gb+m1", "en-us+f4", "en-gb-scotland+m5", "en-gb+f3",
    "en-029+m2", "en-us+f1", "en-gb-x-rp+m7", "en-us+f5", "en-us+m6", "en-gb+f4",
)


@dataclass(frozen=True)
class Identity:
    """One synthetic person: voice and individual rates and sizes of the rules."""

    name: str
    voice: str  # espeak-ng -v
    pitch: int  # espeak-ng -p base (0..99)
    speed: int  # espeak-ng -s, words per minute
    gesture_rate: float  # probability that a stroke candidate becomes a beat gesture
    gesture_amplitude: float  # multiplier of the BEAT2-calibrated stroke size
    hand: str  # "right", "left" or "both": the preferred gesturing hand
    nod_rate: float  # probability of a listener nod after the partner's phrase end
    nod_amplitude: float  # radians of a listener nod
    nod_delay: float  # seconds from the partner's phrase end to the nod's lowest point
    backchannel_rate: float  # probability of a backchannel at a Ward & Tsukahara cue
    vocal_fraction: float  # share of backchannels that are vocal (the rest are nods only)
    smile_rate: float  # probability of smiling at a rise of the partner's pitch
    lean: float  # radians of forward lean while listening
    breath_period: float  # seconds per breath
    emotion_weights: tuple[float, float, float]  # P(neutral, happy, sad) of a new utterance

    def to_dict(self) -> dict:
        d = asdict(self)
        d["emotion_weights"] = list(self.emotion_weights)
        return d


def make_identities(seed: int, n: int = 8) -> list[Identity]:
    """`n` identities drawn from their own stream of `seed` (independent of the clips)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1_000_003]))
    order = rng.permutation(len(VOICES))
    out = []
    for i in range(n):
        voice = VOICES[order[i % len(VOICES)]]
        female = "+f" in voice
        w = rng.dirichlet([6.0, 3.0, 1.5])
        out.append(Identity(
            name=f"id{i:02d}", voice=voice,
            pitch=int(rng.integers(58, 72) if female else rng.integers(44, 56)),
            speed=int(rng.integers(150, 186)),
            gesture_rate=round(float(rng.uniform(0.45, 0.9)), 3),
            gesture_amplitude=round(float(rng.uniform(0.7, 1.3)), 3),
            hand=str(rng.choice(["right", "right", "left", "both"])),
            nod_rate=round(float(rng.uniform(0.3, 0.8)), 3),
            nod_amplitude=round(float(rng.uniform(0.08, 0.18)), 3),
            nod_delay=round(float(rng.uniform(0.2, 0.45)), 3),
            backchannel_rate=round(float(rng.uniform(0.25, 0.9)), 3),
            vocal_fraction=round(float(rng.uniform(0.4, 0.85)), 3),
            smile_rate=round(float(rng.uniform(0.3, 0.8)), 3),
            lean=round(float(rng.uniform(0.03, 0.09)), 3),
            breath_period=round(float(rng.uniform(3.3, 5.0)), 3),
            emotion_weights=tuple(round(float(x), 3) for x in w),
        ))
    return out
