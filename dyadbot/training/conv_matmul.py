"""Rewrite int8 ConvInteger nodes as in-graph im2col + MatMulInteger: the same integers.

`quantize_dynamic` turns every 1-D convolution into DynamicQuantizeLinear → ConvInteger →
Cast → Mul. onnxruntime's CPU ConvInteger runs 7–9× slower than MatMulInteger on the same
products (measured: 128 channels × kernel 3 over 32–128 frames, 8 against 52–73 GMAC/s),
and the VQ decoders and encoders, the face regressor and the audio and style encoders spend
most of their time in it. Each ConvInteger(x, W, x_zero, w_zero) becomes

    Pad(x, value=x_zero) → k strided Slices (one per tap) → Concat over channels
    → MatMulInteger(W' (M, k·C), cols (N, k·C, T'), w_zero', x_zero) → (N, M, T') int32

with W' the weights reordered tap-major and shifted to uint8 (w + 128, zero point
w_zero + 128): MLAS's AVX2 kernel can saturate int16 sums of uint8 × int8 products, never of
uint8 × uint8 ones, and ConvInteger's own result is the exact sum. The sums are integers, so
the result is bit for bit the ConvInteger result whatever the order (checked on random calls
by `dyadbot.training.graph_rewrites` before a file is replaced); padding with the activation
zero point is what onnxruntime's ConvInteger does. Measured on the default model: each
graph 0.27–0.38× the time of the ConvInteger version (docs/generator.md, "Speed").
"""

from __future__ import annotations

import numpy as np


def conv_as_matmul_model(model) -> tuple[object, int]:
    """onnx.ModelProto → (a new ModelProto with every 1-D, ungrouped ConvInteger whose weights
    are an initializer rewritten, how many were rewritten)."""
    import onnx
    from onnx import helper, numpy_helper

    m = onnx.ModelProto()
    m.CopyFrom(model)
    g = m.graph
    inits = {t.name: t for t in g.initializer}
    added: set[str] = set()

    def const(value: np.ndarray, name: str) -> str:
        if name not in added:
            g.initializer.append(numpy_helper.from_array(np.asarray(value), name))
            added.add(name)
        return name

    nodes, done = [], 0
    for n in g.node:
        attrs = {a.name: helper.get_attribute_value(a) for a in n.attribute}
        w_init = inits.get(n.input[1]) if n.op_type == "ConvInteger" else None
        auto_pad = attrs.get("auto_pad", b"NOTSET")
        if (w_init is None or len(w_init.dims) != 3 or attrs.get("group", 1) != 1
                or auto_pad not in (b"NOTSET", "NOTSET")
                or any(i and i not in inits for i in n.input[3:4])):
            nodes.append(n)
            continue
        w = numpy_helper.to_array(w_init)
        n_out, n_in, k = w.shape
        d = int(attrs.get("dilations", [1])[0])
        s = int(attrs.get("strides", [1])[0])
        pl, pr = (int(v) for v in attrs.get("pads", [0, 0]))
        x = n.input[0]
        x_zero = n.input[2] if len(n.input) > 2 else ""
        w_zero = n.input[3] if len(n.input) > 3 else ""
        p = f"{n.name or n.output[0]}__mm"
        if pl or pr:
            pad_value = x_zero or const(np.array(0, np.uint8), "__conv_mm_u8_zero")
            nodes.append(helper.make_node(
                "Pad", [x, const(np.array([0, 0, pl, 0, 0, pr], np.int64), p + "_pads"), pad_value],
                [p + "_padded"], mode="constant"))
            x = p + "_padded"
        taps = []
        for j in range(k):
            end = -(k - 1 - j) * d
            if k == 1 and s == 1:
                taps.append(x)
                continue
            nodes.append(helper.make_node("Slice", [
                x, const(np.array([j * d], np.int64), f"__conv_mm_i64_{j * d}"),
                const(np.array([end or np.iinfo(np.int64).max], np.int64), f"__conv_mm_end_{end}"),
                const(np.array([2], np.int64), "__conv_mm_axis2"),
                const(np.array([s], np.int64), f"__conv_mm_step_{s}")], [f"{p}_tap{j}"]))
            taps.append(f"{p}_tap{j}")
        cols = taps[0]
        if k > 1:
            nodes.append(helper.make_node("Concat", taps, [p + "_cols"], axis=1))
            cols = p + "_cols"
        a = np.ascontiguousarray(w.transpose(0, 2, 1).reshape(n_out, k * n_in))  # [m, j·C + c]
        if a.dtype == np.int8:
            a = (a.astype(np.int16) + 128).astype(np.uint8)
            z = numpy_helper.to_array(inits[w_zero]) if w_zero else np.zeros((), np.int8)
            w_zero = const((z.astype(np.int16) + 128).astype(np.uint8), p + "_w_zero")
        nodes.append(helper.make_node("MatMulInteger", [const(a, p + "_w"), cols, w_zero, x_zero],
                                      [n.output[0]], name=p))
        done += 1
    if not done:
        return model, 0
    del g.node[:]
    g.node.extend(nodes)
    used = {i for node in g.node for i in node.input}
    kept = [t for t in g.initializer if t.name in used]
    del g.initializer[:]
    g.initializer.extend(kept)
    onnx.checker.check_model(m)
    return m, done
