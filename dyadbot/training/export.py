"""Export trained checkpoints to a model directory: ONNX graphs, parity checks, manifest.json.

Graphs (all float32, dynamic batch and time):
    vq_<stream>_encoder.onnx  motion (B, T, D) raw part features, T a multiple of window
                              → indices (B, T/window) int64
    vq_<stream>_decoder.onnx  indices (B, N) int64 → motion (B, N·window, D)
    face_regressor.onnx       features (B, T, F) normalised content features, identity (B,)
                              int64 → face (B, T, 6 + n_expr)
Each graph is run in onnxruntime against torch on random inputs right after export; the
largest difference is stored in the manifest, and one above 1e-4 (or a differing code
index that is not a near-tie of two codes) stops the export. `int8=True` then quantises every graph's weights with
onnxruntime.quantization.quantize_dynamic (the manifest records its error against torch).
Transformer checkpoints are exported by `dyadbot.training.export_transformer.export(ckpt,
out_dir) -> ExportPart`, found by the checkpoint kind. Last, the graphs are rewritten to run
faster with the same numbers (`dyadbot.training.graph_rewrites`). The folder is assembled beside the
target and renamed into place, so a failed export leaves no partial model directory.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dyadbot import __version__
from dyadbot.atomic import atomic_dir
from dyadbot.errors import InputError
from dyadbot.modelformat.manifest import MANIFEST_FILE, Manifest
from dyadbot.modelformat.parts import TOKEN_ORDER, part_layout
from dyadbot.training import checkpoint as ck

PARITY_TOL = 1e-4
OPSET = 17


@dataclass
class GraphInfo:
    """One exported ONNX graph and what its inputs and outputs are."""

    name: str
    file: str
    inputs: dict[str, str]  # name → "shape dtype: meaning"
    outputs: dict[str, str]
    parity_max_abs: float = 0.0
    quantization: str = "none"
    int8_max_abs: float | None = None

    def to_dict(self) -> dict:
        d = {"file": self.file, "inputs": self.inputs, "outputs": self.outputs,
             "parity_max_abs": self.parity_max_abs, "quantization": self.quantization}
        if self.int8_max_abs is not None:
            d["int8_max_abs"] = self.int8_max_abs
        return d


@dataclass
class ExportPart:
    """What one checkpoint contributes to the model directory."""

    kind: str
    graphs: list[GraphInfo]
    section: dict  # merged into the manifest: keys "streams", "face", "transformer", ...
    meta: dict  # the checkpoint's meta (config, data, stats)
    metrics: dict = field(default_factory=dict)
    checks: list[Callable[[Path], dict]] = field(default_factory=list)  # re-run after int8


# --- generic ONNX helpers ------------------------------------------------------------------

def export_onnx(module: nn.Module, args: tuple, path: Path, input_names: Sequence[str],
                output_names: Sequence[str], dynamic_axes: dict) -> Path:
    """torch → ONNX (TorchScript exporter, opset 17), module in eval mode."""
    module = module.eval()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, str(path), input_names=list(input_names),
                          output_names=list(output_names), dynamic_axes=dynamic_axes,
                          opset_version=OPSET, dynamo=False, do_constant_folding=True)
    return path


def ort_session(path: Path):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def run_ort(path: Path, inputs: dict[str, np.ndarray]) -> list[np.ndarray]:
    return ort_session(path).run(None, inputs)


def max_abs_diff(path: Path, module: nn.Module, inputs: dict[str, np.ndarray]) -> float:
    """Largest |onnxruntime − torch| over all outputs (integer outputs: count of mismatches)."""
    with torch.no_grad():
        ref = module(*[torch.from_numpy(v) for v in inputs.values()])
    ref = ref if isinstance(ref, tuple | list) else (ref,)
    worst = 0.0
    for got, want in zip(run_ort(path, inputs), ref, strict=True):
        want = want.numpy()
        if got.shape != want.shape:
            return float("inf")
        if np.issubdtype(want.dtype, np.integer):
            worst = max(worst, float(np.count_nonzero(got != want)))
        else:
            worst = max(worst, float(np.max(np.abs(got - want))) if got.size else 0.0)
    return worst


def quantize_int8(path: Path) -> None:
    """Replace `path` with its dynamically int8-quantised version."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    tmp = path.with_suffix(".int8.onnx")
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)  # quantize_dynamic logs a pre-processing hint as a warning
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(None):
            warnings.simplefilter("ignore")
            quantize_dynamic(str(path), str(tmp), weight_type=QuantType.QInt8)
    finally:
        root.setLevel(level)
    tmp.replace(path)


