"""A tiny sentence generator: words for the synthetic speech, with the stressed ones marked."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_WORDS = {
    "det": ("the", "a", "this", "that", "my", "your", "some"),
    "pron": ("I", "you", "we", "they", "she", "he"),
    "adj": ("little", "yellow", "quiet", "happy", "early", "funny", "strange", "lovely",
            "heavy", "simple", "broken", "wonderful"),
    "noun": ("garden", "window", "morning", "picture", "kitchen", "river", "letter",
             "music", "dinner", "teacher", "weekend", "city", "story", "table", "market"),
    "verb": ("found", "painted", "opened", "carried", "noticed", "started", "visited",
             "cooked", "finished", "wanted", "remembered", "followed"),
    "adv": ("really", "quickly", "always", "never", "maybe", "almost", "slowly"),
    "prep": ("in", "on", "near", "after", "with", "behind"),
    "conj": ("and", "but", "so", "because"),
}
_STRESSED = frozenset({"adj", "noun", "verb", "adv"})
_TEMPLATES = (
    ("pron", "verb", "det", "noun"),
    ("det", "adj", "noun", "verb", "prep", "det", "noun"),
    ("pron", "adv", "verb", "det", "adj", "noun"),
    ("det", "noun", "prep", "det", "noun", "verb", "adv"),
    ("pron", "verb", "det", "noun", "prep", "det", "adj", "noun"),
)
_QUESTIONS = (("did", "you"), ("do", "they"), ("was", "it"))
BACKCHANNELS = ("mm-hm", "yeah", "right", "uh-huh", "okay")


@dataclass(frozen=True)
class Token:
    """One word to speak and whether it carries a pitch accent."""

    text: str
    stressed: bool


def clause(rng: np.random.Generator, question: bool = False) -> list[Token]:
    """One clause from a random template; a question starts with an auxiliary."""
    tpl = _TEMPLATES[int(rng.integers(len(_TEMPLATES)))]
    out = [Token(w, False) for w in _QUESTIONS[int(rng.integers(len(_QUESTIONS)))]] if question else []
    for pos in tpl[1:] if question else tpl:
        words = _WORDS[pos]
        # content words carry an accent most of the time, function words never
        out.append(Token(words[int(rng.integers(len(words)))],
                         pos in _STRESSED and bool(rng.random() < 0.7)))
    return out


def word_stream(rng: np.random.Generator, question: bool = False):
    """Endless tokens: clauses joined by conjunctions."""
    yield from clause(rng, question)
    while True:
        yield Token(_WORDS["conj"][int(rng.integers(len(_WORDS["conj"])))], False)
        yield from clause(rng)
