"""Training configuration: typed dataclasses, presets, and loading from TOML/JSON with overrides.

    cfg = load_config("default")                       # a preset: paper, default, tiny
    cfg = load_config("my.toml", ["vq.optim.steps=400"])  # a file, then KEY=VALUE overrides

A file may name its base with `preset = "paper"` (default: "default") and then override any
field, nested as tables: `[vq.optim] steps = 400`. Unknown keys, wrong types and unusable
values raise `ConfigError`, one line that says which key, where, and what would work.
This module is torch-free.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from dyadbot.errors import InputError

ABLATIONS = ("full", "no-chain", "no-speaker-listener-chain", "split")
AUDIO_FEATURES = ("mel", "mfcc", "energy", "log_f0", "voiced", "onset", "text", "text_mask")


class ConfigError(InputError):
    """A training configuration that cannot be used."""


@dataclass(frozen=True)
class OptimConfig:
    """AdamW with linear warm-up then cosine decay to `min_lr_ratio` × lr."""

    steps: int = 1000
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 0.0
    warmup: int = 50
    min_lr_ratio: float = 0.1
    grad_clip: float = 1.0  # max global grad norm; 0 = off

    def check(self, key: str) -> None:
        _require(self.steps >= 1, f"{key}.steps must be >= 1, got {self.steps}")
        _require(self.batch_size >= 1, f"{key}.batch_size must be >= 1, got {self.batch_size}")
        _require(self.lr > 0, f"{key}.lr must be > 0, got {self.lr}")
        _require(self.weight_decay >= 0, f"{key}.weight_decay must be >= 0")
        _require(self.warmup >= 0, f"{key}.warmup must be >= 0")
        _require(0 <= self.min_lr_ratio <= 1, f"{key}.min_lr_ratio must be in 0..1")
        _require(self.grad_clip >= 0, f"{key}.grad_clip must be >= 0 (0 turns clipping off)")


@dataclass(frozen=True)
class VQConfig:
    """One VQ-VAE per stream: 1-D conv encoder (time ÷ window), EMA codebook, conv decoder."""

    hidden: int = 128
    code_dim: int = 64
    codebook_size: int = 512
    window: int = 4  # frames per code; a power of two
    res_blocks: int = 2  # residual blocks per resolution
    decay: float = 0.99  # EMA decay of the codebook statistics
    beta: float = 0.25  # commitment weight
    dead_after: int = 100  # steps unused before a code is re-initialised
    vel_weight: float = 1.0  # weight of the velocity L1 term
    # loss weight of the neck and head columns in body streams: nods and turns are a few of
    # the body's 78 columns and small next to the arms, and with weight 1 the round trip
    # shrank a listener's nod from 0.123 rad to 0.007 rad (docs/evaluation.md)
    head_weight: float = 3.0
    # residual codebooks a step (decision 23): level k quantises what levels 0..k-1 left of
    # the encoder's output; 1 is the plain one-code-a-step tokenizer every shipped model uses
    levels: int = 1
    # "ema": a codebook of `codebook_size` codes a step (every shipped model); "fsq": finite
    # scalar quantisation, each of the `code_dim` latent dimensions rounded to one of
    # `fsq_levels` values, code_dim · log2(fsq_levels) bits a step (decision 23's candidate)
    quantizer: str = "ema"
    fsq_levels: int = 7
    # "conv": the 1-D conv encoder and decoder (every shipped model); "window": one linear
    # map of each `window` frames to the latent, and a linear decoder spanning two windows,
    # so neighbouring steps overlap and boundaries do not jump (decision 23)
    arch: str = "conv"
    seq_len: int = 64  # frames per training window
    hop: int = 8  # frames between training windows
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(steps=2000, lr=1e-3))

    def check(self) -> None:
        _require(self.window >= 2 and self.window & (self.window - 1) == 0,
                 f"vq.window must be a power of two >= 2, got {self.window}")
        _require(self.seq_len >= self.window and self.seq_len % self.window == 0,
                 f"vq.seq_len ({self.seq_len}) must be a positive multiple of vq.window ({self.window})")
        for name in ("hidden", "code_dim", "codebook_size", "hop", "dead_after"):
            _require(getattr(self, name) >= 1, f"vq.{name} must be >= 1, got {getattr(self, name)}")
        _require(self.codebook_size >= 2, "vq.codebook_size must be >= 2")
        _require(self.res_blocks >= 0, "vq.res_blocks must be >= 0")
        _require(0 < self.decay < 1, f"vq.decay must be in (0, 1), got {self.decay}")
        _require(self.beta >= 0 and self.vel_weight >= 0, "vq.beta and vq.vel_weight must be >= 0")
        _require(self.head_weight > 0, f"vq.head_weight must be > 0, got {self.head_weight}")
        _require(1 <= self.levels <= 16, f"vq.levels must be in 1..16, got {self.levels}")
        _require(self.quantizer in ("ema", "fsq"),
                 f"vq.quantizer must be 'ema' or 'fsq', got {self.quantizer!r}")
        _require(self.fsq_levels >= 3 and self.fsq_levels % 2 == 1,
                 f"vq.fsq_levels must be an odd number >= 3, got {self.fsq_levels}")
        _require(self.arch in ("conv", "window"), f"vq.arch must be 'conv' or 'window', got {self.arch!r}")
        _require(self.quantizer == "ema" or self.levels == 1,
                 "vq.levels > 1 (residual codebooks) needs vq.quantizer = 'ema'")
        self.optim.check("vq.optim")


@dataclass(frozen=True)
class FaceConfig:
    """Speaker face regressor: dilated 1-D CNN over content features + identity embedding."""

    features: tuple[str, ...] = ("mfcc", "mel")
    hidden: int = 128
    layers: int = 4  # residual blocks, dilation 1, 2, 4, ...
    kernel: int = 3  # with 4 layers: 16 frames (0.53 s) of look-ahead
    id_dim: int = 32
    id_dropout: float = 0.1  # chance of training a sample as the unknown identity
    dropout: float = 0.1
    vel_weight: float = 1.0
    seq_len: int = 64
    hop: int = 8
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(steps=2000, lr=1e-3))

    def check(self) -> None:
        _features(self.features, "face.features")
        _require(self.hidden >= 1 and self.layers >= 1 and self.id_dim >= 1,
                 "face.hidden, face.layers and face.id_dim must be >= 1")
        _require(self.kernel >= 1 and self.kernel % 2 == 1, f"face.kernel must be odd, got {self.kernel}")
        _require(0 <= self.id_dropout < 1 and 0 <= self.dropout < 1,
                 "face.id_dropout and face.dropout must be in [0, 1)")
        _require(self.seq_len >= 2 and self.hop >= 1, "face.seq_len must be >= 2, face.hop >= 1")
        self.optim.check("face.optim")

    @property
    def lookahead(self) -> int:
        """Frames of future audio one output frame depends on (half the receptive field)."""
        return sum((self.kernel - 1) // 2 * 2**i for i in range(self.layers)) + (self.kernel - 1) // 2


@dataclass(frozen=True)
class TransformerConfig:
    """Chain transformer settings (their effect is implemented in dyadbot.training.transformer)."""

    d_model: int = 256
    n_layers: int = 4
    n_heads: int = 8
    block_size: int = 110  # tokens in the context: 22 window steps × 5 streams
    dropout: float = 0.1
    features: tuple[str, ...] = ("mel", "energy", "log_f0", "voiced", "onset", "text", "text_mask")
    audio_hidden: int = 128
    # frames of future audio the causal audio encoder may see; negative (down to -vq.window):
    # each step is answered before its last frames are heard (a live model, docs/live.md)
    audio_lookahead: int = 4
    style_window: int = 90  # frames of mel the style encoder reads (3 s)
    style_dim: int = 64
    id_dim: int = 32
    # train on each speaker's voice moved onto the training voices' envelope, exactly as the
    # generator moves every voice it hears (dyadbot.audio.voice, decision 22); off: the
    # voices as recorded, as every shipped model was trained
    voice_normalise: bool = False
    # probability that each input token (a stream's code at a step, as the model reads it)
    # is replaced by a random code of its stream in training; the targets stay the true
    # codes. Makes the model lean on the audio rather than copy its own history (0: off,
    # as every shipped model was trained)
    token_noise: float = 0.0
    # vector codes only: each stream's step drawn from a mixture of this many factorised
    # components (decision 32); 1: one factorised distribution, as decision 26
    code_mixture: int = 1
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(steps=1500, lr=3e-4,
                                                                  weight_decay=0.01, warmup=100))

    def check(self) -> None:
        for name in ("d_model", "n_layers", "n_heads", "block_size", "audio_hidden",
                     "style_window", "style_dim", "id_dim"):
            _require(getattr(self, name) >= 1,
                     f"transformer.{name} must be >= 1, got {getattr(self, name)}")
        _require(self.d_model % self.n_heads == 0,
                 f"transformer.d_model ({self.d_model}) must be divisible by n_heads ({self.n_heads})")
        _require(0 <= self.dropout < 1, "transformer.dropout must be in [0, 1)")
        _require(0 <= self.token_noise < 1, "transformer.token_noise must be in [0, 1)")
        _require(1 <= self.code_mixture <= 64,
                 f"transformer.code_mixture must be in 1..64, got {self.code_mixture}")
        _require(self.audio_lookahead >= -16, "transformer.audio_lookahead must be >= -16")
        _features(self.features, "transformer.features")
        self.optim.check("transformer.optim")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs to be reproduced; stored in every checkpoint."""

    preset: str = "default"
    seed: int = 0
    fps: float = 30.0
    n_expr: int = 10  # expression coefficients modelled: 10 or 100 (FLAME-style)
    ablation: str = "full"  # full | no-chain | no-speaker-listener-chain | split
    val_fraction: float = 0.1  # share of clips held out for validation
    log_every: int = 25
    val_every: int = 250
    ckpt_every: int = 250
    keep_checkpoints: int = 3
    vq: VQConfig = field(default_factory=VQConfig)
    face: FaceConfig = field(default_factory=FaceConfig)
    transformer: TransformerConfig = field(default_factory=TransformerConfig)

    def check(self) -> None:
        _require(self.n_expr in (10, 100), f"n_expr must be 10 or 100, got {self.n_expr}")
        _require(self.ablation in ABLATIONS,
                 f"ablation {self.ablation!r} is unknown; choose one of {', '.join(ABLATIONS)}")
        _require(self.fps > 0, "fps must be > 0")
        _require(0 <= self.val_fraction < 1, "val_fraction must be in [0, 1)")
        for name in ("log_every", "val_every", "ckpt_every", "keep_checkpoints"):
            _require(getattr(self, name) >= 1, f"{name} must be >= 1")
        self.vq.check()
        self.face.check()
        self.transformer.check()
        _require(self.transformer.audio_lookahead >= -self.vq.window,
                 f"transformer.audio_lookahead ({self.transformer.audio_lookahead}) must be >= "
                 f"-vq.window ({-self.vq.window}): a step can be answered at most one step "
                 "before its audio ends")

    def to_dict(self) -> dict:
        """Plain JSON-ready nested dict."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict, where: str = "config") -> TrainConfig:
        """Inverse of `to_dict`: missing keys keep the defaults; checked."""
        try:
            cfg = _build(cls, data, "")
            cfg.check()
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None
        return cfg


def _paper() -> TrainConfig:
    return TrainConfig(
        preset="paper", n_expr=100,
        vq=VQConfig(hidden=512, code_dim=512, codebook_size=2048, res_blocks=3, seq_len=64,
                    optim=OptimConfig(steps=100_000, batch_size=128, lr=2e-4)),
        face=FaceConfig(hidden=256, layers=6, id_dim=64,
                        optim=OptimConfig(steps=50_000, batch_size=128, lr=2e-4)),
        transformer=TransformerConfig(
            d_model=512, n_layers=9, n_heads=16, block_size=376, audio_hidden=256,
            style_dim=128, id_dim=64,
            optim=OptimConfig(steps=200_000, batch_size=64, lr=2e-4, weight_decay=0.01,
                              warmup=2000)),
    )


def _tiny() -> TrainConfig:
    return TrainConfig(
        preset="tiny", log_every=10, val_every=50, ckpt_every=50,
        vq=VQConfig(hidden=64, code_dim=16, codebook_size=32, res_blocks=1, seq_len=16, hop=4,
                    dead_after=20, optim=OptimConfig(steps=200, batch_size=8, lr=2e-3, warmup=10)),
        face=FaceConfig(hidden=32, layers=2, kernel=3, id_dim=8, seq_len=16, hop=4,
                        optim=OptimConfig(steps=200, batch_size=8, lr=2e-3, warmup=10)),
        transformer=TransformerConfig(
            d_model=32, n_layers=2, n_heads=2, block_size=20, audio_hidden=16, style_window=30,
            style_dim=8, id_dim=8, optim=OptimConfig(steps=200, batch_size=4, lr=1e-3, warmup=10)),
    )


PRESETS = {"paper": _paper, "default": TrainConfig, "tiny": _tiny}


def preset(name: str) -> TrainConfig:
    """A preset by name."""
    if name not in PRESETS:
        raise ConfigError(f"unknown config preset {name!r}; choose one of {', '.join(PRESETS)} "
                          "or give a .toml/.json file")
    return PRESETS[name]()


def load_config(spec: str | Path, overrides: Sequence[str] = ()) -> TrainConfig:
    """A preset name or a .toml/.json file, then `KEY=VALUE` overrides (dotted keys)."""
    spec = str(spec)
    if spec in PRESETS:
        data: dict = {}
        base = spec
        where = f"preset {spec!r}"
    else:
        data = read_config_file(Path(spec))
        base = data.pop("preset", "default")
        if not isinstance(base, str):
            raise ConfigError(f"{spec}: 'preset' must be a preset name, got {base!r}")
        where = spec
    merged = _merge(preset(base).to_dict(), data, where)
    merged["preset"] = base
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} must look like KEY=VALUE, e.g. vq.optim.steps=400")
        merged = _merge(merged, _nest(key.strip(), _parse_value(value.strip())), f"override {item!r}")
        where = f"{where} with overrides"
    return TrainConfig.from_dict(merged, where)


def read_config_file(path: Path) -> dict:
    """Parse a TOML or JSON file into a dict, with one-line errors."""
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file; give a preset ({', '.join(PRESETS)}) "
                          "or the path of a .toml or .json file")
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        elif path.suffix.lower() == ".toml":
            data = _toml().loads(text)
        else:
            raise ConfigError(f"{path}: config files must end in .toml or .json")
    except (json.JSONDecodeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConfigError(f"{path}: not valid {path.suffix[1:].upper()} ({first})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table/object of settings at the top level")
    return data


def with_override(cfg: TrainConfig, key: str, value) -> TrainConfig:
    """A copy of `cfg` with one dotted key changed (checked)."""
    return TrainConfig.from_dict(_merge(cfg.to_dict(), _nest(key, value), key), "config")


# --- helpers ------------------------------------------------------------------------------

def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return tomllib


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _features(names, key: str) -> None:
    _require(len(names) >= 1, f"{key} must name at least one audio feature")
    bad = [n for n in names if n not in AUDIO_FEATURES]
    _require(not bad, f"{key} has unknown feature(s) {bad}; choose from {', '.join(AUDIO_FEATURES)}")


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def _nest(key: str, value) -> dict:
    out: dict = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _merge(base: dict, new: dict, where: str, prefix: str = "") -> dict:
    out = dict(base)
    for key, value in new.items():
        full = f"{prefix}{key}"
        if key not in base:
            valid = ", ".join(f"{prefix}{k}" for k in base)
            raise ConfigError(f"{where}: unknown key {full!r}; valid keys here: {valid}")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: {full!r} is a table of settings, got {value!r}")
            out[key] = _merge(base[key], value, where, f"{full}.")
        else:
            out[key] = value
    return out


def _build(cls, data: dict, prefix: str):
    hints = typing.get_type_hints(cls)
    kwargs = {}
    names = {f.name for f in fields(cls)}
    for key in data:
        if key not in names:
            raise ConfigError(f"unknown key {prefix}{key!r}; valid keys: "
                              f"{', '.join(prefix + n for n in names)}")
    for f in fields(cls):
        if f.name not in data:
            continue
        value, kind, key = data[f.name], hints[f.name], f"{prefix}{f.name}"
        if dataclasses.is_dataclass(kind):
            if not isinstance(value, dict):
                raise ConfigError(f"{key!r} is a table of settings, got {value!r}")
            kwargs[f.name] = _build(kind, value, f"{key}.")
        else:
            kwargs[f.name] = _coerce(value, kind, key)
    return replace(cls(), **kwargs) if kwargs else cls()


def _coerce(value, kind, key: str):
    origin = typing.get_origin(kind)
    if origin is tuple or kind is tuple:
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{key!r} must be a list of names, got {value!r}")
        return tuple(value)
    if origin in (typing.Union, types.UnionType):
        kind = next(a for a in typing.get_args(kind) if a is not type(None))
    if kind is bool:
        ok = isinstance(value, bool)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif kind is str:
        ok = isinstance(value, str)
    else:  # pragma: no cover - every field type is listed above
        ok = True
    if not ok:
        raise ConfigError(f"{key!r} must be {getattr(kind, '__name__', kind)}, got {value!r}")
    return value
