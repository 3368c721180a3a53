"""A model directory opened for generation: manifest checked, every graph loaded and checked.

    model = load_model("dyadbot/models/default")

`load_model` refuses (one line, `ModelDirError`) a folder whose manifest is missing or
invalid, lacks a section generation needs (the five VQ streams, the face regressor, the
transformer, the feature normalisation), or lists a graph file that is missing, is not an
ONNX graph, or whose inputs and outputs do not match what the manifest says it is.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dyadbot.audio import FeatureConfig, FeatureStats
from dyadbot.errors import InputError
from dyadbot.generator.columns import feature_columns
from dyadbot.generator.errors import ModelDirError
from dyadbot.generator.variance import VarianceGain, from_manifest
from dyadbot.modelformat.manifest import MANIFEST_FILE, Manifest
from dyadbot.modelformat.parts import TOKEN_ORDER
from dyadbot.modelformat.step_cache import STACKED, cache_names, layout_of

REEXPORT = "re-export it with `dyadbot export` (docs/training.md)"


@dataclass(frozen=True)
class SlotSpec:
    """One slot of a stage: the stream it carries (at lag 0 or 1) and the streams it predicts."""

    content: int  # index into TOKEN_ORDER
    lag: int
    targets: tuple[int, ...]


@dataclass(frozen=True)
class StageSpec:
    """One transformer stage (one step graph) and its slot schedule."""

    name: str
    graph: str
    slots: tuple[SlotSpec, ...]

    @property
    def n_slots(self) -> int:
        return len(self.slots)


@dataclass(frozen=True)
class ChainSpec:
    """Everything the sampler needs to know about the chain transformer."""

    offsets: tuple[int, ...]  # in TOKEN_ORDER: first logit column of each stream
    sizes: tuple[int, ...]  # codebook sizes; with vector codes each number's levels
    bos_id: int
    vocab_size: int
    block_steps: int
    d_model: int
    n_layers: int
    n_heads: int
    head_dim: int
    stages: tuple[StageSpec, ...]
    lookahead_frames: int
    audio_context_frames: int  # past frames one conditioning step sees (receptive field)
    style_context_steps: int  # past steps one style vector sees
    style_dim: int
    identities: tuple[str, ...]
    code_dims: int = 1  # numbers per code: 1, or D for FSQ vector codes (decision 26)
    prior_graph: str | None = None  # vector codes: the transition-prior graph, if any
    copula_graph: str | None = None  # vector codes: the copula graph (decision 27), if any
    code_mixture: int = 1  # vector codes: components of the mixture head (decision 32)

    @property
    def vector(self) -> bool:
        return self.code_dims > 1

    @property
    def mixture(self) -> bool:
        return self.code_mixture > 1

    @property
    def widths(self) -> tuple[int, ...]:
        """Logit columns of each stream: its codebook, or D numbers × levels, or with a
        mixture head K × (1 + D × levels): per component its mixture logit, then its numbers'."""
        if self.mixture:
            return tuple(self.code_mixture * (1 + self.code_dims * k) for k in self.sizes)
        return tuple(self.code_dims * k for k in self.sizes)

    @property
    def code_shape(self) -> tuple[int, ...]:
        """Shape of one stream's code at one step: () or (D,)."""
        return (self.code_dims,) if self.vector else ()


