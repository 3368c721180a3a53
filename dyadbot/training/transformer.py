"""The chain transformer of *Beyond Talking*: token layouts, their attention masks, the network.

Per window step t (4 motion frames) every stage of a model reads one *slot* per position. A
slot carries one content token (a stream's code at step t, or at step t-1 — `lag` 1, the BOS
token at step 0) and predicts zero or more target streams' codes at step t. Which earlier
positions a position may attend to is given by two slot×slot tables, one for positions of
the same step and one for earlier steps, always intersected with causality. The chain model
(`full`) is the GPT shift over the order of `parts.TOKEN_ORDER`; the paper's ablations are
other tables (see `layouts_for` and docs/chain-transformer.md).

All streams share one vocabulary: stream s's code c is token `offsets[s] + c`; the extra id
`bos_id` is the begin token. The head is one linear layer over the whole vocabulary; the
logits for stream s are its columns `offsets[s] : offsets[s] + codebook_sizes[s]`.

A model may read vector codes instead (`ChainConfig.code_dims` D > 1, the finite-scalar
tokenizers of decision 26): a stream's code at a step is D numbers, each one of
`codebook_sizes[s]` levels. A slot's input is then the sum of D embeddings, one per
(stream, number, level) — the level ids L and L+1 of each number are BOS and absent — and
the stream's logits are D × L columns, one softmax per number (factorised: the numbers of
one step are independent given the context).

Training windows may lack streams (a speaker-only clip has no listener; a clip may have no
real face): `present` (B, 5) says which streams a window carries. An absent stream's
tokens are fed as the input-only id `absent_id` (one more embedding row, present when
`ChainConfig.absent_token`; the runtime never feeds it) and left out of `stream_loss`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import nn
from torch.nn import functional as F

from dyadbot.errors import InputError
from dyadbot.modelformat.parts import TOKEN_ORDER
from dyadbot.training import mixture
from dyadbot.training.encoders import ConditionConfig, Conditioner, StyleEncoder

N_STREAMS = len(TOKEN_ORDER)
SB, SH, LB, LH, LF = range(N_STREAMS)  # indices into TOKEN_ORDER
SPEAKER_STREAMS = (SB, SH)
LISTENER_STREAMS = (LB, LH, LF)
VARIANTS = ("full", "no-chain", "no-speaker-listener-chain", "split")
_NEG = -1e9  # additive mask; every row keeps its own position, so none is all-masked


# --- layouts ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Slot:
    """One position of a step: the token it carries and the streams predicted from it."""

    content: int  # stream index (TOKEN_ORDER) of the carried token
    lag: int  # 0: this step's code; 1: the previous step's code (BOS at step 0)
    targets: tuple[int, ...] = ()  # streams whose step-t code is sampled from this output


@dataclass(frozen=True)
class StreamLayout:
    """The slots of one stage and its attention tables ([query slot][key slot])."""

    name: str
    slots: tuple[Slot, ...]
    same_step: tuple[tuple[bool, ...], ...]
    past_step: tuple[tuple[bool, ...], ...]
    given: tuple[int, ...] = ()  # lag-0 contents produced by an earlier stage

    def __post_init__(self) -> None:
        n = len(self.slots)
        for tab in (self.same_step, self.past_step):
            if len(tab) != n or any(len(r) != n for r in tab):
                raise ValueError(f"layout {self.name}: attention tables must be {n}×{n}")
        if any(not self.same_step[k][k] for k in range(n)):
            raise ValueError(f"layout {self.name}: a position must see itself")
        if any(self.same_step[q][k] for q in range(n) for k in range(q + 1, n)):
            raise ValueError(f"layout {self.name}: same-step table must be causal")
        contents = [s.content for s in self.slots]
        if len(set(contents)) != n:
            raise ValueError(f"layout {self.name}: each stream is carried at most once")
        for k, s in enumerate(self.slots):
            earlier = {t for j in range(k) for t in self.slots[j].targets}
            if s.lag == 0 and s.content not in earlier | set(self.given):
                raise ValueError(f"layout {self.name}: slot {k} carries stream {s.content} "
                                 "of this step before it is predicted")

    @property
    def n_slots(self) -> int:
        return len(self.slots)

    @property
    def targets(self) -> dict[int, int]:
        """Target stream → slot it is predicted from."""
        return {t: k for k, s in enumerate(self.slots) for t in s.targets}

    def to_dict(self) -> dict:
        """JSON-ready description for the model manifest (the runtime's sampling schedule)."""
        return {"name": self.name,
                "slots": [{"content": TOKEN_ORDER[s.content], "lag": s.lag,
                           "targets": [TOKEN_ORDER[t] for t in s.targets]} for s in self.slots],
                "same_step": [list(r) for r in self.same_step],
                "past_step": [list(r) for r in self.past_step],
                "given": [TOKEN_ORDER[t] for t in self.given]}


def _table(n: int, rule) -> tuple[tuple[bool, ...], ...]:
    return tuple(tuple(bool(rule(q, k)) for k in range(n)) for q in range(n))


def _chain_slots(targets: bool = True) -> tuple[Slot, ...]:
    """The GPT shift over TOKEN_ORDER: slot k carries the previous token, predicts token k."""
    prev = [(LF, 1), (SB, 0), (SH, 0), (LB, 0), (LH, 0)]
    return tuple(Slot(c, lag, (k,) if targets else ()) for k, (c, lag) in enumerate(prev))


def layouts_for(variant: str) -> tuple[StreamLayout, ...]:
    """The stages (one network each, run in order per step) that realise a variant."""
    causal = _table(N_STREAMS, lambda q, k: k <= q)
    everything = _table(N_STREAMS, lambda q, k: True)
    if variant == "full":
        return (StreamLayout("chain", _chain_slots(), causal, everything),)
    if variant == "no-chain":
        slots = tuple(Slot(s, 1, (s,)) for s in range(N_STREAMS))
        own = _table(N_STREAMS, lambda q, k: q == k)
        return (StreamLayout("no-chain", slots, own, own),)
    if variant == "no-speaker-listener-chain":
        # A: sh(t-1) → –   B: lf(t-1) → sb, lb   C: sb(t) → sh   D: lb(t) → lh   E: lh(t) → lf
        slots = (Slot(SH, 1), Slot(LF, 1, (SB, LB)), Slot(SB, 0, (SH,)), Slot(LB, 0, (LH,)),
                 Slot(LH, 0, (LF,)))
        same = _table(5, lambda q, k: k <= q and not (q >= 3 and k == 2))
        return (StreamLayout("no-speaker-listener-chain", slots, same, everything),)
    if variant == "split":
        speaker = StreamLayout("split-speaker", (Slot(SH, 1, (SB,)), Slot(SB, 0, (SH,))),
                               _table(2, lambda q, k: k <= q), _table(2, lambda q, k: True))
        chain = _chain_slots(targets=False)
        slots = chain[:2] + tuple(Slot(s.content, s.lag, (k,)) for k, s in
                                  enumerate(chain) if k >= 2)
        listener = StreamLayout("split-listener", slots, causal, everything,
                                given=SPEAKER_STREAMS)
        return speaker, listener
    raise InputError(f"unknown transformer variant {variant!r}; choose one of "
                     f"{', '.join(VARIANTS)}")


# --- configuration ------------------------------------------------------------------------

@dataclass(frozen=True)
class ChainConfig:
    """Size of the chain transformer, its vocabulary, variant and conditioning."""

    n_layers: int = 4
    n_heads: int = 4
    d_model: int = 256
    block_steps: int = 22  # steps per window (5 tokens each → 110 tokens)
    codebook_sizes: tuple[int, ...] = (512,) * N_STREAMS  # in TOKEN_ORDER
    mlp_ratio: int = 4
    dropout: float = 0.1
    variant: str = "full"  # or an ablation: no-chain | no-speaker-listener-chain | split
    condition: ConditionConfig = field(default_factory=ConditionConfig)
    absent_token: bool = False  # an input id for streams a training window lacks
    code_dims: int = 1  # numbers per code: 1 = one code a step; D > 1 = FSQ vector codes
    code_prior: bool = False  # vector codes: add a learned per-number transition table
    # vector codes' input: "levels" sums one embedding per (stream, number, level);
    # "values" projects the quantised values in [-1, 1] linearly (per stream), as the
    # tokenizer's decoder reads them, with one BOS and one absent embedding per stream
    code_input: str = "levels"
    # vector codes: draw a step's numbers through a Gaussian copula (decision 27) whose
    # per-stream factor `ChainGenerator.copula` is estimated from the model's own errors
    code_copula: bool = False
    # vector codes: K > 1 factorised components per stream and step, picked by K mixture
    # logits before the numbers are drawn (decision 32, `dyadbot.training.mixture`)
    code_mixture: int = 1

    def __post_init__(self) -> None:
        if self.d_model % self.n_heads:
            raise InputError(f"transformer d_model={self.d_model} is not divisible by "
                             f"n_heads={self.n_heads}")
        if min(self.n_layers, self.n_heads, self.block_steps) < 1:
            raise InputError("transformer n_layers, n_heads and block_steps must be ≥ 1")
        if len(self.codebook_sizes) != N_STREAMS or min(self.codebook_sizes) < 2:
            raise InputError(f"transformer codebook_sizes needs {N_STREAMS} sizes ≥ 2 "
                             f"(order {', '.join(TOKEN_ORDER)})")
        if self.code_dims < 1:
            raise InputError(f"transformer code_dims must be >= 1, got {self.code_dims}")
        if self.code_input not in ("levels", "values"):
            raise InputError(f"transformer code_input must be 'levels' or 'values', got "
                             f"{self.code_input!r}")
        if self.code_prior and not self.vector:
            raise InputError("transformer code_prior needs vector codes (code_dims > 1)")
        if self.code_copula and not self.vector:
            raise InputError("transformer code_copula needs vector codes (code_dims > 1)")
        if self.code_mixture < 1:
            raise InputError(f"transformer code_mixture must be >= 1, got {self.code_mixture}")
        if self.mixture and not self.vector:
            raise InputError("transformer code_mixture > 1 needs vector codes (code_dims > 1): "
                             "train the five tokenizers with vq.quantizer=fsq")
        if self.vector and len(set(self.codebook_sizes)) != 1:
            raise InputError("vector codes (code_dims > 1) need one level count for every "
                             f"stream, got {self.codebook_sizes}")
        layouts_for(self.variant)  # validates the name

    @property
    def head_dim(self) -> int:
        return self.d_model // self.n_heads

    @property
    def vector(self) -> bool:
        """Whether a code is a vector of `code_dims` level indices (FSQ tokenizers)."""
        return self.code_dims > 1

    @property
    def mixture_dims(self) -> int:
        """`stream_loss`'s mixture_dims: D with a mixture head, else 0."""
        return self.code_dims if self.mixture else 0

    @property
    def mixture(self) -> bool:
        """Whether each stream's step is drawn from a mixture of `code_mixture` components."""
        return self.code_mixture > 1

    @property
    def widths(self) -> tuple[int, ...]:
        """Logit columns per stream: its codebook size, or D × levels for vector codes, or
        K × (1 + D × levels) with a mixture head (`dyadbot.training.mixture`)."""
        if self.mixture:
            return tuple(self.code_mixture * (1 + self.code_dims * k) for k in self.codebook_sizes)
        return tuple(self.code_dims * k for k in self.codebook_sizes)

    @property
    def offsets(self) -> tuple[int, ...]:
        out, acc = [], 0
        for k in self.widths:
            out.append(acc)
            acc += k
        return tuple(out)

    @property
    def vocab_size(self) -> int:
        """Output width (all streams' codes); with one code a step also the BOS id."""
        return sum(self.widths)

    @property
    def bos_id(self) -> int:
        """The begin token; with vector codes the level id that marks BOS in each number."""
        return self.codebook_sizes[0] if self.vector else self.vocab_size

    @property
    def absent_id(self) -> int:
        """Input id of an absent stream's token (only with `absent_token`)."""
        return self.bos_id + 1

    @property
    def n_input_ids(self) -> int:
        """Rows of the token embedding: the vocabulary, BOS and (maybe) the absent id; with
        vector codes L + 2 ids for each number of each stream."""
        if self.vector and self.code_input == "values":
            return 2 * N_STREAMS  # BOS and absent of each stream
        if self.vector:
            return N_STREAMS * self.code_dims * (self.codebook_sizes[0] + 2)
        return self.vocab_size + 1 + int(self.absent_token)

    def to_dict(self) -> dict:
        """JSON-ready fields; `absent_token` and `code_dims` only when set, so a model
        without them is described (checkpoint meta, manifest) exactly as before the fields
        existed."""
        from dataclasses import asdict
        out = asdict(self)
        if not self.absent_token:
            del out["absent_token"]
        if not self.vector:
            del out["code_dims"]
        if not self.code_prior:
            del out["code_prior"]
        if not self.code_copula:
            del out["code_copula"]
        if not self.mixture:
            del out["code_mixture"]
        if self.code_input == "levels":
            del out["code_input"]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> ChainConfig:
        data = dict(data)
        cond = data.pop("condition", {})
        if "codebook_sizes" in data:
            data["codebook_sizes"] = tuple(data["codebook_sizes"])
        if "audio_dilations" in cond:
            cond = {**cond, "audio_dilations": tuple(cond["audio_dilations"])}
        return cls(condition=ConditionConfig(**cond), **data)


# --- network ------------------------------------------------------------------------------

class _Attention(nn.Module):
    def __init__(self, cfg: ChainConfig):
        super().__init__()
        self.n_heads, self.head_dim = cfg.n_heads, cfg.head_dim
        self.qkv = nn.Linear(cfg.d_model, 3 * cfg.d_model)
        self.out = nn.Linear(cfg.d_model, cfg.d_model)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x, bias, past_k, past_v):
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.n_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        k = torch.cat([past_k, k], dim=2)
        v = torch.cat([past_v, v], dim=2)
        att = (q @ k.transpose(-1, -2)) * (1.0 / math.sqrt(self.head_dim)) + bias
        y = self.drop(att.softmax(dim=-1)) @ v
        return self.out(y.transpose(1, 2).reshape(b, n, d)), k, v


