"""Faster graphs with the same numbers: what `dyadbot export` does after quantisation.

Two rewrites, each checked bit-identical on random calls before it replaces a file (a
graph where the check fails, or that the rewrite does not fit, is left as it is):

- every int8 ConvInteger → im2col + MatMulInteger (`dyadbot.training.conv_matmul`): the
  VQ encoders and decoders, the face regressor, the audio and style encoders;
- the transformer step graphs' stacked KV cache → one tensor per layer
  (`dyadbot.training.step_cache`; the manifest's descriptions of their inputs and outputs
  follow).

`rewrite_model_dir` applies them to a model directory: `dyadbot export` calls it on the
folder it writes, scripts/rewrite_graphs.py on one exported before; running it again
changes nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyadbot.modelformat.step_cache import STACKED, layout_of
from dyadbot.training.conv_matmul import conv_as_matmul_model
from dyadbot.training.step_cache import check_same, describe, max_tokens, split_cache


def _session(src):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1
    return ort.InferenceSession(src if isinstance(src, bytes) else str(src), opts,
                                providers=["CPUExecutionProvider"])


def random_feeds(sess, window: int, codes: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Calls for a motion/audio graph (batch 1 and 2, 1 to 75 steps of `window` frames, inputs
    at several scales); `codes` bounds the code indices. Raises KeyError for an input it does
    not know how to fill."""
    rng = np.random.default_rng(seed)
    feeds = []
    for batch, steps in ((1, 1), (1, 2), (1, 11), (2, 5), (1, 32), (1, 75)):
        frames = steps * window
        feed = {}
        for a in sess.get_inputs():
            width = a.shape[-1] if isinstance(a.shape[-1], int) else None
            if a.name == "indices":  # (batch, steps), or (batch, steps, D) FSQ level indices
                per_step = (width,) if len(a.shape) == 3 and width else ()
                feed[a.name] = rng.integers(0, codes, (batch, steps, *per_step)).astype(np.int64)
            elif a.name in ("identity", "speaker_id", "listener_id"):
                feed[a.name] = np.zeros(batch, np.int64)
            elif a.name == "style" and width:
                feed[a.name] = rng.normal(size=(batch, steps, width)).astype(np.float32)
            elif a.type == "tensor(float)" and width and len(a.shape) == 3:
                scale = rng.uniform(0.1, 4.0)
                feed[a.name] = (scale * rng.normal(size=(batch, frames, width))).astype(np.float32)
            else:
                raise KeyError(a.name)
        feeds.append(feed)
    return feeds


def conv_rewrite_file(path: Path, window: int, codes: int) -> int:
    """Rewrite `path`'s ConvInteger nodes in place when the result is bit-identical on
    `random_feeds`; returns how many were rewritten (0: file unchanged)."""
    import onnx

    model = onnx.load(str(path))
    new, n = conv_as_matmul_model(model)
    if not n:
        return 0
    data = new.SerializeToString()
    try:
        a, b = _session(path), _session(data)
        for feed in random_feeds(a, window, codes):
            if not all(np.array_equal(x, y) for x, y in zip(a.run(None, feed), b.run(None, feed),
                                                            strict=True)):
                return 0
    except Exception:  # an unfamiliar graph is left as it was exported
        return 0
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(path)
    return n


def split_step_file(path: Path, transformer: dict, stage: dict) -> bool:
    """Rewrite a stacked step graph to the per-layer cache in place, checked bit-identical;
    False when it is not stacked."""
    c = transformer["cache"]
    n = int(c["n_layers"])
    if layout_of({a.name for a in _session(path).get_inputs()}, n) != STACKED:
        return False
    out = path.with_name(path.name + ".layers")
    split_cache(path, n, out)
    dims = int(transformer.get("code_dims", 1))  # vector codes: D level ids a token
    ids = int(transformer["bos_id"]) + 1 if dims > 1 else int(transformer["vocab_size"]) + 1
    try:
        check_same(path, out, n, int(c["n_heads"]), int(c["head_dim"]),
                   int(transformer["config"]["d_model"]), ids,
                   max_tokens(transformer, stage), code_dims=dims)
    except ValueError:
        out.unlink()
        raise
    out.replace(path)
    return True


def _codes(codebook_sizes: dict) -> int:
    return max(1, min((int(v) for v in codebook_sizes.values()), default=1))


def rewrite_model_dir(root: Path) -> list[str]:
    """Both rewrites on a model directory in place (manifest descriptions updated); returns
    the graphs rewritten."""
    from dyadbot.modelformat.manifest import Manifest

    root = Path(root)
    m = Manifest.load(root)
    t = m.transformer or {}
    steps = {st["graph"]: st for st in t.get("stages", [])}
    done = []
    for name, info in m.graphs.items():
        path = root / info["file"]
        if name in steps:
            if split_step_file(path, t, steps[name]):
                info["inputs"], info["outputs"] = describe(info["inputs"], info["outputs"],
                                                           int(t["cache"]["n_layers"]))
                done.append(name)
        elif conv_rewrite_file(path, int(m.window), _codes(m.codebook_sizes)):
            done.append(name)
    if done:
        m.save(root)
    return done
