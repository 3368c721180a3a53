"""The spoken dialogue of one clip: alternating turns of synthesised phrases on two channels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.corpus.identity import EMOTIONS, Identity
from dyadbot.corpus.speech import PROSODY, SR, Spoken, speak_words
from dyadbot.corpus.text import word_stream
from dyadbot.corpus.turns import TurnTiming, phrase_count, sample_gap, sample_turn_duration

EMOTION_PERSISTENCE = 0.6  # chance that a person keeps the emotion of their previous turn
SECONDS_PER_WORD = 0.39  # trimmed espeak-ng word plus gap at 175 wpm (tuned so turns average 2 s)
END_MARGIN = 0.3  # no speech in the last 0.3 s of a clip


@dataclass(frozen=True)
class Phrase:
    start: float
    end: float
    words: tuple[tuple[str, float, float], ...]  # absolute times
    question: bool


@dataclass(frozen=True)
class Turn:
    speaker: int
    start: float
    end: float
    emotion: str
    loudness: float
    phrases: tuple[Phrase, ...]


@dataclass(frozen=True)
class Dialogue:
    turns: tuple[Turn, ...]
    turn_audio: np.ndarray  # (2, N) float32, the turns only (no backchannels)


def _emotion(rng: np.random.Generator, who: Identity, previous: str | None) -> str:
    if previous is not None and rng.random() < EMOTION_PERSISTENCE:
        return previous
    return EMOTIONS[int(rng.choice(3, p=np.asarray(who.emotion_weights) / sum(who.emotion_weights)))]


def _phrase(rng, who: Identity, emotion: str, loud: float, question: bool, target: float,
            start: float, limit: float) -> tuple[Spoken, bool] | None:
    """A phrase of about `target` s ending before `limit`, and whether it is still a question."""
    pros = PROSODY[emotion]
    per_word = SECONDS_PER_WORD * 175.0 / (who.speed * pros.speed)
    n = max(1, int(round(target / per_word)))
    stream = word_stream(rng, question)
    tokens = [next(stream) for _ in range(n)]
    while tokens:
        sub = np.random.default_rng(rng.integers(2**63))  # same gaps/jitter for each retry
        spoken = speak_words(tokens, who, emotion, loud, question, sub)
        if start + spoken.duration <= limit:
            return spoken, question
        tokens = tokens[:-1]
        question = False
    return None


def plan_dialogue(rng: np.random.Generator, people: tuple[Identity, Identity], duration: float,
                  timing: TurnTiming) -> Dialogue:
    """Turns alternate between the two people until the clip is full."""
    n = int(round(duration * SR))
    audio = np.zeros((2, n), np.float32)
    limit = duration - END_MARGIN
    t = float(rng.uniform(0.3, 1.0))
    speaker = int(rng.integers(2))
    last: list[str | None] = [None, None]
    turns: list[Turn] = []
    while t < limit - 0.5:
        who = people[speaker]
        target = sample_turn_duration(rng, timing)
        emotion = _emotion(rng, who, last[speaker])
        loud = float(rng.uniform(0.8, 1.2))
        k = phrase_count(target, timing)
        pauses = rng.uniform(timing.pause_min, timing.pause_max, k - 1)
        per_phrase = max(0.3, (target - pauses.sum()) / k)
        question = bool(rng.random() < timing.question_rate)
        phrases, at = [], t
        for i in range(k):
            made = _phrase(rng, who, emotion, loud, question and i == k - 1, per_phrase, at, limit)
            if made is None:
                break
            spoken, asked = made
            i0 = int(round(at * SR))
            seg = spoken.samples[: n - i0]
            audio[speaker, i0:i0 + seg.size] += seg
            words = tuple((w, at + s, at + e) for w, s, e in spoken.words)
            phrases.append(Phrase(words[0][1], words[-1][2], words, asked))
            at = words[-1][2] + (pauses[i] if i < k - 1 else 0.0)
        if not phrases:
            break
        turn = Turn(speaker, phrases[0].start, phrases[-1].end, emotion, loud, tuple(phrases))
        turns.append(turn)
        last[speaker] = emotion
        t = max(turn.end + sample_gap(rng, timing), turn.start + 0.5)
        speaker = 1 - speaker
    return Dialogue(tuple(turns), audio)
