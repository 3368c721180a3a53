"""Which rule events happen: backchannels, nods, smiles and beat gestures, from audio cues.

Every decision reads cues from the synthesised audio (dyadbot.audio features of a person's
own channel) and draws from the clip's seeded generator with the identity's own rate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dyadbot.corpus import cues
from dyadbot.corpus.dialogue import Turn
from dyadbot.corpus.identity import Identity
from dyadbot.corpus.motion_rules import GESTURE, MotionParams, Nod, Smile, Stroke
from dyadbot.corpus.text import BACKCHANNELS


@dataclass(frozen=True)
class ReactionParams:
    """Timings of the reactions (seconds)."""

    backchannel_wait: float = 0.7  # Ward & Tsukahara (2000): 700 ms after the low-pitch onset
    backchannel_refractory: float = 0.8  # ... none within the preceding 800 ms
    backchannel_nod_share: float = 0.5  # vocal backchannels that also get a nod
    backchannel_nod_lag: float = 0.15  # nod lowest point after the backchannel starts
    nod_only_lag: float = 0.2
    min_nod_spacing: float = 0.55  # nods of one person never overlap
    accent_nod_share: float = 0.5  # a speaker nods on an accent with this x their nod_rate
    smile_latency: float = 0.3  # a listener's smile starts this long after the pitch rise
    smile_hold: tuple[float, float] = (0.6, 1.4)
    smile_gain: tuple[tuple[str, float], ...] = (("neutral", 1.0), ("happy", 1.3), ("sad", 0.4))
    stroke_interval: float = 0.7  # s between stroke candidates (BEAT2: 1.6 wrist peaks/s/hand)
    stroke_loudness: tuple[float, float] = (0.3, 1.2)  # loudness range mapped to stroke size

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Backchannel:
    listener: int
    time: float  # start of the token (or the cue time for a nod-only backchannel)
    token: str | None  # None: nod only
    cue: tuple[float, float]  # the low-pitch region (onset, duration)
    turn: int  # index of the speaker's turn


def busy(turns: tuple[Turn, ...], person: int, a: float, b: float, margin: float = 0.1) -> bool:
    """Does `person` hold the floor anywhere in [a, b] (± margin)?"""
    return any(t.speaker == person and t.start - margin < b and a < t.end + margin for t in turns)


def turn_at(turns: tuple[Turn, ...], speaker: int, time: float) -> int | None:
    for i, t in enumerate(turns):
        if t.speaker == speaker and t.start <= time <= t.end:
            return i
    return None


def choose_backchannels(rng: np.random.Generator, turns: tuple[Turn, ...],
                        regions: list[list[tuple[float, float]]], people: tuple[Identity, Identity],
                        durations: dict[str, float], clip_end: float,
                        p: ReactionParams) -> list[Backchannel]:
    """Ward & Tsukahara: after a low-pitch region, the listener may backchannel 700 ms later."""
    out: list[Backchannel] = []
    last = [-np.inf, -np.inf]
    for speaker in (0, 1):
        q = 1 - speaker
        who = people[q]
        for onset, dur in regions[speaker]:
            k = turn_at(turns, speaker, onset)
            draw, vocal_draw, token_i = rng.random(), rng.random(), int(rng.integers(len(BACKCHANNELS)))
            if k is None or draw >= who.backchannel_rate:
                continue
            t = onset + p.backchannel_wait
            vocal = vocal_draw < who.vocal_fraction
            token = BACKCHANNELS[token_i] if vocal else None
            length = durations[token] if token else 0.3
            if (onset + 0.11 - last[q] < p.backchannel_refractory or t + length > clip_end
                    or busy(turns, q, t, t + length) or t > turns[k].end + 0.3):
                continue
            out.append(Backchannel(q, t, token, (onset, dur), k))
            last[q] = t
    return sorted(out, key=lambda b: (b.time, b.listener))


def space_nods(nods: list[tuple[Nod, object]], spacing: float) -> list[tuple[Nod, object]]:
    """Keep nods in time order, dropping any closer than `spacing` to the one kept before."""
    kept, last = [], -np.inf
    for n, tag in sorted(nods, key=lambda x: x[0].time):
        if n.time - last >= spacing:
            kept.append((n, tag))
            last = n.time
    return kept


def stroke_hand(rng: np.random.Generator, preferred: str) -> str:
    """Preferred hand 75 % (both: half the strokes two-handed), else the other or both."""
    r = rng.random()
    if preferred == "both":
        return "both" if r < 0.5 else ("right" if r < 0.75 else "left")
    other = "left" if preferred == "right" else "right"
    return preferred if r < 0.75 else (other if r < 0.9 else "both")


def choose_strokes(rng: np.random.Generator, onset: np.ndarray, loud: np.ndarray, mask: np.ndarray,
                   turns: tuple[Turn, ...], speaker: int, who: Identity, fps: float,
                   cp: cues.CueParams, mp: MotionParams, p: ReactionParams) -> list[Stroke]:
    """Beat gestures on onset-strength peaks of the speaker's channel, sized by loudness."""
    out = []
    for f in cues.stroke_candidates(onset, mask, fps, p.stroke_interval, cp):
        keep, hand = rng.random() < who.gesture_rate, stroke_hand(rng, who.hand)
        k = turn_at(turns, speaker, f / fps)
        if not keep or k is None:
            continue
        emotion = turns[k].emotion
        gain = GESTURE[emotion][2]
        size = mp.stroke_size * who.gesture_amplitude * gain * float(np.clip(loud[f], *p.stroke_loudness))
        out.append(Stroke(f / fps, round(size, 4), hand, emotion))
    return out


def smile_gain(p: ReactionParams, emotion: str) -> float:
    return dict(p.smile_gain)[emotion]


def choose_smiles(rng: np.random.Generator, rises: np.ndarray, turns: tuple[Turn, ...], speaker: int,
                  who: Identity, fps: float, clip_end: float, mp: MotionParams,
                  p: ReactionParams) -> list[tuple[Smile, int]]:
    """The listener smiles at the speaker's pitch rises (rate by identity and emotion)."""
    q = 1 - speaker
    out, free_at = [], -np.inf
    for f in rises:
        draw, size, hold = rng.random(), rng.uniform(0.6, 1.0), rng.uniform(*p.smile_hold)
        k = turn_at(turns, speaker, f / fps)
        if k is None:
            continue
        t = f / fps + p.smile_latency
        if (draw >= min(1.0, who.smile_rate * smile_gain(p, turns[k].emotion)) or t < free_at
                or busy(turns, q, t, t + mp.smile_rise) or t + mp.smile_rise > clip_end):
            continue
        out.append((Smile(round(t, 4), round(mp.smile_size * size, 4), round(hold, 3)), k))
        free_at = t + mp.smile_rise + hold + mp.smile_decay + 0.2
    return out
