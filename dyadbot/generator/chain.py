"""The chain sampler: the manifest's stage/slot schedule stepped through the KV cache in ONNX.

Per window step t, for each stage, for each slot k: feed the slot's content token at position
t·n_slots + k with step t's conditioning, then draw each of the slot's target streams from
its slice of the logits (docs/chain-transformer.md). Consecutive slots whose content tokens
are already known go into one call. The cache holds at most `block_steps` steps; when it is
full a fresh cache is primed with the last `overlap` steps' tokens (one call per stage), and
`reset(history)` primes one with given tokens, which is how role swaps carry history over.

With a style guidance g ≠ 1 (emotion editing, docs/generator.md) every call runs twice, on two
caches: once with the edited conditioning and once with the conversation's own, and codes are
drawn from own + g · (edited − own) logits (classifier-free guidance, on the style input).

With vector codes (FSQ tokenizers, decision 26) a stream's code at a step is D level indices:
a slot feeds its D numbers as one token, and each number is drawn from its own L logits,
plus — where the model has one — its transition prior's logits given the stream's previous
code (the conversation's previous step; BOS where there is none). A model with a copula
(decision 27) draws a step's numbers together: one standard normal per number at the start
of the step, turned into correlated uniforms by its copula graph, and each number takes the
level where its cumulative probability passes its uniform. A model with a mixture head
(decision 32) first picks one of K components of a stream from its mixture logits and then
draws the numbers from that component's.
"""

from __future__ import annotations

import numpy as np

from dyadbot.generator.model import GeneratorModel, StageSpec
from dyadbot.generator.sampling import (
    SamplingSettings,
    component_rows,
    draw_rows,
    draw_rows_at,
    draw_with,
)
from dyadbot.modelformat.parts import TOKEN_ORDER
from dyadbot.modelformat.step_cache import STACKED, cache_names

N_STREAMS = len(TOKEN_ORDER)


def call_groups(stage: StageSpec) -> list[list[int]]:
    """Runs of consecutive slots that can be fed in one call (no slot needs a token that
    another slot of the same run predicts)."""
    groups: list[list[int]] = []
    for k, slot in enumerate(stage.slots):
        pending = {t for j in (groups[-1] if groups else []) for t in stage.slots[j].targets}
        if groups and not (slot.lag == 0 and slot.content in pending):
            groups[-1].append(k)
        else:
            groups.append([k])
    return groups