def code_mismatches(path: Path, vq, motion: np.ndarray, tol: float = PARITY_TOL) -> float:
    """Codes onnxruntime picks differently from torch, not counting near-ties (the two codes'
    squared distances to the latent within `tol` relative): float rounding may pick either.
    For an FSQ tokenizer: level indices that differ where the latent is not within `tol`
    of a rounding boundary."""
    got = run_ort(path, {"motion": motion})[0].reshape(-1)
    with torch.no_grad():
        z = vq.latents(torch.from_numpy(motion))
    if vq.scalar:
        q = vq.quantizer
        t = (torch.tanh(z.double()) * q.half + q.half).reshape(-1).numpy()
        want = np.round(t).astype(np.int64)
        if got.shape != want.shape:
            return float("inf")
        near_tie = np.abs(np.abs(t - np.floor(t)) - 0.5) <= tol * (1.0 + np.abs(t))
        return float(np.count_nonzero((got != want) & ~near_tie))
    with torch.no_grad():
        d = vq.quantizer.distances(z.reshape(-1, z.shape[-1])).double().numpy()
    want = d.argmin(axis=1)
    if got.shape != want.shape:
        return float("inf")
    rows = np.arange(d.shape[0])
    gap = d[rows, got] - d[rows, want]
    return float(np.count_nonzero(gap > tol * (1.0 + np.abs(d[rows, want]))))


def _checked(info: GraphInfo, module: nn.Module, inputs: dict[str, np.ndarray],
             folder: Path, measure: Callable[[Path], float] | None = None) -> GraphInfo:
    path = folder / info.file
    err = measure(path) if measure else max_abs_diff(path, module, inputs)
    if not err <= PARITY_TOL:
        raise RuntimeError(f"{info.file}: onnxruntime differs from torch by {err:g} "
                           f"(limit {PARITY_TOL:g}); this is a bug in the export")
    info.parity_max_abs = err
    return info


# --- graph wrappers ------------------------------------------------------------------------

class VQEncoderGraph(nn.Module):
    def __init__(self, vq):
        super().__init__()
        self.vq = vq

    def forward(self, motion):
        return self.vq.encode(motion)


class VQDecoderGraph(nn.Module):
    def __init__(self, vq):
        super().__init__()
        self.vq = vq

    def forward(self, indices):
        return self.vq.decode(indices)


def export_vqvae(c: ck.Checkpoint, out: Path) -> ExportPart:
    from dyadbot.training.train_vqvae import chain_tokenizer, codebook_fingerprint, load_vqvae

    vq = chain_tokenizer(load_vqvae(c.path)[0], c.path, "the exported model")
    name, dim, window = c.meta["stream"], int(c.meta["dim"]), vq.cfg.window
    rng = np.random.default_rng(0)
    stats_mean, stats_std = vq.mean.numpy(), vq.std.numpy()
    motion = (stats_mean + stats_std * rng.normal(size=(2, 8 * window, dim))).astype(np.float32)
    # an FSQ code is code_dim level indices a step (decision 26), a codebook's one index
    levels = vq.cfg.fsq_levels if vq.scalar else vq.cfg.codebook_size
    per_step = (vq.cfg.code_dim,) if vq.scalar else ()
    indices = rng.integers(0, levels, (2, 8, *per_step)).astype(np.int64)
    shape = f", {vq.cfg.code_dim}" if vq.scalar else ""
    what = "FSQ level indices" if vq.scalar else "code indices"
    enc = GraphInfo(f"vq_{name}_encoder", f"vq_{name}_encoder.onnx",
                    {"motion": f"(batch, frames, {dim}) float32: raw {c.meta['part']} features, "
                               f"frames a multiple of {window}"},
                    {"indices": f"(batch, frames/{window}{shape}) int64: {what}"})
    dec = GraphInfo(f"vq_{name}_decoder", f"vq_{name}_decoder.onnx",
                    {"indices": f"(batch, steps{shape}) int64 in 0..{levels - 1}"},
                    {"motion": f"(batch, steps*{window}, {dim}) float32: raw features"})
    enc_m, dec_m = VQEncoderGraph(vq), VQDecoderGraph(vq)
    export_onnx(enc_m, (torch.from_numpy(motion),), out / enc.file, ["motion"], ["indices"],
                {"motion": {0: "batch", 1: "frames"}, "indices": {0: "batch", 1: "steps"}})
    export_onnx(dec_m, (torch.from_numpy(indices),), out / dec.file, ["indices"], ["motion"],
                {"indices": {0: "batch", 1: "steps"}, "motion": {0: "batch", 1: "frames"}})
    graphs = [_checked(enc, enc_m, {"motion": motion}, out,
                       lambda p: code_mismatches(p, vq, motion)),
              _checked(dec, dec_m, {"indices": indices}, out)]
    section = {"streams": {name: {
        "role": c.meta["role"], "part": c.meta["part"], "dim": dim,
        "layout": part_layout(c.meta["part"], int(c.meta["n_expr"])),
        "codebook_size": levels, "encoder": enc.name, "decoder": dec.name,
        "codebook_fingerprint": codebook_fingerprint(vq),
        **({"code_dims": vq.cfg.code_dim, "quantizer": "fsq"} if vq.scalar else {})}}}
    checks = [lambda f: {enc.name: code_mismatches(f / enc.file, vq, motion)},
              lambda f: {dec.name: max_abs_diff(f / dec.file, dec_m, {"indices": indices})}]
    return ExportPart("vqvae", graphs, section, c.meta, c.metrics or {}, checks)


