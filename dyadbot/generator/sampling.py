"""Drawing a code from one stream's logits in numpy: temperature, top-k, seeded generator.

The same rule as the torch reference (`dyadbot.training.sampling.draw`): temperature 0 (or
top-k 1) takes the argmax; otherwise logits / temperature, everything below the k-th largest
masked (ties kept), softmax, one draw. Draws come from one `numpy.random.Generator` seeded
per conversation, consumed in schedule order, so a seed gives the same motion every time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dyadbot.generator.errors import ConversationError

# the listener's streams are drawn this much cooler than the speaker's (measured: the
# listener nods more on cue and comes closer to real listeners; decision 30)
DEFAULT_LISTENER_SCALE = 0.7
MAX_LISTENER_SCALE = 2.0


def listener_scale_problem(s: float) -> str | None:
    """Why `s` cannot be a listener scale (one line), or None (sampling, evaluate, live)."""
    ok = np.isfinite(s) and 0 <= s <= MAX_LISTENER_SCALE
    return None if ok else f"must be within 0–{MAX_LISTENER_SCALE:g}, got {s:g}"


@dataclass(frozen=True)
class SamplingSettings:
    """temperature 0 means greedy; top_k 0 means the whole codebook; the listener's streams
    are drawn at temperature × listener_scale."""

    temperature: float = 1.0
    top_k: int = 0
    seed: int = 0
    listener_scale: float = DEFAULT_LISTENER_SCALE

    def __post_init__(self) -> None:
        if not np.isfinite(self.temperature) or self.temperature < 0:
            raise ConversationError(f"--temperature must be a number >= 0, got {self.temperature}")
        if problem := listener_scale_problem(self.listener_scale):
            raise ConversationError(f"--listener-scale {problem}")
        if self.top_k < 0:
            raise ConversationError(f"--top-k must be >= 0 (0 = whole codebook), got {self.top_k}")

    @property
    def greedy(self) -> bool:
        return self.temperature <= 0 or self.top_k == 1

    def stream_temperature(self, stream: str) -> float:
        """The temperature one stream (`parts.TOKEN_ORDER` name) is drawn at."""
        return self.temperature * (self.listener_scale if stream.startswith("listener") else 1.0)

    def generator(self) -> np.random.Generator:
        return np.random.default_rng(self.seed)


def draw(logits: np.ndarray, s: SamplingSettings, rng: np.random.Generator) -> int:
    """(K,) logits → one code."""
    return draw_with(logits, s.greedy, s.temperature, s.top_k, rng)


def draw_with(logits: np.ndarray, greedy: bool, temperature: float, top_k: int,
              rng: np.random.Generator) -> int:
    """`draw` with the settings unpacked (the chain sampler's per-slot call). The same
    numbers as the plain expressions: in place on one float64 copy, and no division when
    the temperature is 1 (x / 1.0 is x)."""
    if greedy:
        return int(np.argmax(logits))
    z = logits.astype(np.float64)
    if temperature != 1.0:
        z /= temperature
    n = z.size
    if 0 < top_k < n:
        kth = np.partition(z, n - top_k)[n - top_k]
        z[z < kth] = -np.inf
    z -= z.max()
    np.exp(z, out=z)
    np.add.accumulate(z, out=z)  # the cdf (np.cumsum without its Python layer)
    i = int(z.searchsorted(rng.random() * z[-1], side="right"))
    return min(i, n - 1)


def draw_rows(logits: np.ndarray, greedy: bool, temperature: float, top_k: int,
              rng: np.random.Generator) -> np.ndarray:
    """(D, L) logits of one vector code (FSQ, decision 26) → (D,) level indices: `draw_with`'s
    rule applied to each row on its own, with one uniform draw per row in row order."""
    if greedy:
        return np.argmax(logits, axis=1).astype(np.int64)
    return draw_rows_at(logits, False, temperature, top_k, rng.random(logits.shape[0]))


def draw_rows_at(logits: np.ndarray, greedy: bool, temperature: float, top_k: int,
                 uniform: np.ndarray) -> np.ndarray:
    """(D, L) logits and (D,) uniforms in (0, 1) → (D,) level indices: `draw_rows`' rule with
    the uniforms given (the copula's correlated ones, decision 27) instead of drawn."""
    if greedy:
        return np.argmax(logits, axis=1).astype(np.int64)
    z = logits.astype(np.float64)
    if temperature != 1.0:
        z /= temperature
    d, n = z.shape
    if 0 < top_k < n:
        kth = np.partition(z, n - top_k, axis=1)[:, n - top_k]
        z[z < kth[:, None]] = -np.inf
    z -= z.max(axis=1, keepdims=True)
    np.exp(z, out=z)
    np.cumsum(z, axis=1, out=z)
    u = np.asarray(uniform, np.float64) * z[:, -1]
    return np.minimum((z <= u[:, None]).sum(axis=1), n - 1).astype(np.int64)


def component_rows(row: np.ndarray, components: int, dims: int, greedy: bool,
                   temperature: float, rng: np.random.Generator) -> np.ndarray:
    """A mixture head's packed (K·(1 + D·L),) logits of one stream (decision 32) → the (D, L)
    number logits of one component, picked by `draw_with` from the K mixture logits (greedy:
    the likeliest): the numbers are then drawn from that component alone, never between two."""
    packed = row.reshape(components, -1)
    k = draw_with(packed[:, 0], greedy, temperature, 0, rng)
    return packed[k, 1:].reshape(dims, -1)
