"""Per-frame static word embeddings from wordllama's bundled l2_supercat table.

The wordllama wheel ships `weights/l2_supercat_256.safetensors` (32,000 Llama-2 tokens x 256)
and `tokenizers/l2_supercat_tokenizer_config.json`. It is loaded with downloads disabled
and HF_HUB_OFFLINE=1; `cache_dir` points at the package folder itself, because wordllama
0.4.0 looks for a bundled tokenizer in `tokenizer/` (singular) and would otherwise fail
offline. A word's vector is the mean of its tokens' vectors (lower-cased, outer
punctuation stripped), L2-normalised; the 256 dims are Matryoshka-trained, so 64 or 128
leading dims can be used instead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import string
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Protocol

import numpy as np

from dyadbot.audio.errors import AudioError
from dyadbot.audio.transcript import Word

TEXT_DIMS = (64, 128, 256)


class Embedder(Protocol):
    """Anything that maps words to (N, dim) float32 vectors."""

    dim: int

    def embed(self, words: Sequence[str]) -> np.ndarray: ...


@dataclass(frozen=True)
class TextFrames:
    """Per-frame text features: `embedding` (T, D) float32 and `mask` (T,) bool."""

    embedding: np.ndarray
    mask: np.ndarray


class WordEmbedder:
    """wordllama's bundled static embeddings, pooled per word; never downloads anything."""

    def __init__(self, dim: int = 256) -> None:
        if dim not in TEXT_DIMS:
            raise AudioError(f"text embedding dim {dim} is not available; use one of {TEXT_DIMS}")
        self.dim = dim

    def embed(self, words: Sequence[str]) -> np.ndarray:
        """(N, dim) unit vectors; a word with nothing left after clean-up gets zeros."""
        cleaned = [normalise_word(w) for w in words]
        out = np.zeros((len(cleaned), self.dim), dtype=np.float32)
        keep = [i for i, w in enumerate(cleaned) if w]
        if keep:
            vecs = _model(self.dim).embed([cleaned[i] for i in keep], norm=True)
            out[keep] = np.nan_to_num(np.asarray(vecs, dtype=np.float32))
        return out


def normalise_word(word: str) -> str:
    """Lower-case and strip surrounding punctuation ("Hello," -> "hello"; "don't" stays)."""
    return word.strip().strip(string.punctuation + "“”‘’«»…").strip().lower()


def text_frames(words: Sequence[Word] | None, n_frames: int, fps: float,
                embedder: Embedder | None, dim: int) -> TextFrames:
    """Frame i (time i / fps) inside a word, start <= t < end, gets that word's vector.

    A word too short to contain a frame time gets the frame nearest its midpoint; where
    words overlap the later one wins. No words (None or []) gives zeros and an all-false
    mask without loading any embeddings.
    """
    emb = np.zeros((n_frames, dim), dtype=np.float32)
    mask = np.zeros(n_frames, dtype=bool)
    if not words or n_frames == 0:
        return TextFrames(emb, mask)
    embedder = embedder if embedder is not None else WordEmbedder(dim)
    if embedder.dim != dim:
        raise AudioError(f"the word embedder gives {embedder.dim} dims but the feature "
                         f"config asks for {dim}; make them match")
    unique = sorted({w.text for w in words})
    table = dict(zip(unique, embedder.embed(unique), strict=True))
    eps = 1e-9
    for w in words:
        i0 = max(int(np.ceil(w.start * fps - eps)), 0)
        i1 = min(int(np.ceil(w.end * fps - eps)), n_frames)
        if i1 <= i0:
            mid = int(np.floor((w.start + w.end) / 2 * fps + 0.5))
            if not 0 <= mid < n_frames:
                continue
            i0, i1 = mid, mid + 1
        emb[i0:i1] = table[w.text]
        mask[i0:i1] = True
    return TextFrames(emb, mask)


@lru_cache(maxsize=3)
def _model(dim: int):
    """Load the bundled wordllama table once per dim, offline."""
    with _offline(), _keep_root_logging():
        import wordllama
        from wordllama import WordLlama

        package = Path(wordllama.__file__).parent
        try:
            return WordLlama.load(config="l2_supercat", dim=256,
                                  trunc_dim=None if dim == 256 else dim,
                                  cache_dir=package, disable_download=True)
        except FileNotFoundError as err:
            raise AudioError(f"wordllama's bundled embeddings are missing ({err}); "
                             "reinstall it with `pip install --force-reinstall wordllama`"
                             ) from None


@contextlib.contextmanager
def _offline() -> Iterator[None]:
    """HF_HUB_OFFLINE=1 while loading, so no hub client can reach out."""
    saved = os.environ.get("HF_HUB_OFFLINE")
    os.environ["HF_HUB_OFFLINE"] = "1"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("HF_HUB_OFFLINE", None)
        else:
            os.environ["HF_HUB_OFFLINE"] = saved


@contextlib.contextmanager
def _keep_root_logging() -> Iterator[None]:
    """Undo the logging.basicConfig(level=INFO) that importing wordllama performs."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    try:
        yield
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)
