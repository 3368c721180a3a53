"""ONNX export of the chain generator: style encoder, audio encoder, transformer step(s).

Graphs (opset 17, float32, all batch and length axes dynamic; docs/chain-transformer.md):
    style_encoder.onnx   mel (B,T,n_mels) → style (B,T/4,style_dim)
    audio_encoder.onnx   features (B,T,F), style (B,T/4 or 1,style_dim),
                         speaker_id (B,) int64, listener_id (B,) int64 → cond (B,T/4,d)
    transformer_step[_<stage>].onnx
                         tokens (B,n) int64, position () int64, cond (B,n,d),
                         past_keys, past_values (L,B,H,P,hd)
                         → logits (B,n,V), present_keys, present_values (L,B,H,P+n,hd)
`manifest_entry` describes them (vocabulary, slots, cache shape) for manifest.json.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dyadbot.modelformat.parts import TOKEN_ORDER
from dyadbot.training.transformer import ChainGenerator, ChainTransformer

OPSET = 17
STYLE_FILE, AUDIO_FILE = "style_encoder.onnx", "audio_encoder.onnx"
PRIOR_FILE = "code_prior.onnx"  # vector-code models with a transition prior (decision 26)
COPULA_FILE = "code_copula.onnx"  # vector-code models drawn through a copula (decision 27)


@dataclass(frozen=True)
class ExportedGenerator:
    """Paths of the written graphs (stage order for the steps)."""

    style: Path
    audio: Path
    steps: tuple[Path, ...]
    prior: Path | None = None
    copula: Path | None = None


class _Step(nn.Module):
    def __init__(self, net: ChainTransformer):
        super().__init__()
        self.net = net

    def forward(self, tokens, position, cond, past_keys, past_values):
        return self.net.step(tokens, position, cond, past_keys, past_values)


class _Method(nn.Module):
    """One method of the generator as the forward pass to trace (the prior, the copula)."""

    def __init__(self, model: ChainGenerator, method: str):
        super().__init__()
        self.model, self.method = model, method

    def forward(self, *args):
        return getattr(self.model, self.method)(*args)


def export_prior(model: ChainGenerator, path: Path) -> Path:
    c = model.cfg
    previous = torch.zeros(1, len(TOKEN_ORDER), c.code_dims, dtype=torch.long)
    return _export(_Method(model, "prior_logits"), (previous,), path, ["previous"], ["logits"],
                   {"previous": {0: "batch"}, "logits": {0: "batch"}})


def export_copula(model: ChainGenerator, path: Path) -> Path:
    normal = torch.zeros(1, len(TOKEN_ORDER), model.cfg.code_dims)
    return _export(_Method(model, "copula_uniform"), (normal,), path, ["normal"], ["uniform"],
                   {"normal": {0: "batch"}, "uniform": {0: "batch"}})


def step_file(model: ChainGenerator, stage: int) -> str:
    """File name of a stage's step graph."""
    if len(model.stages) == 1:
        return "transformer_step.onnx"
    return f"transformer_step_{model.stages[stage].layout.name}.onnx"


