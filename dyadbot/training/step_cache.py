"""Rewrite a transformer step graph from the stacked KV cache to one tensor per layer.

The torch export reads layer i's past as `past_keys[i]` (a Gather that onnxruntime turns
into a Split, a copy of the whole cache) and stacks the layers' new caches into
`present_keys` (another copy). This rewrite feeds each layer's past as its own input and
returns each layer's concatenated cache as its own output; every other node, weight and
quantisation parameter is untouched, so the logits and caches are the same numbers
(`check_same` compares them bit for bit on random inputs before `dyadbot export` or
scripts/rewrite_graphs.py replaces a file, `dyadbot.training.graph_rewrites`). Measured on the default model: 0.86–0.88× the time of a block of
chain calls (docs/generator.md, "Speed").

    split_cache(Path("transformer_step.onnx"), n_layers=4)   # in place
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dyadbot.modelformat.step_cache import PER_LAYER, STACKED, cache_names


class NotAStepGraph(ValueError):
    """The graph's cache is not wired the way the torch export wires it."""


def split_cache(src: Path, n_layers: int, dst: Path | None = None) -> Path:
    """Write the per-layer version of the stacked step graph `src` to `dst` (default: `src`)."""
    import onnx

    model = onnx.load(str(src))
    out = split_cache_model(model, n_layers)
    dst = Path(dst or src)
    tmp = dst.with_name(dst.name + ".part")
    onnx.save(out, str(tmp))
    tmp.replace(dst)
    return dst