def export_face(c: ck.Checkpoint, out: Path) -> ExportPart:
    from dyadbot.training.train_face import load_face

    model, _ = load_face(c.path)
    rng = np.random.default_rng(1)
    n_ids = len(c.meta["identities"]) + 1
    feats = rng.normal(size=(2, 48, model.in_dim)).astype(np.float32)
    ident = np.array([0, n_ids - 1], dtype=np.int64)
    info = GraphInfo("face_regressor", "face_regressor.onnx",
                     {"features": f"(batch, frames, {model.in_dim}) float32: normalised "
                                  f"{'+'.join(c.meta['features'])}",
                      "identity": f"(batch,) int64: 0 = unknown, 1..{n_ids - 1} = identities"},
                     {"face": f"(batch, frames, {model.out_dim}) float32: jaw 6D + expressions"})
    export_onnx(model, (torch.from_numpy(feats), torch.from_numpy(ident)), out / info.file,
                ["features", "identity"], ["face"],
                {"features": {0: "batch", 1: "frames"}, "identity": {0: "batch"},
                 "face": {0: "batch", 1: "frames"}})
    inputs = {"features": feats, "identity": ident}
    graphs = [_checked(info, model, inputs, out)]
    section = {"face": {"graph": info.name, "features": c.meta["features"],
                        "in_dim": model.in_dim, "dim": model.out_dim,
                        "layout": part_layout("face", int(c.meta["n_expr"])),
                        "identities": c.meta["identities"], "lookahead": c.meta["lookahead"]}}
    checks = [lambda f: {info.name: max_abs_diff(f / info.file, model, inputs)}]
    return ExportPart("face", graphs, section, c.meta, c.metrics or {}, checks)


EXPORTERS: dict[str, Callable[[ck.Checkpoint, Path], ExportPart] | str] = {
    "vqvae": export_vqvae,
    "face": export_face,
    "transformer": "dyadbot.training.export_transformer:export",
}


def _exporter(kind: str, where: Path) -> Callable[[ck.Checkpoint, Path], ExportPart]:
    fn = EXPORTERS.get(kind)
    if fn is None:
        raise InputError(f"{where}: no exporter for {kind!r} checkpoints; "
                         f"known kinds: {', '.join(EXPORTERS)}")
    if isinstance(fn, str):
        mod, _, attr = fn.partition(":")
        try:
            fn = getattr(importlib.import_module(mod), attr)
        except (ModuleNotFoundError, AttributeError):
            raise InputError(f"{where}: exporting {kind} checkpoints is not available yet "
                             f"({mod} is missing)") from None
    return fn


# --- the model directory -------------------------------------------------------------------

def export_model_dir(checkpoints: Sequence[str | Path], out_dir: str | Path,
                     int8: bool = False, rewrite: bool = True) -> Manifest:
    """Export every checkpoint (files, run folders, folders of run folders) into `out_dir`.

    The graphs are then rewritten to run faster with the same numbers
    (`dyadbot.training.graph_rewrites`: int8 ConvInteger as MatMulInteger, the step graphs'
    KV cache per layer; each checked bit-identical); `rewrite=False` keeps them as the torch
    export and the quantiser wrote them, which the runtime reads too."""
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or (any(out_dir.iterdir())
                                                      and not (out_dir / MANIFEST_FILE).is_file())):
        raise InputError(f"-o {out_dir}: exists and is not a model folder; choose a new or empty folder")
    parent = out_dir.parent if str(out_dir.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"-o {out_dir}: folder {parent} does not exist; create it first")
    loaded = [ck.load(p) for p in ck.expand_runs(checkpoints)]
    if not loaded:
        raise InputError("give at least one checkpoint (a .pt file or a training run folder)")
    seen: dict[str, Path] = {}
    for c in loaded:
        key = f"{c.kind}:{c.meta.get('stream', '')}"
        if key in seen:
            raise InputError(f"{c.path} and {seen[key]} are both {key.replace(':', ' ')} "
                             "checkpoints; give one per stream")
        seen[key] = c.path
    with atomic_dir(out_dir) as tmp:
        parts = [_exporter(c.kind, c.path)(c, tmp) for c in loaded]
        if int8:
            for part in parts:
                for g in part.graphs:
                    quantize_int8(tmp / g.file)
                    g.quantization = "int8-dynamic"
                errs = {k: v for check in part.checks for k, v in check(tmp).items()}
                for g in part.graphs:
                    g.int8_max_abs = errs.get(g.name)
        manifest = build_manifest(loaded, parts)
        manifest.save(tmp)
        if rewrite:
            from dyadbot.training.graph_rewrites import rewrite_model_dir

            if rewrite_model_dir(tmp):
                manifest = Manifest.load(tmp)
    return manifest