@dataclass
class GeneratorModel:
    """Sessions and layout of a model directory (see `load_model`)."""

    path: Path
    manifest: Manifest
    sessions: dict  # graph name → onnxruntime.InferenceSession
    feature_config: FeatureConfig
    stats: FeatureStats
    cond_columns: np.ndarray  # columns of the normalised features the audio encoder reads
    mel_columns: np.ndarray
    face_columns: np.ndarray
    chain: ChainSpec
    stream_dims: dict[str, int]
    decoder_reach: dict[str, int]  # codes on each side one decoded frame depends on
    face_reach: int  # frames on each side one regressed face frame depends on
    face_identities: tuple[str, ...]
    window: int
    fps: float
    n_expr: int
    threads: int = 1  # onnxruntime threads, and the BLAS cap during generation calls
    variance: VarianceGain | None = None  # calibrated gains (`dyadbot variance`), or none
    # step graph name → (cache input names, cache output names), keys before values: the
    # stacked or the per-layer cache (dyadbot.modelformat.step_cache)
    caches: dict[str, tuple[list[str], list[str]]] = field(default_factory=dict)
    # graph name → a second session of a transformer step graph for one-token calls (see
    # `one_token_session`), opened on first use
    one_token: dict = field(default_factory=dict, repr=False)
    _one_token_lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def graph(self, name: str):
        return self.sessions[name]

    def one_token_session(self, name: str):
        """The step graph `name` opened again with its batch and token dimensions fixed at 1,
        for the per-slot calls that feed one token: onnxruntime then folds the graph's shape
        arithmetic into constants (194 → 159 nodes for the default model), which cuts its
        per-call overhead. The kernels and their inputs are the same, so are the outputs
        (bit for bit; checked by `dyadbot generate` output hashes, docs/generator.md)."""
        sess = self.one_token.get(name)
        if sess is None:
            with self._one_token_lock:
                sess = self.one_token.get(name)
                if sess is None:
                    dims = self.sessions[name].get_inputs()
                    tokens = next(a for a in dims if a.name == "tokens").shape
                    fixed = {d: 1 for d in tokens if isinstance(d, str)}
                    sess = _session(self.path / self.manifest.graphs[name]["file"],
                                    self.threads, fixed)
                    self.one_token[name] = sess
        return sess

    def run(self, name: str, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        return self.sessions[name].run(None, feed)

    def encoder(self, stream: str) -> str:
        return self.manifest.streams[stream]["encoder"]

    def decoder(self, stream: str) -> str:
        return self.manifest.streams[stream]["decoder"]

    @property
    def face_graph(self) -> str:
        return self.manifest.face["graph"]

    @property
    def description(self) -> str:
        pre = {c.get("preset") for c in self.manifest.training.get("checkpoints", {}).values()}
        pre.discard(None)
        return f"{self.path} ({', '.join(sorted(pre)) or 'unknown preset'})"


def load_model(model_dir: str | os.PathLike, threads: int = 1) -> GeneratorModel:
    """Open and check a model directory made by `dyadbot export`.

    `threads` (0 = the libraries' choice) is each onnxruntime session's thread count and
    the cap on numpy/scipy's BLAS and OpenMP pools while the generator runs
    (`dyadbot.blas_threads.capped`: only during its calls, so the rest of the process keeps
    its pools).
    """
    root = Path(model_dir)
    if not root.is_dir():
        raise ModelDirError(f"{root}: no such model folder; give a folder made by `dyadbot export`")
    if not (root / MANIFEST_FILE).is_file():
        raise ModelDirError(f"{root}: no {MANIFEST_FILE}; give a folder made by `dyadbot export`")
    try:
        m = Manifest.load(root)
    except ModelDirError:
        raise
    except InputError as e:
        raise ModelDirError(str(e)) from None
    where = str(root / MANIFEST_FILE)
    for key in ("transformer", "face", "feature_normalisation", "feature_config"):
        if not getattr(m, key):
            raise ModelDirError(f"{where}: has no {key!r} section, so it cannot generate; "
                                f"export the VQ-VAEs, face regressor and transformer together "
                                f"({REEXPORT})")
    missing = [s for s in TOKEN_ORDER if s not in m.streams]
    if missing:
        raise ModelDirError(f"{where}: has no VQ-VAE for {', '.join(missing)}; {REEXPORT}")
    try:
        stats = FeatureStats.from_dict(m.feature_normalisation, where)
        fcfg = FeatureConfig.from_dict(m.feature_config)
        chain = _chain_spec(m.transformer)
        cond_cols = feature_columns(stats, m.transformer["features"], where)
        mel_cols = feature_columns(stats, ["mel"], where)
        face_cols = feature_columns(stats, m.face["features"], where)
        dims = {s: int(m.streams[s]["dim"]) for s in TOKEN_ORDER}
        face_dim, face_in = int(m.face["dim"]), int(m.face["in_dim"])
        face_reach = int(m.face["lookahead"])
        cond_cfg = m.transformer["config"]["condition"]
        n_mels, feature_dim = int(cond_cfg["n_mels"]), int(cond_cfg["feature_dim"])
    except ModelDirError:
        raise
    except (InputError, KeyError, TypeError, ValueError, IndexError) as e:
        raise ModelDirError(f"{where}: not a usable generator manifest ({e}); {REEXPORT}") from None
    if cond_cols.size != feature_dim or mel_cols.size != n_mels or face_cols.size != face_in:
        raise ModelDirError(f"{where}: feature columns do not match the graphs' input widths; "
                            f"{REEXPORT}")
    if any(m.codebook_sizes[s] != k for s, k in zip(TOKEN_ORDER, chain.sizes, strict=True)):
        raise ModelDirError(f"{where}: the transformer's codebook sizes differ from the "
                            f"VQ-VAEs'; {REEXPORT}")
    if any(m.code_dims[s] != chain.code_dims for s in TOKEN_ORDER):
        raise ModelDirError(f"{where}: the transformer reads {chain.code_dims} number(s) a "
                            f"code, the VQ-VAEs give {m.code_dims}; {REEXPORT}")
    if chain.mixture and (not chain.vector or sum(chain.widths) != chain.vocab_size):
        raise ModelDirError(f"{where}: the transformer's mixture head ({chain.code_mixture} "
                            f"components) does not fit its {chain.vocab_size} logit columns; "
                            f"{REEXPORT}")
    if face_dim != dims["listener_face"]:
        raise ModelDirError(f"{where}: face regressor and listener face VQ-VAE differ in width; "
                            f"{REEXPORT}")

    expect: dict = {}  # graph name → (inputs, outputs) or a function of its session giving them
    for s in TOKEN_ORDER:
        expect[m.streams[s]["encoder"]] = ({"motion": dims[s]}, {"indices": None})
        expect[m.streams[s]["decoder"]] = ({"indices": None}, {"motion": dims[s]})
    expect[m.face["graph"]] = ({"features": face_in, "identity": None}, {"face": face_dim})
    g = m.transformer["graphs"]
    expect[g["style"]] = ({"mel": n_mels}, {"style": chain.style_dim})
    expect[g["audio"]] = ({"features": feature_dim, "style": chain.style_dim, "speaker_id": None,
                           "listener_id": None}, {"cond": chain.d_model})
    caches: dict[str, tuple[list[str], list[str]]] = {}
    for st in chain.stages:
        expect[st.graph] = lambda sess, graph=st.graph: _step_io(chain, sess, graph, caches)
    if chain.prior_graph:
        expect[chain.prior_graph] = ({"previous": chain.code_dims}, {"logits": None})
    if chain.copula_graph:
        expect[chain.copula_graph] = ({"normal": chain.code_dims}, {"uniform": chain.code_dims})
    sessions = {}
    for name, io in expect.items():
        info = m.graphs.get(name)
        if info is None:
            raise ModelDirError(f"{where}: names graph {name!r} but does not list it; {REEXPORT}")
        sessions[name] = _open(root / info["file"], io, threads)
    model = GeneratorModel(root, m, sessions, fcfg, stats, cond_cols, mel_cols, face_cols, chain,
                           dims, {}, face_reach + 1, tuple(m.face.get("identities", [])),
                           int(m.window), float(m.fps), int(m.n_expr), int(threads),
                           caches=caches)
    model.decoder_reach.update({s: _probe_reach(model, s) for s in TOKEN_ORDER})
    spans = part_spans(dims)
    try:
        model.variance = from_manifest(m.variance, spans, spans["face"][1], where)
    except InputError as e:
        raise ModelDirError(str(e)) from None
    return model


def part_spans(dims: dict[str, int]) -> dict[str, tuple[int, int]]:
    """Columns of body, hands and face in the engine's per-person feature row."""
    body, hands, face = dims["speaker_body"], dims["speaker_hands"], dims["listener_face"]
    return {"body": (0, body), "hands": (body, body + hands),
            "face": (body + hands, body + hands + face)}


def _chain_spec(t: dict) -> ChainSpec:
    order = list(t["token_order"])
    if order != list(TOKEN_ORDER):
        raise ValueError(f"token order {order} is not {list(TOKEN_ORDER)}")
    index = {s: i for i, s in enumerate(TOKEN_ORDER)}
    stages = []
    for st in t["stages"]:
        lay = st["layout"]
        slots = tuple(SlotSpec(index[s["content"]], int(s["lag"]),
                               tuple(index[x] for x in s["targets"])) for s in lay["slots"])
        stages.append(StageSpec(str(lay["name"]), str(st["graph"]), slots))
    predicted = sorted(x for st in stages for s in st.slots for x in s.targets)
    if predicted != list(range(len(TOKEN_ORDER))):
        raise ValueError("the stages do not predict every stream exactly once")
    cfg, cond, cache = t["config"], t["config"]["condition"], t["cache"]
    kernel = int(cond.get("style_kernel", 5))
    window = int(t["window_frames"])
    delay = max(0, -int(t["lookahead_frames"]))  # a negative look-ahead reaches further back
    style_ctx = int(t["style_window_steps"]) - 1 + -(-(kernel - 1 + delay) // window) + 1
    return ChainSpec(
        tuple(int(t["offsets"][s]) for s in TOKEN_ORDER),
        tuple(int(t["codebook_sizes"][s]) for s in TOKEN_ORDER),
        int(t["bos_id"]), int(t["vocab_size"]), int(t["block_steps"]), int(cfg["d_model"]),
        int(cache["n_layers"]), int(cache["n_heads"]), int(cache["head_dim"]), tuple(stages),
        int(t["lookahead_frames"]), int(t["audio_receptive_field_frames"]), style_ctx,
        int(cond["style_dim"]), tuple(t.get("identities") or ()), int(t.get("code_dims", 1)),
        t["graphs"].get("prior"), t["graphs"].get("copula"), int(t.get("code_mixture", 1)))


def _session(path: Path, threads: int, fixed_dims: dict[str, int] | None = None):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    if threads:
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
    for dim, size in (fixed_dims or {}).items():
        opts.add_free_dimension_override_by_name(dim, size)
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def _step_io(chain: ChainSpec, sess, graph: str, caches: dict) -> tuple[dict, dict]:
    """A step graph's expected inputs and outputs (name → width), for the cache layout its
    inputs name (stacked or per layer; an unknown one is checked as stacked); records the
    layout's cache names in `caches`."""
    n = chain.n_layers
    layout = layout_of({a.name for a in sess.get_inputs()}, n) or STACKED
    ins, outs = cache_names(layout, n)
    caches[graph] = (ins, outs)
    return ({"tokens": None, "position": None, "cond": chain.d_model,
             **dict.fromkeys(ins, chain.head_dim)},
            {"logits": chain.vocab_size, **dict.fromkeys(outs, chain.head_dim)})


def _open(path: Path, io, threads: int):
    """Open a graph and check its inputs and outputs: `io` is (inputs, outputs), each
    name → last-axis width or None, or a function of the session that gives them."""
    if not path.is_file():
        raise ModelDirError(f"{path}: graph file is missing; {REEXPORT}")
    try:
        sess = _session(path, threads)
    except Exception as e:  # onnxruntime raises its own exception types
        text = " ".join(str(e).split())[:120]
        raise ModelDirError(f"{path}: not a loadable ONNX graph ({text}); {REEXPORT}") from None
    ins, outs = io(sess) if callable(io) else io
    for kind, want, got in (("input", ins, sess.get_inputs()), ("output", outs, sess.get_outputs())):
        have = {a.name: a.shape for a in got}
        if set(have) != set(want):
            raise ModelDirError(f"{path}: {kind}s are {sorted(have)}, the manifest expects "
                                f"{sorted(want)} (file from another model?); {REEXPORT}")
        for name, last in want.items():
            if last is not None and have[name] and have[name][-1] != last:
                raise ModelDirError(f"{path}: {kind} {name!r} is {have[name][-1]} wide, the "
                                    f"manifest says {last} (file from another model?); {REEXPORT}")
    return sess


def _probe_reach(model: GeneratorModel, stream: str, n: int = 64) -> int:
    """Codes on each side that one decoded frame depends on, measured by changing one code."""
    rng = np.random.default_rng(0)
    k = model.chain.sizes[TOKEN_ORDER.index(stream)]
    codes = rng.integers(0, k, (1, n, *model.chain.code_shape)).astype(np.int64)
    other = codes.copy()
    other[0, n // 2] = (other[0, n // 2] + 1 + k // 2) % k
    name = model.decoder(stream)
    a = model.run(name, {"indices": codes})[0][0]
    b = model.run(name, {"indices": other})[0][0]
    d = np.abs(a - b).max(axis=1)
    # int8 graphs quantise activations per call, so every frame moves a little: count only
    # frames that move clearly more than that noise
    quantised = model.manifest.graphs[name].get("quantization", "none") != "none"
    above = d > (max(2 * np.median(d), 0.05 * d.max()) if quantised else 0)
    w = model.window
    moved = above.reshape(n, w).any(axis=1)  # per code
    if not moved.any():
        return 1
    # the reach is the run of moved codes around the changed one: with int8 graphs the
    # activation scales of the whole call shift too, which moves far frames a little (up to
    # 7 % of the change on one shipped decoder), but never as a run joined to the centre
    lo = hi = n // 2
    while lo > 0 and moved[lo - 1]:
        lo -= 1
    while hi < n - 1 and moved[hi + 1]:
        hi += 1
    return max(n // 2 - lo, hi - n // 2) + 1
