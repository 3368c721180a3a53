"""`dyadbot train transformer`: the chain transformer on VQ tokens of conversation clips.

Every clip with two people gives, for each person p, the windows where p speaks at least
half of the frames (`data.role_windows`): p is the speaker, the other the listener. The
five trained VQ-VAEs turn the pair's motion into codes (speaker body and hands of p,
listener body, hands and face of the other), and the speaker's channel gives the audio
features (normalised with statistics fitted on the training clips; the style encoder reads
the normalised mel columns). Windows are `block_size // 5` steps long and start every
`HOP_STEPS` steps. Training runs on the shared loop (`loop.train`): seeded, resumable, DDP.

A speaker-only clip (clip.json, `dyadbot.corpus.marker`) gives the same speaker windows of its one
person with no listener: its listener streams are *absent*, as is the face stream of a clip
whose face is marked absent. Absent streams are fed as the model's absent token and masked
out of the loss (`transformer.stream_loss`); the listener identity is 0 (unknown). A corpus
without absent streams trains exactly as before (no absent token, the same bytes).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from dyadbot.audio import FeatureConfig, FeatureStats
from dyadbot.audio.voice import VoiceNormaliser
from dyadbot.errors import InputError
from dyadbot.modelformat.parts import TOKEN_ORDER, stream
from dyadbot.training import checkpoint as ck
from dyadbot.training import mixture
from dyadbot.training.config import TrainConfig
from dyadbot.training.data import (
    UNKNOWN_IDENTITY,
    IdentityTable,
    Segment,
    content_columns,
    data_description,
    fit_feature_stats,
    role_windows,
    segment_features,
    segment_part,
    split_clips,
)
from dyadbot.training.ddp import unwrap
from dyadbot.training.encoders import ConditionConfig
from dyadbot.training.loop import LoopSettings, StepResult, TrainResult, TrainTask, train
from dyadbot.training.sources import Clip
from dyadbot.training.train_vqvae import codebook_fingerprint
from dyadbot.training.transformer import N_STREAMS, ChainConfig, ChainGenerator, stream_loss

KIND = "transformer"
HOP_STEPS = 2
MAX_VAL_WINDOWS = 256


def chain_config(cfg: TrainConfig, feature_dim: int, n_identities: int,
                 codebook_size: int | None = None, n_mels: int | None = None) -> ChainConfig:
    """The network's settings from a TrainConfig (`transformer` section, `ablation`, VQ size)."""
    t = cfg.transformer
    window = cfg.vq.window
    if t.block_size < len(TOKEN_ORDER):
        raise InputError(f"transformer.block_size={t.block_size} holds no whole step of "
                         f"{len(TOKEN_ORDER)} tokens")
    cond = ConditionConfig(feature_dim=feature_dim, n_mels=n_mels or FeatureConfig().n_mels, window=window,
                           lookahead_frames=t.audio_lookahead, audio_width=t.audio_hidden,
                           style_width=t.audio_hidden, style_dim=t.style_dim,
                           style_window_steps=max(1, t.style_window // window),
                           n_identities=n_identities, identity_dim=t.id_dim)
    k = codebook_size or cfg.vq.codebook_size
    return ChainConfig(n_layers=t.n_layers, n_heads=t.n_heads, d_model=t.d_model,
                       block_steps=t.block_size // len(TOKEN_ORDER),
                       codebook_sizes=(k,) * len(TOKEN_ORDER), dropout=t.dropout,
                       variant=cfg.ablation, condition=cond)


# --- token data ---------------------------------------------------------------------------

@dataclass(frozen=True)
class TokenClip:
    """One speaker/listener pairing of a stretch of a clip, as codes and speaker audio."""

    codes: np.ndarray  # (T, 5) int64, TOKEN_ORDER; FSQ tokenizers: (T, 5, D) level indices
    features: np.ndarray  # (window*T, F) float32, normalised
    mel: np.ndarray  # (window*T, n_mels) float32, normalised
    speaker_id: int
    listener_id: int
    starts: tuple[int, ...] = ()  # window start steps; empty: every HOP_STEPS steps
    present: tuple[bool, ...] = (True,) * len(TOKEN_ORDER)  # streams with real codes

    @property
    def complete(self) -> bool:
        return all(self.present)


class TokenWindows(Dataset):
    """Fixed windows of `steps` steps: {codes, features, mel, speaker_id, listener_id,
    present}."""

    def __init__(self, clips: Sequence[TokenClip], steps: int, window: int,
                 hop: int = HOP_STEPS):
        self.clips, self.steps, self.window = list(clips), steps, window
        self.index = [(c, s) for c, clip in enumerate(self.clips)
                      for s in (clip.starts or range(0, clip.codes.shape[0] - steps + 1, hop))
                      if s + steps <= clip.codes.shape[0]]
        if not self.index:
            raise InputError(f"no transformer windows of {steps} steps in the token data; "
                             "add data or lower transformer.block_size")

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        c, s = self.index[i]
        clip, w = self.clips[c], self.window
        frames = slice(s * w, (s + self.steps) * w)
        return {"codes": torch.from_numpy(clip.codes[s:s + self.steps].astype(np.int64)),
                "features": torch.from_numpy(clip.features[frames].astype(np.float32)),
                "mel": torch.from_numpy(clip.mel[frames].astype(np.float32)),
                "speaker_id": torch.tensor(clip.speaker_id, dtype=torch.long),
                "listener_id": torch.tensor(clip.listener_id, dtype=torch.long),
                "present": torch.tensor(clip.present, dtype=torch.bool)}


def token_task(model_cfg: ChainConfig, optim, train_data: Sequence[TokenClip],
               val_data: Sequence[TokenClip] = (), meta: Mapping | None = None,
               token_noise: float = 0.0) -> TrainTask:
    """The TrainTask of the chain transformer on ready-made token clips.

    Token clips that lack streams need a model with `absent_token`. With `token_noise` p,
    each input token of a training batch is a random code of its stream with probability
    p (`noisy_inputs`); the loss still scores the true codes.
    """
    if not model_cfg.absent_token and not all(c.complete for c in [*train_data, *val_data]):
        raise InputError("some token clips lack streams; the chain model needs "
                         "ChainConfig(absent_token=True) to be fed them")
    w = model_cfg.condition.window
    dataset = TokenWindows(train_data, model_cfg.block_steps, w)
    val_batch = None
    if val_data:
        vds = TokenWindows(val_data, model_cfg.block_steps, w, hop=model_cfg.block_steps)
        val_batch = default_collate([vds[i] for i in range(min(len(vds), MAX_VAL_WINDOWS))])

    def step(model, batch) -> StepResult:
        present = batch["present"]
        inputs = (noisy_inputs(batch["codes"], model_cfg.codebook_sizes, token_noise)
                  if token_noise > 0 else batch["codes"])
        logits = model(inputs, batch["features"], batch["speaker_id"],
                       batch["listener_id"], batch["mel"], present)  # through DDP, if any
        loss, metrics = stream_loss(logits, batch["codes"], present, model_cfg.mixture_dims)
        if bool(present.all()):
            return StepResult(loss, metrics)
        carried = present.sum(dim=0).tolist()  # windows per stream: the metrics' weights
        return StepResult(loss, metrics, {f"ce_{TOKEN_ORDER[s]}": float(carried[s])
                                          for s in logits})

    def evaluate(model) -> dict[str, float]:
        if val_batch is None:
            return {}
        dev = next(model.parameters()).device
        b = {k: v.to(dev) for k, v in val_batch.items()}
        return evaluate_tokens(model, b)

    full_meta = {"chain_config": model_cfg.to_dict(), **(meta or {})}
    prior = transition_logits(train_data, model_cfg) if model_cfg.code_prior else None
    refresh = None
    if model_cfg.code_copula:  # on the validation windows: the errors of unseen data
        copula_batch = val_batch if val_batch is not None else default_collate(
            [dataset[i] for i in _spread(len(dataset), MAX_VAL_WINDOWS)])

        def refresh(model) -> None:
            from dyadbot.training.copula import refresh_copula
            refresh_copula(model, copula_batch)

    def build() -> ChainGenerator:
        model = ChainGenerator(model_cfg)
        if prior is not None:  # start the prior where counting puts it; training refines it
            with torch.no_grad():
                model.prior.copy_(torch.from_numpy(prior))
        return model

    return TrainTask(KIND, build, dataset, step, optim, full_meta,
                     evaluate, before_checkpoint=refresh)


def noisy_inputs(codes: torch.Tensor, sizes: Sequence[int], p: float) -> torch.Tensor:
    """(B, T, 5) codes ((B, T, 5, D) vector codes) with each stream's code at each step
    replaced, with probability p, by a uniformly random code of that stream (all D numbers
    of a vector code at once). Uses torch's global generator (seeded and checkpointed by the
    training loop)."""
    b, t, n = codes.shape[:3]
    hit = torch.rand(b, t, n, device=codes.device) < p
    k = torch.tensor(list(sizes), device=codes.device, dtype=torch.float32)
    shape = codes.shape
    if codes.dim() == 4:
        hit, k = hit.unsqueeze(-1), k[:, None]
    rand = (torch.rand(shape, device=codes.device) * k).long().clamp_max(k.long() - 1)
    return torch.where(hit, rand, codes)


def _spread(n: int, k: int) -> list[int]:
    """Up to k indices spread evenly over range(n)."""
    return sorted({i * n // min(n, k) for i in range(min(n, k))})


def transition_logits(clips: Sequence[TokenClip], cfg: ChainConfig,
                      pseudo: float = 0.5) -> np.ndarray:
    """(5, D, L+1, L) float32 log-probabilities of each number's level given its previous
    level, counted over the clips' streams that carry real codes (`pseudo` added to every
    count); the BOS row is each number's level frequency. `code_prior`'s starting point."""
    levels, d = cfg.codebook_sizes[0], cfg.code_dims
    counts = np.full((N_STREAMS, d, levels + 1, levels), pseudo)
    numbers = np.arange(d)
    for clip in clips:
        for s in range(N_STREAMS):
            if not clip.present[s]:
                continue
            c = clip.codes[:, s]  # (T, D)
            np.add.at(counts[s], (numbers[None, :], c[:-1], c[1:]), 1.0)
            np.add.at(counts[s], (numbers[None, :], levels, c), 1.0)
    return np.log(counts / counts.sum(axis=-1, keepdims=True)).astype(np.float32)


def evaluate_tokens(model: ChainGenerator, batch: Mapping[str, torch.Tensor]) -> dict[str, float]:
    """Validation cross-entropy and teacher-forced top-1 accuracy, overall and per stream.

    With absent streams (`present`), each stream is scored on the windows that carry it;
    a stream no validation window carries has no `val_ce_<stream>` and no accuracy.
    """
    present = batch.get("present")
    codes = batch["codes"]
    logits = unwrap(model)(codes, batch["features"], batch["speaker_id"],
                           batch["listener_id"], batch["mel"], present)
    cfg = unwrap(model).cfg
    loss, per = stream_loss(logits, codes, present, cfg.mixture_dims)
    carried = {s: None if present is None or bool(present[:, s].all()) else present[:, s]
               for s in logits}  # None: every window carries the stream
    scored = [s for s in sorted(logits) if carried[s] is None or bool(carried[s].any())]
    out = {"val_loss": float(loss),
           **{f"val_ce_{TOKEN_ORDER[s]}": per[f"ce_{TOKEN_ORDER[s]}"] for s in scored}}
    acc = []
    for s, lg in logits.items():
        if cfg.mixture:  # each number's likeliest level under the mixture's marginal
            lg = mixture.marginal_logits(lg, cfg.code_dims)
        hit = lg.argmax(-1) == codes[:, :, s]
        if carried[s] is not None:
            if not bool(carried[s].any()):
                continue
            hit = hit[carried[s]]
        acc.append(float(hit.float().mean()))
    out["val_acc"] = float(np.mean(acc))
    return out


# --- from clips and VQ-VAEs ---------------------------------------------------------------

def tokenize(clips: Sequence[Clip], segments: Sequence[Segment], vqs: Mapping[str, torch.nn.Module],
             stats: FeatureStats, feature_names: Sequence[str], ids: IdentityTable,
             n_expr: int, steps: int, window: int, voice: bool = False) -> list[TokenClip]:
    """Token clips of every segment pairing in which the speaker speaks: both pairings of a
    two-person clip, the one person of a speaker-only clip (listener streams absent).
    With `voice`, the speaker's features are voice-normalised as the generator does it."""
    if voice and stats.voiced_mel is None:
        raise InputError("transformer.voice_normalise needs feature statistics with the "
                         "voiced_mel reference (fitted from features with mel and voiced columns)")
    cols, mel_cols = content_columns(stats, feature_names), content_columns(stats, ["mel"])
    by_clip: dict[int, dict[int, Segment]] = {}
    for seg in segments:
        by_clip.setdefault(seg.clip, {})[seg.person] = seg
    out = []
    for c, people in sorted(by_clip.items()):
        clip = clips[c]
        solo = clip.marker.speaker_only
        if len(people) != (1 if solo else 2) or clip.features is None:
            continue
        present = tuple(clip.marker.carries(stream(name)) for name in TOKEN_ORDER)
        for p, q in ((0, None),) if solo else ((0, 1), (1, 0)):
            seg = people[p]
            n = (seg.end - seg.start) // window * window
            if n < steps * window:
                continue
            seg = Segment(seg.clip, seg.person, seg.start, seg.start + n)
            starts = tuple((s - seg.start) // window for _, s in
                           role_windows(clips, [seg], "speaker", steps * window, HOP_STEPS * window))
            if not starts:
                continue
            who = {"speaker": seg, "listener": None if q is None else
                   Segment(seg.clip, q, seg.start, seg.end)}
            per_step = {name: (vqs[name].cfg.code_dim,) if vqs[name].scalar else ()
                        for name in TOKEN_ORDER}
            codes = np.stack([_encode(vqs[name], clips, who[stream(name).role], stream(name).part,
                                      n_expr) if present[k]
                              else np.zeros((n // window, *per_step[name]), np.int64)
                              for k, name in enumerate(TOKEN_ORDER)], axis=1)
            full = speaker_rows(clip, p, seg, stats, voice)
            names = clip.motion.names
            listener = UNKNOWN_IDENTITY if q is None else ids.id(names[q])
            out.append(TokenClip(codes, full[:, cols], full[:, mel_cols], ids.id(names[p]),
                                 listener, starts, present))
    return out


def speaker_rows(clip: Clip, person: int, seg: Segment, stats: FeatureStats,
                 voice: bool = False) -> np.ndarray:
    """Normalised feature rows of `seg` of `person`'s audio. With `voice`, moved onto the
    reference voice as the generator moves them: causally from the clip's first frame, as
    a conversation is heard from its start."""
    if not voice:
        return stats.apply(segment_features(clip.features[person], seg.start, seg.end))
    rows = stats.apply(segment_features(clip.features[person], 0, seg.end))
    return (rows + VoiceNormaliser(stats).push(rows))[seg.start:]


@torch.no_grad()
def _encode(vq, clips, seg: Segment, part: str, n_expr: int) -> np.ndarray:
    x = torch.from_numpy(segment_part(clips, seg, part, n_expr))[None]
    dev = next(vq.parameters()).device
    return vq.encode(x.to(dev))[0].cpu().numpy().astype(np.int64)


def load_vqs(paths: Mapping[str, str | Path], device: str = "cpu") -> dict[str, torch.nn.Module]:
    """{stream: VQ-VAE} from checkpoint files or run folders, one per TOKEN_ORDER stream."""
    from dyadbot.training.train_vqvae import chain_tokenizer, load_vqvae

    missing = [s for s in TOKEN_ORDER if s not in paths]
    if missing:
        raise InputError(f"the transformer needs a trained VQ-VAE for {', '.join(missing)} "
                         "(train them with `dyadbot train vqvae --stream ...`)")
    out = {}
    for name in TOKEN_ORDER:
        model, c = load_vqvae(paths[name], device)
        if c.meta.get("stream") != name:
            raise InputError(f"{c.path}: is the VQ-VAE of {c.meta.get('stream')!r}, "
                             f"not of {name!r}")
        out[name] = chain_tokenizer(model, c.path, "the chain transformer")
    kinds = {name: (vq.cfg.code_dim, vq.cfg.fsq_levels) if vq.scalar else "codebook"
             for name, vq in out.items()}
    if len(set(kinds.values())) > 1:
        shown = ", ".join(f"{n}: " + (f"FSQ {k[0]} x {k[1]}" if isinstance(k, tuple) else k)
                          for n, k in kinds.items())
        raise InputError(f"the five VQ-VAEs must quantise alike, all with one codebook or "
                         f"all FSQ of one size ({shown}); retrain the odd ones")
    return out


def transformer_task(cfg: TrainConfig, clips: Sequence[Clip], vq_paths: Mapping[str, str | Path],
                     data_note: str = "", feature_config: FeatureConfig | None = None
                     ) -> TrainTask:
    """The TrainTask of the chain transformer on `clips`, tokenised by the given VQ-VAEs."""
    if any(c.features is None for c in clips):
        raise InputError("the transformer needs audio: every clip needs its audio.wav")
    vqs = load_vqs(vq_paths)
    levels = {s: int(v.cfg.fsq_levels if v.scalar else v.cfg.codebook_size)
              for s, v in vqs.items()}  # an FSQ code's levels per number (decision 26)
    code_dims = int(vqs[TOKEN_ORDER[0]].cfg.code_dim) if vqs[TOKEN_ORDER[0]].scalar else 1
    windows = {int(v.cfg.window) for v in vqs.values()}
    if len(windows) != 1:
        raise InputError(f"the VQ-VAEs use different windows {sorted(windows)}; retrain them "
                         "with one vq.window")
    split = split_clips(clips, cfg.val_fraction, cfg.seed)
    stats = fit_feature_stats(clips, split.train)
    ids = IdentityTable.of(clips)
    feature_dim = int(content_columns(stats, cfg.transformer.features).size)
    n_mels = int(content_columns(stats, ["mel"]).size)
    mcfg = chain_config(cfg, feature_dim, len(ids) - 1, max(levels.values()), n_mels)
    mcfg = ChainConfig.from_dict({**mcfg.to_dict(), "code_dims": code_dims,
                                  "code_prior": code_dims > 1,
                                  "code_copula": code_dims > 1,
                                  "code_input": "values" if code_dims > 1 else "levels",
                                  "code_mixture": cfg.transformer.code_mixture,
                                  "codebook_sizes": [levels[s] for s in TOKEN_ORDER]})
    args = (stats, cfg.transformer.features, ids, cfg.n_expr, mcfg.block_steps, windows.pop(),
            cfg.transformer.voice_normalise)
    train_data = tokenize(clips, split.train, vqs, *args)
    if not train_data:
        raise InputError(f"no speaker windows of {mcfg.block_steps} steps in two-person or "
                         "speaker-only training clips; the transformer needs clips with audio")
    untaught = [name for k, name in enumerate(TOKEN_ORDER) if not any(c.present[k] for c in train_data)]
    if untaught:
        raise InputError(f"no training clip carries {', '.join(untaught)} (speaker-only clips have "
                         "no listener; clip.json may mark a part absent), so the transformer would "
                         "never learn it; add two-person clips with that data")
    val_data = tokenize(clips, split.val, vqs, *args)
    if not all(c.complete for c in [*train_data, *val_data]):
        mcfg = replace(mcfg, absent_token=True)
    meta = {"config": cfg.to_dict(), "features": list(cfg.transformer.features),
            "feature_stats": stats.to_dict(),
            "feature_config": (feature_config or FeatureConfig()).to_dict(),
            "identities": list(ids.names),
            "vq": {s: {"run": str(vq_paths[s]), "codebook": codebook_fingerprint(vqs[s])}
                   for s in TOKEN_ORDER},
            "data": {**data_description(clips, data_note), "train_pairings": len(train_data),
                     "val_pairings": len(val_data), "val_clips": list(split.val_clips),
                     **_masked_pairings(train_data)}}
    return token_task(mcfg, cfg.transformer.optim, train_data, val_data, meta,
                      cfg.transformer.token_noise)


def _masked_pairings(data: Sequence[TokenClip]) -> dict[str, int]:
    """How many training pairings lack each stream (nothing when none lacks any)."""
    lacking = {f"pairings_without_{name}": sum(not c.present[k] for c in data)
               for k, name in enumerate(TOKEN_ORDER)}
    return {k: v for k, v in lacking.items() if v}


def run(cfg: TrainConfig, clips: Sequence[Clip], run_dir: Path, settings: LoopSettings,
        resume: bool = False, data_note: str = "",
        vq_paths: Mapping[str, str | Path] | None = None,
        feature_config: FeatureConfig | None = None) -> TrainResult:
    """Train the chain transformer (the `dyadbot train transformer` command's work)."""
    if not vq_paths:
        raise InputError("train transformer needs the five VQ-VAE runs (--vq STREAM=RUN_DIR "
                         f"for {', '.join(TOKEN_ORDER)})")
    task = transformer_task(cfg, clips, vq_paths, data_note, feature_config)
    return train(task, run_dir, settings, resume)


def load_transformer(path: str | Path, device: str = "cpu") -> tuple[ChainGenerator, ck.Checkpoint]:
    """A trained chain generator (eval mode) and its checkpoint."""
    c = ck.load(path, map_location=device)
    if c.kind != KIND:
        raise InputError(f"{c.path}: is a {c.kind!r} checkpoint, not a chain transformer")
    model = ChainGenerator(ChainConfig.from_dict(c.meta["chain_config"]))
    model.load_state_dict(c.model)
    return model.eval().to(device), c