def _check_transformer_codes(tf: ck.Checkpoint, streams: dict) -> None:
    """The transformer's tokens must be the codes of the VQ-VAEs exported with it."""
    for name, used in (tf.meta.get("vq") or {}).items():
        if name not in streams:
            raise InputError(f"{tf.path}: the transformer needs the {name} VQ-VAE; add its run "
                             f"({used.get('run') if isinstance(used, dict) else used})")
        want = used.get("codebook") if isinstance(used, dict) else None
        if want and streams[name].get("codebook_fingerprint") != want:
            raise InputError(f"{tf.path}: the transformer was trained on the codes of the {name} "
                             f"VQ-VAE in {used.get('run')}, not on the one given; export the VQ "
                             "runs it was trained with")


def _without_voice(stats: dict | None) -> dict | None:
    """Feature statistics less the voice reference, which older checkpoints do not have."""
    return None if stats is None else {k: v for k, v in stats.items() if k != "voiced_mel"}


def build_manifest(loaded: Sequence[ck.Checkpoint], parts: Sequence[ExportPart]) -> Manifest:
    """Merge the parts into one manifest, checking that the checkpoints belong together."""
    def same(key: str, values: list, what: str):
        groups: dict[str, list[str]] = {}
        for c, v in zip(loaded, values, strict=True):
            if v is not None:
                groups.setdefault(repr(v), []).append(str(c.path))
        if len(groups) > 1:
            shown = "; ".join(f"{', '.join(paths)}" + (f" = {val}" if len(val) <= 40 else "")
                              for val, paths in groups.items())
            raise InputError(f"the checkpoints disagree on {what} ({shown}); export "
                             "checkpoints trained with the same config and data")
        return next((v for v in values if v is not None), None)

    cfgs = [c.meta.get("config", {}) for c in loaded]
    fps = same("fps", [c.get("fps") for c in cfgs], "fps")
    window = same("window", [c.get("vq", {}).get("window") for c in cfgs], "the VQ window")
    n_expr = same("n_expr", [c.get("n_expr") for c in cfgs], "n_expr")
    given = [p.meta.get("feature_stats") for p in parts]
    stats = same("stats", [_without_voice(s) for s in given], "feature normalisation")
    voice = next((s["voiced_mel"] for s in given if s and s.get("voiced_mel")), None)
    if stats is not None and voice is not None:  # checkpoints from before it existed lack it
        stats = {**stats, "voiced_mel": voice}
    fcfg = same("fcfg", [p.meta.get("feature_config") for p in parts], "the feature config")
    m = Manifest(float(fps or 30.0), int(window or 4), int(n_expr or 10),
                 {"order": list(TOKEN_ORDER), "tokens_per_step": len(TOKEN_ORDER),
                  "frames_per_step": int(window or 4)},
                 feature_config=fcfg, feature_normalisation=stats,
                 created_with=f"dyadbot {__version__}")
    training = {"checkpoints": {}, "data": {}, "metrics": {}}
    for c, part in zip(loaded, parts, strict=True):
        for g in part.graphs:
            m.graphs[g.name] = g.to_dict()
        for key, value in part.section.items():
            if key == "streams":
                m.streams.update(value)
            elif hasattr(m, key):
                setattr(m, key, value)
        name = f"{c.kind}" + (f":{c.meta['stream']}" if c.meta.get("stream") else "")
        training["checkpoints"][name] = {"kind": c.kind, "step": c.step, "file": str(c.path),
                                         "preset": c.meta.get("config", {}).get("preset")}
        training["data"][name] = c.meta.get("data", {})
        training["metrics"][name] = part.metrics
    m.codebook_sizes = {s: int(v["codebook_size"]) for s, v in m.streams.items()}
    tf = next((c for c in loaded if c.kind == "transformer"), None)
    if tf is not None:
        _check_transformer_codes(tf, m.streams)
    m.training = training
    return m