def split_cache_model(model, n_layers: int):
    """onnx.ModelProto with the stacked cache → a new ModelProto with one tensor per layer."""
    import onnx
    from onnx import helper, numpy_helper

    m = onnx.ModelProto()
    m.CopyFrom(model)
    g = m.graph
    const = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    for n in g.node:
        if n.op_type == "Constant" and n.attribute and n.attribute[0].name == "value":
            const[n.output[0]] = numpy_helper.to_array(n.attribute[0].t)
    (past_k, past_v), (pres_k, pres_v) = cache_names(STACKED, n_layers)
    (ins, outs) = cache_names(PER_LAYER, n_layers)
    inputs = {v.name: v for v in g.input}
    outputs = {v.name: v for v in g.output}
    if not {past_k, past_v} <= set(inputs) or not {pres_k, pres_v} <= set(outputs):
        raise NotAStepGraph("no stacked past_keys/past_values inputs or present outputs")
    nodes = list(g.node)
    users: dict[str, list] = {}
    for n in nodes:
        for i in n.input:
            users.setdefault(i, []).append(n)
    producer = {o: n for n in nodes for o in n.output}

    def scalar(name: str) -> int:
        v = const.get(name)
        if v is None or v.size != 1:
            raise NotAStepGraph(f"{name} is not a constant scalar")
        return int(v.reshape(()))

    def attr(n, name, default=None):
        a = next((a for a in n.attribute if a.name == name), None)
        return default if a is None else helper.get_attribute_value(a)

    drop: set[str] = set()  # first outputs of the nodes removed
    rename: dict[str, str] = {}
    shape_of: set[str] = set()  # outputs of the Shape nodes that read the stacked past
    for stacked, prefix in ((past_k, "past_keys"), (past_v, "past_values")):
        seen = set()
        for n in users.get(stacked, []):
            if n.op_type == "Gather" and attr(n, "axis", 0) == 0:
                layer = scalar(n.input[1])
                if not 0 <= layer < n_layers or layer in seen:
                    raise NotAStepGraph(f"{n.name}: reads layer {layer} of {stacked}")
                seen.add(layer)
                rename[n.output[0]] = f"{prefix}_{layer}"
                drop.add(n.output[0])
            elif n.op_type == "Shape" and stacked == past_k and not n.attribute:
                # only the trailing dimensions may be read: a (1, B, H, P, hd) view of layer 0
                # has the same ones
                for u in users.get(n.output[0], []):
                    if u.op_type != "Gather" or attr(u, "axis", 0) != 0 or scalar(u.input[1]) < 1:
                        raise NotAStepGraph(f"{u.name}: reads the layer count of {stacked}")
                shape_of.add(n.output[0])
            else:
                raise NotAStepGraph(f"{n.name} ({n.op_type}) reads {stacked}")
        if len(seen) != n_layers:
            raise NotAStepGraph(f"{stacked}: {len(seen)} of {n_layers} layers read")
    per_layer_out: dict[str, str] = {}
    for stacked, prefix in ((pres_k, "present_keys"), (pres_v, "present_values")):
        cat = producer.get(stacked)
        if cat is None or cat.op_type != "Concat" or attr(cat, "axis") != 0 \
                or len(cat.input) != n_layers:
            raise NotAStepGraph(f"{stacked} is not a Concat of the {n_layers} layers")
        drop.add(cat.output[0])
        for layer, u in enumerate(cat.input):
            un = producer.get(u)
            if un is None or un.op_type != "Unsqueeze" or len(users.get(u, [])) != 1:
                raise NotAStepGraph(f"{stacked}: layer {layer} is not an Unsqueeze of its cache")
            axes = (const.get(un.input[1]) if len(un.input) > 1 else attr(un, "axes"))
            if axes is None or list(np.asarray(axes).reshape(-1)) != [0]:
                raise NotAStepGraph(f"{stacked}: layer {layer} is not unsqueezed on axis 0")
            drop.add(un.output[0])
            per_layer_out[un.input[0]] = f"{prefix}_{layer}"
    rename.update(per_layer_out)

    opset = next((o.version for o in m.opset_import if o.domain in ("", "ai.onnx")), 17)
    view = f"{past_k}__layer0_view"
    if opset >= 13:
        axes_name = f"{past_k}__axes0"
        g.initializer.append(numpy_helper.from_array(np.array([0], np.int64), axes_name))
        view_node = helper.make_node("Unsqueeze", [ins[0], axes_name], [view])
    else:
        view_node = helper.make_node("Unsqueeze", [ins[0]], [view], axes=[0])
    kept = []
    for n in nodes:
        if n.output[0] in drop:
            continue
        if n.output[0] in shape_of:
            if view_node is not None:
                kept.append(view_node)
                view_node = None
            n.input[0] = view
        for k, i in enumerate(n.input):
            n.input[k] = rename.get(i, i)
        for k, o in enumerate(n.output):
            n.output[k] = rename.get(o, o)
        kept.append(n)
    del g.node[:]
    g.node.extend(kept)

    def info(name: str, like) -> object:
        t = like.type.tensor_type
        dims = [d.dim_param or d.dim_value for d in t.shape.dim][1:]
        return helper.make_tensor_value_info(name, t.elem_type, dims)

    new_in = [v for v in g.input if v.name not in (past_k, past_v)]
    new_in += [info(name, inputs[past_k if "keys" in name else past_v]) for name in ins]
    new_out = [v for v in g.output if v.name not in (pres_k, pres_v)]
    new_out += [info(name, outputs[pres_k if "keys" in name else pres_v]) for name in outs]
    del g.input[:]
    g.input.extend(new_in)
    del g.output[:]
    g.output.extend(new_out)
    alive = {t for n in g.node for t in (*n.input, *n.output)}
    vi = [v for v in g.value_info if v.name in alive and v.name not in rename.values()]
    del g.value_info[:]
    g.value_info.extend(vi)
    onnx.checker.check_model(m)
    return m