def _export(module: nn.Module, args: tuple, path: Path, inputs: list[str], outputs: list[str],
            axes: dict[str, dict[int, str]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # legacy-exporter deprecation and tracer notes
        torch.onnx.export(module.eval(), args, str(tmp), dynamo=False, opset_version=OPSET,
                          input_names=inputs, output_names=outputs, dynamic_axes=axes,
                          do_constant_folding=True)
    tmp.replace(path)
    return path


def export_style_encoder(model: ChainGenerator, path: Path) -> Path:
    c = model.cfg.condition
    mel = torch.randn(1, 3 * c.window, c.n_mels)
    return _export(model.style_encoder, (mel,), path, ["mel"], ["style"],
                   {"mel": {0: "batch", 1: "frames"}, "style": {0: "batch", 1: "steps"}})


def export_audio_encoder(model: ChainGenerator, path: Path) -> Path:
    c = model.cfg.condition
    args = (torch.randn(1, 3 * c.window, c.feature_dim), torch.randn(1, 3, c.style_dim),
            torch.ones(1, dtype=torch.long), torch.ones(1, dtype=torch.long))
    return _export(model.conditioner, args, path,
                   ["features", "style", "speaker_id", "listener_id"], ["cond"],
                   {"features": {0: "batch", 1: "frames"}, "style": {0: "batch", 1: "style_steps"},
                    "speaker_id": {0: "batch"}, "listener_id": {0: "batch"},
                    "cond": {0: "batch", 1: "steps"}})


def export_step(net: ChainTransformer, path: Path) -> Path:
    c = net.cfg
    past = torch.randn(c.n_layers, 1, c.n_heads, 3, c.head_dim)
    per_token = (c.code_dims,) if c.vector else ()  # vector codes: D level ids a token
    args = (torch.ones(1, 2, *per_token, dtype=torch.long), torch.tensor(3),
            torch.randn(1, 2, c.d_model),
            past, past.clone())
    cache = {1: "batch", 3: "past"}
    return _export(_Step(net), args, path,
                   ["tokens", "position", "cond", "past_keys", "past_values"],
                   ["logits", "present_keys", "present_values"],
                   {"tokens": {0: "batch", 1: "n"}, "cond": {0: "batch", 1: "n"},
                    "past_keys": cache, "past_values": cache, "logits": {0: "batch", 1: "n"},
                    "present_keys": {1: "batch", 3: "total"},
                    "present_values": {1: "batch", 3: "total"}})


def quantize_int8(path: Path, out: Path | None = None) -> Path:
    """Dynamic int8 quantisation of a graph's weights (onnxruntime.quantization)."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    out = out or path.with_name(path.stem + ".int8.onnx")
    quantize_dynamic(str(path), str(out), weight_type=QuantType.QInt8)
    return out


def export_generator(model: ChainGenerator, out_dir: Path, quantize: bool = False
                     ) -> ExportedGenerator:
    """Write every graph of the generator into `out_dir` (int8 copies too when asked)."""
    out_dir = Path(out_dir)
    model = model.eval()
    files = ExportedGenerator(
        export_style_encoder(model, out_dir / STYLE_FILE),
        export_audio_encoder(model, out_dir / AUDIO_FILE),
        tuple(export_step(net, out_dir / step_file(model, i))
              for i, net in enumerate(model.stages)),
        export_prior(model, out_dir / PRIOR_FILE) if model.cfg.code_prior else None,
        export_copula(model, out_dir / COPULA_FILE) if model.cfg.code_copula else None)
    if quantize:
        for p in (files.style, files.audio, *files.steps):
            quantize_int8(p)  # the prior is a table lookup, the copula one small matmul:
            # both stay float (the copula's uniforms decide levels at their edges)
    return files


def manifest_entry(model: ChainGenerator) -> dict:
    """The generator's part of manifest.json: what a runtime needs to drive the graphs."""
    cfg, cond = model.cfg, model.cfg.condition
    return {
        "variant": cfg.variant,
        "config": cfg.to_dict(),
        "token_order": list(TOKEN_ORDER),
        "codebook_sizes": dict(zip(TOKEN_ORDER, cfg.codebook_sizes, strict=True)),
        **({"code_dims": cfg.code_dims} if cfg.vector else {}),
        **({"code_mixture": cfg.code_mixture} if cfg.mixture else {}),
        "offsets": dict(zip(TOKEN_ORDER, cfg.offsets, strict=True)),
        "vocab_size": cfg.vocab_size,
        "bos_id": cfg.bos_id,
        "block_steps": cfg.block_steps,
        "window_frames": cond.window,
        "lookahead_frames": cond.lookahead_frames,
        "audio_receptive_field_frames": cond.audio_receptive_field,
        "style_window_steps": cond.style_window_steps,
        "n_identities": cond.n_identities,
        "cache": {"n_layers": cfg.n_layers, "n_heads": cfg.n_heads, "head_dim": cfg.head_dim},
        "graphs": {"style": STYLE_FILE, "audio": AUDIO_FILE,
                   **({"prior": PRIOR_FILE} if cfg.code_prior else {}),
                   **({"copula": COPULA_FILE} if cfg.code_copula else {})},
        "stages": [{"graph": step_file(model, i), "layout": net.layout.to_dict()}
                   for i, net in enumerate(model.stages)],
    }


# --- `dyadbot export` ---------------------------------------------------------------------

def _parity_inputs(model: ChainGenerator, seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """Random inputs per graph (a past of 6 positions for the steps)."""
    rng = np.random.default_rng(seed)
    c, cond = model.cfg, model.cfg.condition
    frames = 6 * cond.window
    style = rng.normal(size=(2, 6, cond.style_dim)).astype(np.float32)
    out = {"style_encoder": {"mel": rng.normal(size=(2, frames, cond.n_mels)).astype(np.float32)},
           "audio_encoder": {
               "features": rng.normal(size=(2, frames, cond.feature_dim)).astype(np.float32),
               "style": style, "speaker_id": np.array([0, cond.n_identities], np.int64),
               "listener_id": np.array([cond.n_identities, 0], np.int64)}}
    for i in range(len(model.stages)):
        past = rng.normal(size=(2, c.n_layers, 2, c.n_heads, 6, c.head_dim)).astype(np.float32)
        tokens = (rng.integers(0, c.bos_id + 1, size=(2, 3, c.code_dims)) if c.vector
                  else rng.integers(0, c.vocab_size + 1, size=(2, 3)))
        out[Path(step_file(model, i)).stem] = {
            "tokens": tokens.astype(np.int64),
            "position": np.array(6, np.int64),
            "cond": rng.normal(size=(2, 3, c.d_model)).astype(np.float32),
            "past_keys": past[0], "past_values": past[1]}
    if c.code_prior:
        out["code_prior"] = {"previous": rng.integers(0, c.bos_id + 1, size=(2, len(TOKEN_ORDER),
                                                                             c.code_dims)).astype(np.int64)}
    if c.code_copula:
        out["code_copula"] = {"normal": rng.normal(size=(2, len(TOKEN_ORDER),
                                                         c.code_dims)).astype(np.float32)}
    return out


def export(ckpt, out_dir: Path):
    """The exporter `dyadbot export` calls for a transformer checkpoint → `export.ExportPart`."""
    from dyadbot.training.export import PARITY_TOL, ExportPart, GraphInfo, max_abs_diff
    from dyadbot.training.train_transformer import load_transformer

    model, _ = load_transformer(ckpt.path)
    files = export_generator(model, Path(out_dir))
    c, cond = model.cfg, model.cfg.condition
    frames = f"frames a multiple of {cond.window}"
    cache = f"(n_layers={c.n_layers}, batch, n_heads={c.n_heads}, past, {c.head_dim}) float32"
    infos = [
        GraphInfo("style_encoder", files.style.name,
                  {"mel": f"(batch, frames, {cond.n_mels}) float32: normalised mel, {frames}"},
                  {"style": f"(batch, frames/{cond.window}, {cond.style_dim}) float32"}),
        GraphInfo("audio_encoder", files.audio.name,
                  {"features": f"(batch, frames, {cond.feature_dim}) float32: normalised "
                               f"{'+'.join(ckpt.meta.get('features', []))}, {frames}",
                   "style": f"(batch, frames/{cond.window} or 1, {cond.style_dim}) float32",
                   "speaker_id": "(batch,) int64: 0 = unknown",
                   "listener_id": "(batch,) int64: 0 = unknown"},
                  {"cond": f"(batch, frames/{cond.window}, {c.d_model}) float32"})]
    for p in files.steps:
        infos.append(GraphInfo(
            p.stem, p.name,
            {"tokens": (f"(batch, n, {c.code_dims}) int64: each number's level in "
                        f"0..{c.bos_id - 1}, {c.bos_id} = BOS" if c.vector else
                        f"(batch, n) int64 in 0..{c.vocab_size} ({c.bos_id} = BOS)"),
             "position": "() int64: position of the first token = past length",
             "cond": f"(batch, n, {c.d_model}) float32: conditioning of each token's step",
             "past_keys": cache, "past_values": cache},
            {"logits": f"(batch, n, {c.vocab_size}) float32: stream s = its offset slice"
                       + (f" of {c.code_dims} x {c.bos_id} (number, level)" if c.vector else ""),
             "present_keys": cache.replace("past", "past+n"),
             "present_values": cache.replace("past", "past+n")}))
    if files.prior is not None:
        levels = c.bos_id
        infos.append(GraphInfo(
            "code_prior", files.prior.name,
            {"previous": f"(batch, {len(TOKEN_ORDER)}, {c.code_dims}) int64: each stream's "
                         f"previous-step levels, {levels} = none (BOS)"},
            {"logits": f"(batch, {len(TOKEN_ORDER)}, {c.code_dims}, {levels}) float32: added "
                       "to each number's logits"}))
    if files.copula is not None:
        infos.append(GraphInfo(
            "code_copula", files.copula.name,
            {"normal": f"(batch, {len(TOKEN_ORDER)}, {c.code_dims}) float32: independent "
                       "standard normals, one per number"},
            {"uniform": f"(batch, {len(TOKEN_ORDER)}, {c.code_dims}) float32: correlated "
                        "uniforms in (0, 1); each number is drawn where its cumulative "
                        "probability passes its uniform"}))
    modules = {"style_encoder": model.style_encoder, "audio_encoder": model.conditioner,
               **{Path(step_file(model, i)).stem: _Step(net)
                  for i, net in enumerate(model.stages)},
               **({"code_prior": _Method(model, "prior_logits")} if files.prior is not None else {}),
               **({"code_copula": _Method(model, "copula_uniform")} if files.copula is not None else {})}
    inputs = _parity_inputs(model)

    def check(folder: Path) -> dict[str, float]:
        return {g.name: max_abs_diff(Path(folder) / g.file, modules[g.name], inputs[g.name])
                for g in infos}

    for name, err in check(Path(out_dir)).items():
        if not err <= PARITY_TOL:
            raise RuntimeError(f"{name}: onnxruntime differs from torch by {err:g} (limit "
                               f"{PARITY_TOL:g}); this is a bug in the export")
        next(g for g in infos if g.name == name).parity_max_abs = err
    section = {"transformer": {**manifest_entry(model),
                               "graphs": {"style": "style_encoder", "audio": "audio_encoder",
                                          **({"prior": "code_prior"} if files.prior else {}),
                                          **({"copula": "code_copula"} if files.copula else {})},
                               "features": ckpt.meta.get("features"),
                               "identities": ckpt.meta.get("identities")}}
    for st in section["transformer"]["stages"]:
        st["graph"] = Path(st["graph"]).stem
    return ExportPart("transformer", infos, section, ckpt.meta, ckpt.metrics or {}, [check])