class ChainSampler:
    """Samples one step of the five streams' codes at a time from per-step conditioning."""

    def __init__(self, model: GeneratorModel, sampling: SamplingSettings, overlap: int,
                 guidance: float = 1.0):
        self.model, self.spec, self.sampling = model, model.chain, sampling
        self.rng = sampling.generator()
        # per stream: its temperature, and whether it is drawn greedily (worked out once)
        self.temperatures = [sampling.stream_temperature(s) for s in TOKEN_ORDER]
        self.greedy = [sampling.greedy or t <= 0 for t in self.temperatures]
        s = self.spec.block_steps
        self.overlap = int(min(max(overlap, 0), s - 1))
        self.guidance = float(guidance)
        # conditioning branches: the one given, and with guidance the conversation's own
        self.branches = 1 if self.guidance == 1.0 else 2
        shape = self.spec.code_shape  # () or (D,): one stream's code at one step
        self.codes = np.zeros((s, N_STREAMS, *shape), np.int64)  # codes of the steps in the cache
        self.cond = np.zeros((s, self.branches, self.spec.d_model), np.float32)
        self.n = 0
        self.previous: np.ndarray | None = None  # the codes of the step before the next one
        self.groups = [call_groups(st) for st in self.spec.stages]
        # the cache's input and output names per stage: stacked (L, 1, H, P, hd) or one
        # (1, H, P, hd) tensor per layer (dyadbot.modelformat.step_cache)
        self.cache_io = [model.caches[st.graph] for st in self.spec.stages]
        self.outputs = [["logits", *outs] for _, outs in self.cache_io]
        self.caches = self._empty_caches()
        # per stage, per call group: (its slot indices, [(row of the call's logits, target
        # stream, logit columns)]): what `step` needs per call, worked out once
        offs, sizes = self.spec.offsets, self.spec.widths
        self.plans = [[(group,
                        [(j, x, slice(offs[x], offs[x] + sizes[x]))
                         for j, k in enumerate(group) for x in st.slots[k].targets])
                       for group in groups]
                      for st, groups in zip(self.spec.stages, self.groups, strict=True)]

    def _empty_caches(self) -> list[list[tuple[np.ndarray, ...]]]:
        """Per branch, per stage: an empty KV cache."""
        return [[self._empty(i) for i in range(len(self.spec.stages))] for _ in range(self.branches)]

    def _empty(self, i: int) -> tuple[np.ndarray, ...]:
        c, names = self.spec, self.cache_io[i][0]
        stacked = names == cache_names(STACKED, c.n_layers)[0]
        shape = (c.n_layers, 1, c.n_heads, 0, c.head_dim) if stacked else (1, c.n_heads, 0, c.head_dim)
        return tuple(np.zeros(shape, np.float32) for _ in names)

    def _token(self, stage: StageSpec, k: int, previous, current):
        """Input id of slot k: its stream's code of this step (`current`, -1 where not sampled
        yet) or, for a lag-1 slot, of the step before (`previous`; None at step 0: BOS).
        With vector codes, the (D,) level ids (`current` holds None where not sampled)."""
        slot = stage.slots[k]
        if self.spec.vector:
            if slot.lag:
                if previous is None:
                    return np.full(self.spec.code_dims, self.spec.bos_id, np.int64)
                return np.asarray(previous[slot.content], np.int64)
            if current[slot.content] is None:
                raise RuntimeError(f"stage {stage.name}: slot {k} needs a code not sampled yet")
            return np.asarray(current[slot.content], np.int64)
        if slot.lag:
            if previous is None:
                return self.spec.bos_id
            return int(previous[slot.content]) + self.spec.offsets[slot.content]
        code = current[slot.content]
        if code < 0:
            raise RuntimeError(f"stage {stage.name}: slot {k} needs a code not sampled yet")
        return int(code) + self.spec.offsets[slot.content]

    def _call(self, i: int, tokens: list, position: int, cond: np.ndarray) -> np.ndarray:
        """One call of stage i: (n,) tokens ((n, D) vector codes) with their (B, n, d)
        conditioning per branch →
        (n, V) logits (guided where there are two branches)."""
        graph = self.spec.stages[i].graph
        sess = self.model.one_token_session(graph) if len(tokens) == 1 else self.model.graph(graph)
        logits = []
        for b in range(self.branches):
            feed = {"tokens": np.array([tokens], np.int64), "position": np.array(position, np.int64),
                    "cond": np.ascontiguousarray(cond[b][None], np.float32)}
            feed.update(zip(self.cache_io[i][0], self.caches[b][i], strict=True))
            out = sess.run(self.outputs[i], feed)
            self.caches[b][i] = tuple(out[1:])
            logits.append(out[0][0])
        if self.branches == 1:
            return logits[0]
        edited, own = logits
        return own + self.guidance * (edited - own)

    def reset(self, codes: np.ndarray | None = None, cond: np.ndarray | None = None) -> None:
        """A fresh cache, primed with (H, 5) known codes and their (H, B, d) conditioning
        ((H, d) with one branch)."""
        self.caches = self._empty_caches()
        self.n = 0
        if codes is None or len(codes) == 0:
            self.previous = None
            return
        h = len(codes)
        self.codes[:h] = codes
        self.previous = np.array(codes[-1], np.int64)
        self.cond[:h] = np.asarray(cond, np.float32).reshape(h, self.branches, -1)
        per_branch = self.cond[:h].transpose(1, 0, 2)  # (B, H, d)
        for i, st in enumerate(self.spec.stages):
            toks = [self._token(st, k, self.codes[t - 1] if t else None, self.codes[t])
                    for t in range(h) for k in range(st.n_slots)]
            self._call(i, toks, 0, np.repeat(per_branch, st.n_slots, axis=1))
        self.n = h

    def step(self, cond: np.ndarray) -> np.ndarray:
        """Sample the next step's (5,) codes (TOKEN_ORDER; (5, D) vector codes) given its
        (d,) conditioning, or (B, d): one row per branch."""
        if self.n == self.spec.block_steps:
            keep, previous = self.n - self.overlap, self.previous
            self.reset(self.codes[keep:].copy(), self.cond[keep:].copy())
            self.previous = previous  # the step before is the same however the cache is cut
        t = self.n
        samp, rng = self.sampling, self.rng
        greedy, temps, top_k = self.greedy, self.temperatures, samp.top_k
        vector = self.spec.vector
        previous = (self.codes[t - 1] if vector else self.codes[t - 1].tolist()) if t else None
        current = [None if vector else -1] * N_STREAMS
        cond = np.asarray(cond, np.float32).reshape(self.branches, -1)
        row = np.ascontiguousarray(cond[:, None])  # (B, 1, d)
        prior = self._prior()
        uniform = None if samp.greedy else self._uniforms()
        for i, st in enumerate(self.spec.stages):
            for group, draws in self.plans[i]:
                toks = [self._token(st, k, previous, current) for k in group]
                n = len(toks)
                logits = self._call(i, toks, t * st.n_slots + group[0],
                                    row if n == 1 else np.repeat(row, n, axis=1))
                for j, x, cols in draws:
                    if vector:
                        rows = self._numbers(logits[j, cols], greedy[x], temps[x])
                        if prior is not None:
                            rows = rows + prior[x]
                        current[x] = (draw_rows(rows, greedy[x], temps[x], top_k, rng)
                                      if uniform is None else
                                      draw_rows_at(rows, greedy[x], temps[x], top_k, uniform[x]))
                    else:
                        current[x] = draw_with(logits[j, cols], greedy[x], temps[x], top_k, rng)
        codes = np.asarray(current, np.int64)
        self.codes[t], self.cond[t] = codes, cond
        self.previous = codes
        self.n += 1
        return codes

    def _numbers(self, row: np.ndarray, greedy: bool, temperature: float) -> np.ndarray:
        """One vector stream's (D, L) number logits from its logit columns: the columns
        themselves, or with a mixture head (decision 32) those of one component, picked from
        the mixture logits at the stream's temperature (greedy: the likeliest)."""
        d = self.spec.code_dims
        if not self.spec.mixture:
            return row.reshape(d, -1)
        return component_rows(row, self.spec.code_mixture, d, greedy, temperature, self.rng)

    def _prior(self) -> np.ndarray | None:
        """(5, D, L) transition logits given the previous step's codes, or None."""
        graph = self.spec.prior_graph
        if graph is None:
            return None
        prev = (np.full((N_STREAMS, self.spec.code_dims), self.spec.bos_id, np.int64)
                if self.previous is None else self.previous)
        return self.model.run(graph, {"previous": prev[None]})[0][0]

    def _uniforms(self) -> np.ndarray | None:
        """(5, D) correlated uniforms for this step's numbers from the copula graph, or
        None (no copula: each number draws its own)."""
        graph = self.spec.copula_graph
        if graph is None:
            return None
        normal = self.rng.standard_normal((N_STREAMS, self.spec.code_dims)).astype(np.float32)
        return self.model.run(graph, {"normal": normal[None]})[0][0]