def check_same(stacked: Path | bytes, per_layer: Path | bytes, n_layers: int, n_heads: int,
               head_dim: int, d_model: int, vocab: int, max_tokens: int, seed: int = 0,
               code_dims: int = 1) -> None:
    """Run both graphs on the same random calls (batch 1 and 2, 1 to 11 tokens — of
    `code_dims` level ids each where that is above 1 — pasts from
    none to a full cache of `max_tokens` positions, with and without onnxruntime's
    one-token dimension overrides); raise ValueError unless every logit and cache value is
    bit-identical."""
    import onnxruntime as ort

    def session(src, fixed=None):
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        opts.intra_op_num_threads = opts.inter_op_num_threads = 1
        for k, v in (fixed or {}).items():
            opts.add_free_dimension_override_by_name(k, v)
        return ort.InferenceSession(src if isinstance(src, bytes) else str(src), opts,
                                    providers=["CPUExecutionProvider"])

    rng = np.random.default_rng(seed)
    ins_s, outs_s = cache_names(STACKED, n_layers)
    ins_p, _ = cache_names(PER_LAYER, n_layers)
    plain = (session(stacked), session(per_layer))
    dims = [d for d in plain[0].get_inputs() if d.name == "tokens"][0].shape
    one = {d: 1 for d in dims if isinstance(d, str)}
    fixed = (session(stacked, one), session(per_layer, one))
    calls = {(b, min(n, max_tokens), min(p, max_tokens - min(n, max_tokens)))
             for b, n, p in ((1, 1, 0), (1, 1, 7), (1, 1, max_tokens), (1, 5, 0), (1, 11, 3),
                             (2, 3, 6))}
    for batch, n, past in sorted(calls):
        pk, pv = (rng.normal(size=(n_layers, batch, n_heads, past, head_dim)).astype(np.float32)
                  for _ in range(2))
        per_token = (code_dims,) if code_dims > 1 else ()
        feed = {"tokens": rng.integers(0, vocab, (batch, n, *per_token)).astype(np.int64),
                "position": np.array(past, np.int64),
                "cond": rng.normal(size=(batch, n, d_model)).astype(np.float32)}
        s_feed = {**feed, ins_s[0]: pk, ins_s[1]: pv}
        p_feed = {**feed, **dict(zip(ins_p, [*pk, *pv], strict=True))}
        pairs = [plain] + ([fixed] if batch == 1 and n == 1 else [])
        for a, b in pairs:
            want = a.run(["logits", *outs_s], s_feed)
            got = b.run(None, p_feed)
            if not np.array_equal(want[0], got[0]):
                raise ValueError(f"per-layer step graph: logits differ (batch {batch}, {n} "
                                 f"tokens, past {past})")
            for k, stackd in enumerate(want[1:]):
                layers = got[1 + k * n_layers:1 + (k + 1) * n_layers]
                if not all(np.array_equal(stackd[i], layers[i]) for i in range(n_layers)):
                    raise ValueError(f"per-layer step graph: {outs_s[k]} differ (batch "
                                     f"{batch}, {n} tokens, past {past})")


def describe(inputs: dict[str, str], outputs: dict[str, str], n_layers: int
             ) -> tuple[dict[str, str], dict[str, str]]:
    """The manifest's input/output descriptions of a step graph, stacked → per layer."""
    (past_k, past_v), (pres_k, pres_v) = cache_names(STACKED, n_layers)
    ins, outs = cache_names(PER_LAYER, n_layers)

    def layer(text: str, i: int) -> str:
        # "(n_layers=4, batch, n_heads=8, past, 32) float32" → "(batch, n_heads=8, past, 32)
        # float32: layer i"
        head, _, rest = text.partition(",")
        return (f"({rest.strip()}" if head.startswith("(n_layers") else text) + f": layer {i}"

    new_in = {k: v for k, v in inputs.items() if k not in (past_k, past_v)}
    for name in ins:
        new_in[name] = layer(inputs[past_k if "keys" in name else past_v], _index(name))
    new_out = {k: v for k, v in outputs.items() if k not in (pres_k, pres_v)}
    for name in outs:
        new_out[name] = layer(outputs[pres_k if "keys" in name else pres_v], _index(name))
    return new_in, new_out


def max_tokens(transformer: dict, stage: dict) -> int:
    """Positions a stage's cache holds when full: block_steps × its slots."""
    return int(transformer["block_steps"]) * len(stage["layout"]["slots"])


def _index(name: str) -> int:
    return int(name.rsplit("_", 1)[1])

