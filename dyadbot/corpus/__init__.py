"""Synthetic two-person conversation corpus and corpus loaders (see docs/corpus.md).

    from dyadbot.corpus import CorpusSpec, synth_corpus, iter_clips, iter_beat2
    synth_corpus(CorpusSpec(Path("corpus"), hours=0.5, seed=0))
    for clip in iter_clips("corpus"):       # validated; bad clips are skipped with a warning
        clip.motion, clip.audio, clip.words, clip.events
"""

from dyadbot.corpus.clip import Clip, RuleParams, build_clip
from dyadbot.corpus.dataset import (
    CorpusClip,
    CorpusSkipSummary,
    LoadReport,
    SkippedClip,
    iter_beat2,
    iter_clips,
    load_clip,
)
from dyadbot.corpus.events import COLUMNS, KINDS, Event, read_events
from dyadbot.corpus.identity import Identity, make_identities
from dyadbot.corpus.writer import CorpusSpec, synth_corpus

__all__ = [
    "COLUMNS", "KINDS", "Clip", "CorpusClip", "CorpusSkipSummary", "CorpusSpec", "Event",
    "Identity", "LoadReport", "RuleParams", "SkippedClip", "build_clip", "iter_beat2",
    "iter_clips", "load_clip", "make_identities", "read_events", "synth_corpus",
]