class _Block(nn.Module):
    def __init__(self, cfg: ChainConfig):
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(cfg.d_model), nn.LayerNorm(cfg.d_model)
        self.attn = _Attention(cfg)
        self.mlp = nn.Sequential(nn.Linear(cfg.d_model, cfg.mlp_ratio * cfg.d_model), nn.GELU(),
                                 nn.Linear(cfg.mlp_ratio * cfg.d_model, cfg.d_model))
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x, bias, past_k, past_v):
        a, k, v = self.attn(self.ln1(x), bias, past_k, past_v)
        x = x + self.drop(a)
        return x + self.drop(self.mlp(self.ln2(x))), k, v


class ChainTransformer(nn.Module):
    """One stage: a causal transformer over a layout's slots, with a KV-cache step.

    Sequence position p is slot `p % n_slots` of step `p // n_slots` of the window.
    """

    def __init__(self, cfg: ChainConfig, layout: StreamLayout):
        super().__init__()
        self.cfg, self.layout = cfg, layout
        self.tok = nn.Embedding(cfg.n_input_ids, cfg.d_model)  # + BOS (+ absent)
        self.slot = nn.Embedding(layout.n_slots, cfg.d_model)
        self.step_pos = nn.Embedding(cfg.block_steps, cfg.d_model)
        self.blocks = nn.ModuleList(_Block(cfg) for _ in range(cfg.n_layers))
        self.ln_f = nn.LayerNorm(cfg.d_model)
        self.head = nn.Linear(cfg.d_model, cfg.vocab_size)
        self.drop = nn.Dropout(cfg.dropout)
        self.register_buffer("same_tab", torch.tensor(layout.same_step).flatten(), False)
        self.register_buffer("past_tab", torch.tensor(layout.past_step).flatten(), False)
        self.apply(_init)
        stream = torch.tensor([sl.content for sl in layout.slots])
        if cfg.vector and cfg.code_input == "values":
            # slot k's values through stream content(k)'s projection; BOS / absent rows
            self.register_buffer("slot_stream", stream, False)
            self.value_in = nn.Parameter(torch.randn(N_STREAMS, cfg.code_dims, cfg.d_model)
                                         * (0.02 / math.sqrt(cfg.code_dims)))
        elif cfg.vector:  # vector codes: slot k's numbers index stream content(k)'s rows
            levels, dims = cfg.codebook_sizes[0] + 2, cfg.code_dims
            base = (stream[:, None] * dims + torch.arange(dims)) * levels  # (n_slots, D)
            self.register_buffer("input_base", base, False)
            # D embeddings are summed: scale them so the sum starts as one embedding would
            nn.init.normal_(self.tok.weight, std=0.02 / math.sqrt(dims))

    @property
    def block_tokens(self) -> int:
        return self.cfg.block_steps * self.layout.n_slots

    def empty_cache(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Past keys/values of length 0: (n_layers, B, n_heads, 0, head_dim) each."""
        c = self.cfg
        z = self.tok.weight.new_zeros(c.n_layers, batch, c.n_heads, 0, c.head_dim)
        return z, z.clone()

    def attention_bias(self, position: torch.Tensor, n: int, past: int) -> torch.Tensor:
        """(n, past+n) additive mask for queries at position+0..n-1 over all keys so far."""
        s = self.layout.n_slots
        qpos = position + torch.arange(n, device=position.device)
        kpos = position - past + torch.arange(past + n, device=position.device)
        qs, ks = qpos % s, kpos % s
        idx = qs[:, None] * s + ks[None, :]
        same = (qpos // s)[:, None] == (kpos // s)[None, :]
        allowed = (same & self.same_tab[idx]) | (~same & self.past_tab[idx])
        allowed = allowed & (kpos[None, :] <= qpos[:, None])
        return torch.where(allowed, 0.0, _NEG).to(self.head.weight.dtype)

    def step(self, tokens: torch.Tensor, position: torch.Tensor, cond: torch.Tensor,
             past_keys: torch.Tensor, past_values: torch.Tensor):
        """(B,n) token ids ((B,n,D) level ids with vector codes) at positions position..,
        (B,n,d) conditioning, cache → logits, cache.

        Returns logits (B, n, vocab_size) and the present keys/values
        (n_layers, B, n_heads, P+n, head_dim). `position` is a 0-d int64 tensor equal to P.
        """
        n, past = tokens.shape[1], past_keys.shape[3]
        pos = position + torch.arange(n, device=tokens.device)
        s = self.layout.n_slots
        if self.cfg.vector and self.cfg.code_input == "values":
            emb = self._values_in(tokens, pos % s)
        elif self.cfg.vector:
            emb = self.tok(tokens + self.input_base[pos % s]).sum(dim=2)
        else:
            emb = self.tok(tokens)
        x = emb + self.slot(pos % s) + self.step_pos(pos // s) + cond
        x = self.drop(x)
        bias = self.attention_bias(position, n, past)
        keys, values = [], []
        for i, blk in enumerate(self.blocks):
            x, k, v = blk(x, bias, past_keys[i], past_values[i])
            keys.append(k)
            values.append(v)
        logits = self.head(self.ln_f(x))
        return logits, torch.stack(keys), torch.stack(values)

    def _values_in(self, tokens: torch.Tensor, slots: torch.Tensor) -> torch.Tensor:
        """(B, n, D) level ids at slots (n,) → (B, n, d): the values' projection, or the
        stream's BOS / absent embedding where the token is one (all its numbers are)."""
        c = self.cfg
        levels = c.codebook_sizes[0]
        half = (levels - 1) / 2
        stream = self.slot_stream[slots]  # (n,)
        special = tokens[..., 0] >= levels  # (B, n): BOS or absent
        values = torch.where(tokens < levels, (tokens.to(self.value_in.dtype) - half) / half,
                             torch.zeros((), dtype=self.value_in.dtype))
        proj = (values.unsqueeze(-2) @ self.value_in[stream]).squeeze(-2)  # (B, n, d)
        row = stream * 2 + (tokens[..., 0] - levels).clamp(0, 1)  # BOS: 2s, absent: 2s + 1
        return torch.where(special.unsqueeze(-1), self.tok(row), proj)

    def forward(self, tokens: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """Full pass over positions 0..L-1: (B,L) ids ((B,L,D) with vector codes), (B,L,d)
        conditioning → (B,L,vocab)."""
        if tokens.shape[1] > self.block_tokens:
            raise InputError(f"{tokens.shape[1]} tokens exceed the block of "
                             f"{self.block_tokens} ({self.cfg.block_steps} steps)")
        pk, pv = self.empty_cache(tokens.shape[0])
        zero = torch.zeros((), dtype=torch.long, device=tokens.device)
        return self.step(tokens, zero, cond, pk, pv)[0]

    # --- stream tokens ↔ sequence ---------------------------------------------------------

    def content_ids(self, codes: torch.Tensor, present: torch.Tensor | None = None
                    ) -> torch.Tensor:
        """(B,T,5) codes in TOKEN_ORDER → (B, T*n_slots) content token ids; vector codes
        (B,T,5,D) → (B, T*n_slots, D) level ids.

        With `present` (B,5) bool, an absent stream's codes become `absent_id` (a lag-1
        slot still carries BOS at step 0: nothing came before either way).
        """
        b, t = codes.shape[:2]
        rest = codes.shape[3:]  # () or (D,)
        ids = codes if self.cfg.vector else codes + torch.tensor(self.cfg.offsets,
                                                                 device=codes.device)
        if present is not None and not bool(present.all()):
            if not self.cfg.absent_token:
                raise InputError("a window lacks streams but the model has no absent token; "
                                 "build it with ChainConfig(absent_token=True)")
            mask = present[:, None, :].reshape(b, 1, N_STREAMS, *(1,) * len(rest))
            ids = torch.where(mask, ids, self.cfg.absent_id)
        bos = torch.full((b, 1, N_STREAMS, *rest), self.cfg.bos_id, device=codes.device,
                         dtype=codes.dtype)
        prev = torch.cat([bos, ids[:, :-1]], dim=1)
        cols = [(prev if s.lag else ids)[:, :, s.content] for s in self.layout.slots]
        return torch.stack(cols, dim=2).reshape(b, t * self.layout.n_slots, *rest)

    def stream_logits(self, logits: torch.Tensor) -> dict[int, torch.Tensor]:
        """(B, T*n_slots, vocab) → {target stream: (B, T, codebook size)}; vector codes:
        (B, T, D, levels); a mixture head: (B, T, K, 1 + D × levels) packed."""
        b, length, v = logits.shape
        steps = length // self.layout.n_slots
        per = logits.view(b, steps, self.layout.n_slots, v)
        off, size = self.cfg.offsets, self.cfg.widths
        out = {s: per[:, :, k, off[s]:off[s] + size[s]] for s, k in self.layout.targets.items()}
        if self.cfg.mixture:
            k = self.cfg.code_mixture
            out = {s: lg.reshape(b, steps, k, -1) for s, lg in out.items()}
        elif self.cfg.vector:
            d = self.cfg.code_dims
            out = {s: lg.reshape(b, steps, d, -1) for s, lg in out.items()}
        return out


class ChainGenerator(nn.Module):
    """Style encoder + conditioner (audio, style, identities) + one ChainTransformer per stage."""

    def __init__(self, cfg: ChainConfig):
        super().__init__()
        self.cfg = cfg
        self.style_encoder = StyleEncoder(cfg.condition)
        self.conditioner = Conditioner(cfg.condition, cfg.d_model, cfg.dropout)
        self.stages = nn.ModuleList(ChainTransformer(cfg, lay) for lay in layouts_for(cfg.variant))
        if cfg.code_prior:
            # (stream, number, previous level or BOS, level): logits added to each number's,
            # the first-order Markov part of the codes that the transformer need not learn
            levels = cfg.codebook_sizes[0]
            self.prior = nn.Parameter(torch.zeros(N_STREAMS, cfg.code_dims, levels + 1, levels))
        if cfg.code_copula:
            # (stream, D, D) lower Cholesky factor of the numbers' normal-score correlation:
            # not trained; `dyadbot.training.copula` estimates it at every checkpoint. The
            # identity (its start) draws every number on its own.
            eye = torch.eye(cfg.code_dims).expand(N_STREAMS, -1, -1).contiguous()
            self.register_buffer("copula", eye)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # a vector-code run checkpointed before the copula existed (decision 26) resumes
        # with the identity: its numbers drawn on their own until the next checkpoint
        key = prefix + "copula"
        if self.cfg.code_copula and key not in state_dict:
            state_dict[key] = self.copula.detach().clone()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def copula_uniform(self, normal: torch.Tensor) -> torch.Tensor:
        """(..., 5, D) independent standard normals → (..., 5, D) uniforms in (0, 1), each
        stream's correlated by its copula factor: Φ(L z). A number is then drawn as the
        level where its cumulative probability passes the uniform."""
        z = (self.copula @ normal.unsqueeze(-1)).squeeze(-1)
        return 0.5 * (1.0 + torch.erf(z * (1.0 / math.sqrt(2.0))))

    def prior_logits(self, previous: torch.Tensor) -> torch.Tensor:
        """(..., 5, D) previous-step level indices (BOS id where none) → (..., 5, D, L)
        transition logits of `code_prior`."""
        c = self.cfg
        streams = torch.arange(N_STREAMS, device=previous.device)[:, None]
        numbers = torch.arange(c.code_dims, device=previous.device)[None, :]
        return self.prior[streams, numbers, previous]

    def condition(self, features: torch.Tensor, speaker_id: torch.Tensor,
                  listener_id: torch.Tensor, mel: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 4T, F) features (+ (B, 4T, n_mels) mel for style; default: the first n_mels
        feature columns) → (B, T, d_model) step conditioning."""
        mel = features[..., : self.cfg.condition.n_mels] if mel is None else mel
        return self.conditioner(features, self.style_encoder(mel), speaker_id, listener_id)

    def logits(self, codes: torch.Tensor, cond: torch.Tensor,
               present: torch.Tensor | None = None) -> dict[int, torch.Tensor]:
        """Teacher-forced logits: (B,T,5) codes, (B,T,d) step conditioning, optional
        (B,5) present streams → {stream: logits}."""
        out: dict[int, torch.Tensor] = {}
        for net in self.stages:
            c = cond.repeat_interleave(net.layout.n_slots, dim=1)
            out.update(net.stream_logits(net(net.content_ids(codes, present), c)))
        if self.cfg.code_prior:
            bos = torch.full_like(codes[:, :1], self.cfg.bos_id)
            prior = self.prior_logits(torch.cat([bos, codes[:, :-1]], dim=1))  # (B,T,5,D,L)
            if self.cfg.mixture:
                d = self.cfg.code_dims
                out = {s: mixture.with_prior(lg, prior[:, :, s], d) for s, lg in out.items()}
            else:
                out = {s: lg + prior[:, :, s] for s, lg in out.items()}
        return out

    def forward(self, codes: torch.Tensor, features: torch.Tensor, speaker_id: torch.Tensor,
                listener_id: torch.Tensor, mel: torch.Tensor | None = None,
                present: torch.Tensor | None = None) -> dict[int, torch.Tensor]:
        """End to end (what DDP wraps): codes (B,T,5) and features (B,4T,F) → {stream: logits}."""
        return self.logits(codes, self.condition(features, speaker_id, listener_id, mel), present)


def stream_loss(logits: dict[int, torch.Tensor], codes: torch.Tensor,
                present: torch.Tensor | None = None, mixture_dims: int = 0
                ) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean over streams of each stream's code cross-entropy; per-stream values by name.

    With `present` (B,5) bool, a stream's cross-entropy is its mean over the windows that
    carry it, exactly 0 (and no gradient) when none does; the total still divides by the
    number of streams, so each stream keeps its weight whatever the batch holds. Without
    `present`, or when every window carries every stream, the plain mean is computed as
    it always was (the same bytes).

    With `mixture_dims` D > 0 the logits are a mixture head's, packed (decision 32), and a
    stream's cross-entropy is the mixture's negative log-likelihood per number.
    """
    if present is not None and not bool(present.all()):
        return _masked_stream_loss(logits, codes, present, mixture_dims)
    if mixture_dims:
        per = {TOKEN_ORDER[s]: mixture.nll_per_number(lg, codes[:, :, s], mixture_dims).mean()
               for s, lg in sorted(logits.items())}
    else:
        per = {TOKEN_ORDER[s]: F.cross_entropy(lg.reshape(-1, lg.shape[-1]),
                                               codes[:, :, s].reshape(-1))
               for s, lg in sorted(logits.items())}
    total = torch.stack(list(per.values())).mean()
    return total, {f"ce_{k}": float(v.detach()) for k, v in per.items()}


def _masked_stream_loss(logits: dict[int, torch.Tensor], codes: torch.Tensor,
                        present: torch.Tensor, mixture_dims: int = 0
                        ) -> tuple[torch.Tensor, dict[str, float]]:
    per = {}
    for s, lg in sorted(logits.items()):
        if mixture_dims:
            ce = mixture.nll_per_number(lg, codes[:, :, s], mixture_dims)  # (B, T)
        else:
            ce = F.cross_entropy(lg.reshape(-1, lg.shape[-1]), codes[:, :, s].reshape(-1),
                                 reduction="none").view(codes.shape[0], -1)
        # multiplying by 0 (not dropping the rows) keeps every parameter in the graph, as
        # DDP needs, while giving the absent tokens exactly zero loss and gradient
        weight = present[:, s].to(ce.dtype)[:, None].expand_as(ce)
        per[TOKEN_ORDER[s]] = (ce * weight).sum() / weight.sum().clamp_min(1.0)
    total = torch.stack(list(per.values())).sum() / len(per)
    return total, {f"ce_{k}": float(v.detach()) for k, v in per.items()}


def _init(m: nn.Module) -> None:
    if isinstance(m, nn.Linear):
        nn.init.normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    elif isinstance(m, nn.Embedding):
        nn.init.normal_(m.weight, std=0.02)
