"""INT8-friendly rewrite of an FP32 ONNX graph, applied just before static quantization.

In: an onnx.ModelProto (the CPU-friendly FP32 export). Out: an equivalent ModelProto (the same
inputs, outputs and values, up to float rounding) whose convs all fit ONNX Runtime's fast
symmetric INT8 conv kernel (MlasConvSym on AVX2/AVX-512/VNNI), which needs per group
input channels % 4 == 0 and output channels >= 16 and % 4 == 0. A conv that misses it falls
back to im2col + QGEMM, which at stride 4/2 costs about as much as a 128-channel conv: the
heads' 2-7 channel output convs and the 3-channel stem conv were over half the INT8 time.

- a conv with fewer than 16 (or not a multiple of 4) output channels computes extra zero
  channels (zero weights and bias) and a Slice keeps the real ones;
- a conv whose input channels are not a multiple of 4 reads its input through a zero Pad
  of the channel axis, the extra input channels having zero weights (the RGB stem: kept in
  FP32 instead, with its ReLU and max-pool, it measured slower);
- a decoder Concat whose channels span very different ranges (up to 50x the median on real
  frames) has them equalized: the widest channels divided in their producing convs, multiplied
  back in the weights of the convs reading them (equalize_concats), so one per-tensor uint8
  scale fits them all;
- where the heads meet (quantize.int8_ready_graph applies these from calibrated ranges): the
  heads' shared input cut to what their BN -> ReLU pass and scaled per channel
  (clip_head_inputs), the BN -> ReLU outputs equalized (equalize_depthwise_relus), and each
  head output conv's channels mapped onto [-1, 1] with a float rescale after it
  (normalize_output_convs);
- after quantization, DequantizeLinear -> bilinear Resize -> QuantizeLinear with one scale
  becomes a uint8 Resize (integer_resizes).

Only the INT8 graph is rewritten: the FP32 export stays the graph checked against torch.
"""

from __future__ import annotations

import numpy as np
from onnx import ModelProto, helper, numpy_helper

MIN_OUT_CHANNELS = 16  # MlasConvSym's output channel pack
CHANNEL_ALIGN = 4  # its input and output channel alignment


def _ceil(n: int, k: int) -> int:
    return -(-n // k) * k


def _attr(node, name: str, default):
    a = next((a for a in node.attribute if a.name == name), None)
    return default if a is None else helper.get_attribute_value(a)


def _index(graph) -> tuple[dict, dict[str, list], set[str]]:
    """A graph -> (tensor -> its producing node, tensor -> the nodes reading it, graph output names)."""
    producer = {o: n for n in graph.node for o in n.output}
    readers: dict[str, list] = {}
    for n in graph.node:
        for i in n.input:
            readers.setdefault(i, []).append(n)
    return producer, readers, {o.name for o in graph.output}


def conv_fits_int8_kernel(out_channels: int, in_channels_per_group: int, group: int) -> bool:
    """Whether an ungrouped conv of these sizes runs in the fast INT8 kernel (grouped convs
    other than depthwise never do; depthwise ones are left as they are)."""
    if group != 1:
        return True  # nothing to pad here: depthwise convs have their own kernel
    return out_channels >= MIN_OUT_CHANNELS and out_channels % CHANNEL_ALIGN == 0 and in_channels_per_group % CHANNEL_ALIGN == 0


def pad_convs_for_int8(model: ModelProto) -> tuple[ModelProto, list[str]]:
    """Rewrite (in place) every ungrouped Conv with constant weights that misses the fast
    INT8 kernel; -> (the model, names of the rewritten convs)."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), 0)
    if opset < 13:  # Slice and Pad take their parameters as inputs from opset 13 on
        raise ValueError(f"INT8 conv padding needs ONNX opset >= 13, the graph has {opset}")
    changed: list[str] = []
    new_nodes = []
    for node in graph.node:
        if node.op_type != "Conv" or node.input[1] not in inits or _attr(node, "group", 1) != 1:
            new_nodes.append(node)
            continue
        w = numpy_helper.to_array(inits[node.input[1]])
        m, c = w.shape[:2]
        if conv_fits_int8_kernel(m, c, 1):
            new_nodes.append(node)
            continue
        m2, c2 = max(MIN_OUT_CHANNELS, _ceil(m, CHANNEL_ALIGN)), _ceil(c, CHANNEL_ALIGN)
        padded = np.zeros((m2, c2, *w.shape[2:]), w.dtype)
        padded[:m, :c] = w
        name = node.name or node.output[0]
        inits[node.input[1]].CopyFrom(numpy_helper.from_array(padded, node.input[1]))
        if len(node.input) > 2 and node.input[2]:
            b = numpy_helper.to_array(inits[node.input[2]])
            inits[node.input[2]].CopyFrom(numpy_helper.from_array(np.pad(b, (0, m2 - m)), node.input[2]))
        if c2 != c:
            pads = numpy_helper.from_array(np.array([0, 0, 0, 0, 0, c2 - c, 0, 0], np.int64), f"{name}_channel_pads")
            graph.initializer.append(pads)
            padded_input = f"{name}_channel_padded_input"
            new_nodes.append(helper.make_node("Pad", [node.input[0], pads.name], [padded_input], name=f"{name}_channel_pad", mode="constant"))
            node.input[0] = padded_input
        if m2 != m:
            out = node.output[0]
            node.output[0] = f"{out}_channel_padded"
            new_nodes.append(node)
            consts = [numpy_helper.from_array(np.array([v], np.int64), f"{name}_slice_{k}") for k, v in (("starts", 0), ("ends", m), ("axes", 1))]
            graph.initializer.extend(consts)
            new_nodes.append(helper.make_node("Slice", [node.output[0], *(t.name for t in consts)], [out], name=f"{name}_channel_slice"))
        else:
            new_nodes.append(node)
        changed.append(name)
    del graph.node[:]
    graph.node.extend(new_nodes)
    # The exporter records initializer shapes as value_info too: those of padded weights are stale.
    resized = {i for n in new_nodes if n.op_type == "Conv" and (n.name or n.output[0]) in changed for i in n.input[1:]}
    keep = [v for v in graph.value_info if v.name not in resized]
    del graph.value_info[:]
    graph.value_info.extend(keep)
    return model, changed


def integer_resizes(model: ModelProto) -> tuple[ModelProto, list[str]]:
    """Rewrite (in place) every DequantizeLinear -> Resize -> QuantizeLinear chain whose Q and DQ
    share one scale and zero point into a Resize of the quantized tensor; -> (the model, names
    of the Resize nodes rewritten). ONNX Runtime keeps such a chain in float for a linear Resize
    (it would round differently from float): three passes over the tensor in float instead of
    one in uint8. The interpolation weights sum to 1, so with one scale and zero point both
    compute the same interpolation, and the integer one differs by its rounding (at most one
    quantization step, the size of the step Q rounds to anyway)."""
    graph = model.graph
    inits = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    producer, consumers, outputs = _index(graph)

    def same_params(a, b) -> bool:
        return all(x in inits and y in inits and np.array_equal(inits[x], inits[y]) for x, y in zip(a.input[1:3], b.input[1:3]))

    drop, changed = set(), []
    for node in graph.node:
        if node.op_type != "Resize":
            continue
        dq, users = producer.get(node.input[0]), consumers.get(node.output[0], [])
        if dq is None or dq.op_type != "DequantizeLinear" or len(consumers.get(dq.output[0], [])) != 1 or dq.output[0] in outputs:
            continue
        if len(users) != 1 or users[0].op_type != "QuantizeLinear" or node.output[0] in outputs or len(dq.input) < 3 or len(users[0].input) < 3:
            continue
        q = users[0]
        if not same_params(dq, q) or _attr(dq, "axis", 1) != _attr(q, "axis", 1) or inits[dq.input[1]].size != 1:
            continue
        node.input[0] = dq.input[0]
        node.output[0] = q.output[0]
        drop.update((id(dq), id(q)))
        changed.append(node.name or node.output[0])
    keep = [n for n in graph.node if id(n) not in drop]
    del graph.node[:]
    graph.node.extend(keep)
    return model, changed


def _scale_readers(tensor: str, offset: int, scale: np.ndarray, inits: dict, users: dict, outputs: set, channels: dict[str, int], apply: bool) -> bool:
    """Multiply, in every conv that reads `tensor` (directly or through Concats), the weights of
    input channels offset.. by `scale`, so that the conv computes the same from the tensor
    divided by `scale`; -> whether every reader could be (with apply=False: only checks)."""
    if tensor in outputs or not users.get(tensor):
        return False
    for node in users[tensor]:
        if node.op_type == "Concat" and _attr(node, "axis", 1) == 1:
            start = offset
            for i in node.input:  # channels of the inputs before this one (their sizes from the weights)
                if i == tensor:
                    break
                start += channels.get(i, -(10**9))  # an input of unknown size: no offset, refused below
            if start < 0 or not _scale_readers(node.output[0], start, scale, inits, users, outputs, channels, apply):
                return False
        elif node.op_type == "Relu":  # relu(x / s) = relu(x) / s for s > 0
            if not _scale_readers(node.output[0], offset, scale, inits, users, outputs, channels, apply):
                return False
        elif node.op_type == "Conv" and node.input[0] == tensor and node.input[1] in inits:
            w = numpy_helper.to_array(inits[node.input[1]])
            group = _attr(node, "group", 1)
            if group not in (1, w.shape[0]) or (group != 1 and w.shape[1] != 1):
                return False
            if apply:
                w = w.copy()
                sl = slice(offset, offset + len(scale))
                if group == 1:
                    w[:, sl] *= scale[None, :, None, None]
                else:  # depthwise: output channel c reads input channel c
                    w[sl] *= scale[:, None, None, None]
                inits[node.input[1]].CopyFrom(numpy_helper.from_array(w, node.input[1]))
        else:
            return False
    return True


def equalize_concats(model: ModelProto, channel_ranges: dict[str, np.ndarray], alpha: float = 1.0) -> tuple[ModelProto, list[str]]:
    """Rewrite (in place) every channel Concat whose inputs are convs (or bilinear Resizes of
    convs) read by nothing else, and whose readers are convs (also through ReLUs and further Concats),
    so that its channels span similar ranges: channel c of the producing conv is divided by
    s_c = (r_c / median r) ** alpha where r_c > median (r_c its calibrated max |value|, from
    `channel_ranges`: tensor -> per-channel range), and the readers' weights of that channel
    multiplied by s_c. Exact in float; in INT8 the concat's one per-tensor scale then fits all
    its channels (the decoder's widest channels reached -1570 on real frames beside laterals
    of +-11). -> (the model, names of the Concats rewritten)."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    producer, users, outputs = _index(graph)
    channels: dict[str, int] = {}  # tensor -> channel count, for the concat inputs walked
    changed = []
    for node in graph.node:
        if node.op_type != "Concat" or _attr(node, "axis", 1) != 1 or node.output[0] not in channel_ranges:
            continue
        convs = []
        for i in node.input:  # each input: Conv -> [Resize ->] this concat, nothing else reading them
            src = producer.get(i)
            if src is not None and src.op_type == "Resize" and len(users.get(src.input[0], [])) == 1:
                src = producer.get(src.input[0])
            ok = src is not None and src.op_type == "Conv" and src.input[1] in inits and _attr(src, "group", 1) == 1 and len(users.get(src.output[0], [])) == 1
            convs.append(src if ok else None)
            channels[i] = int(inits[src.input[1]].dims[0]) if ok else -(10**9)
        if any(c is None for c in convs):
            continue
        r = np.maximum(np.asarray(channel_ranges[node.output[0]], np.float64), 1e-6)
        if len(r) != sum(channels[i] for i in node.input):
            continue
        s = np.where(r > np.median(r), (r / np.median(r)) ** alpha, 1.0).astype(np.float32)
        if s.max() < 2 or not _scale_readers(node.output[0], 0, s, inits, users, outputs, channels, apply=False):
            continue  # nothing worth it, or a reader the channel scale cannot pass
        _scale_readers(node.output[0], 0, s, inits, users, outputs, channels, apply=True)
        start = 0
        for i, conv in zip(node.input, convs):
            part = s[start : start + channels[i]]
            start += channels[i]
            for name, shape in ((conv.input[1], (-1, 1, 1, 1)), *(((conv.input[2], (-1,)),) if len(conv.input) > 2 and conv.input[2] else ())):
                v = numpy_helper.to_array(inits[name]) / part.reshape(shape)
                inits[name].CopyFrom(numpy_helper.from_array(v.astype(np.float32), name))
        changed.append(node.name or node.output[0])
    return model, changed


# Logit of p = 0.0003: below it a sigmoid map reads as nothing to every decoder threshold, so an
# output conv's sigmoid channels need no uint8 levels there (their calibrated minimum reached -24).
SIGMOID_FLOOR = -8.0
# Ops between a head's output conv and the graph outputs that pass channels through unchanged or
# elementwise: what normalize_output_convs looks through.
_OUTPUT_SIDE_OPS = {"Slice", "Sigmoid", "Concat"}


def _constant(name: str, inits: dict, producer: dict) -> np.ndarray | None:
    if name in inits:
        return numpy_helper.to_array(inits[name])
    node = producer.get(name)
    if node is not None and node.op_type == "Constant":
        return numpy_helper.to_array(node.attribute[0].t)
    return None


def _sigmoid_only(tensor: str, n: int, inits: dict, producer: dict, users: dict, outputs: set) -> np.ndarray | None:
    """(n,) bool: which channels of `tensor` reach the graph outputs only through a Sigmoid (through
    channel Slices); None when a path to the outputs passes an op other than Slice/Sigmoid/Concat."""
    result = np.ones(n, bool)
    if tensor in outputs:
        result[:] = False
    for node in users.get(tensor, []):
        if node.op_type == "Sigmoid":
            continue
        if node.op_type == "Concat":
            if _sigmoid_only(node.output[0], 0, inits, producer, users, outputs) is None:
                return None
            result[:] = False  # a concat passes the channels on linearly (only feeds outputs: checked)
        elif node.op_type == "Slice":
            starts, ends = (_constant(i, inits, producer) for i in node.input[1:3])
            axes = _constant(node.input[3], inits, producer) if len(node.input) > 3 and node.input[3] else np.array([0])
            steps = _constant(node.input[4], inits, producer) if len(node.input) > 4 and node.input[4] else np.array([1])
            if starts is None or ends is None or axes is None or steps is None or list(axes) != [1] or list(steps) != [1]:
                return None
            s, e = int(np.clip(starts[0], 0, n)), int(np.clip(ends[0], 0, n))
            sub = _sigmoid_only(node.output[0], e - s, inits, producer, users, outputs)
            if sub is None:
                return None
            result[s:e] &= sub
        else:
            return None
    return result


def output_conv_tensors(model: ModelProto) -> dict[str, np.ndarray]:
    """The outputs of the heads' last convs: every ungrouped Conv with constant weights whose
    output reaches the graph outputs only through channel Slices, Sigmoids and Concats ->
    {its output tensor: (C,) bool, True for the channels that only a Sigmoid reads}."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    producer, users, outputs = _index(graph)
    found = {}
    for node in graph.node:
        if node.op_type != "Conv" or node.input[1] not in inits or _attr(node, "group", 1) != 1:
            continue
        if not users.get(node.output[0]) and node.output[0] not in outputs:
            continue
        n = int(inits[node.input[1]].dims[0])
        mask = _sigmoid_only(node.output[0], n, inits, producer, users, outputs)
        if mask is not None:
            found[node.output[0]] = mask
    return found


def normalize_output_convs(model: ModelProto, channel_ranges: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[ModelProto, list[str], list[str]]:
    """Rewrite (in place) each head output conv (output_conv_tensors) to compute its channels
    mapped onto [-1, 1], y' = (y - m_c) / s_c, with a float Mul and Add restoring y after it.
    m_c and s_c span channel c's calibrated [min, max] (`channel_ranges`: tensor -> per-channel
    minima and maxima), from SIGMOID_FLOOR up for the channels only a Sigmoid reads. One
    per-tensor uint8 scale then gives every channel 255 levels: the pose conv's limb maps (0..1)
    shared one scale with keypoint logits down to -24 and got 9 levels. Exact in float (outside
    the floor, where uint8 saturates anyway). -> (the model, the normalised conv outputs, whose
    calibrated range is to be [-1, 1], and the names of the nodes from there to the graph outputs,
    to be left in float: quantizing them gains nothing and costs levels)."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    producer, users, outputs = _index(graph)
    normalized, float_nodes, after = [], [], {}
    for tensor, sigmoid in output_conv_tensors(model).items():
        if tensor not in channel_ranges:
            continue
        conv = producer[tensor]
        lo, hi = (np.asarray(v, np.float64) for v in channel_ranges[tensor])
        lo = np.where(sigmoid, np.maximum(lo, SIGMOID_FLOOR), lo)
        hi = np.maximum(hi, lo)
        scale = np.where(hi - lo > 1e-6, (hi - lo) / 2, 1.0).astype(np.float32)
        mid = ((hi + lo) / 2).astype(np.float32)
        w = numpy_helper.to_array(inits[conv.input[1]])
        inits[conv.input[1]].CopyFrom(numpy_helper.from_array((w / scale.reshape(-1, 1, 1, 1)).astype(np.float32), conv.input[1]))
        name = conv.name or tensor
        if len(conv.input) > 2 and conv.input[2]:
            b = numpy_helper.to_array(inits[conv.input[2]])
        else:
            b = np.zeros(len(scale), np.float32)
            conv.input.append(f"{name}_bias")
            graph.initializer.append(numpy_helper.from_array(b, f"{name}_bias"))
            inits[f"{name}_bias"] = graph.initializer[-1]
        inits[conv.input[2]].CopyFrom(numpy_helper.from_array(((b - mid) / scale).astype(np.float32), conv.input[2]))
        shape = (1, -1, 1, 1)
        consts = [numpy_helper.from_array(scale.reshape(shape), f"{name}_channel_scale"), numpy_helper.from_array(mid.reshape(shape), f"{name}_channel_mid")]
        graph.initializer.extend(consts)
        unit, scaled = f"{tensor}_unit", f"{tensor}_rescaled"
        conv.output[0] = unit
        mul = helper.make_node("Mul", [unit, consts[0].name], [scaled], name=f"{name}_rescale")
        add = helper.make_node("Add", [scaled, consts[1].name], [tensor], name=f"{name}_recentre")
        after.setdefault(id(conv), []).extend((mul, add))
        normalized.append(unit)
        float_nodes += [mul.name, add.name]
        stack = [tensor]  # every node from there to the outputs stays float
        while stack:
            for node in users.get(stack.pop(), []):
                float_nodes.append(node.name)
                stack.extend(node.output)
    nodes = [m for n in graph.node for m in (n, *after.get(id(n), ()))]
    del graph.node[:]
    graph.node.extend(nodes)
    return model, normalized, list(dict.fromkeys(float_nodes))


# Margin below the heads' lowest ReLU threshold kept on a decoder output channel that is
# bilinearly upsampled, as a share of the channel's useful range: the ReLU has to go before the
# Resize there, and an interpolated cell above the threshold can have a neighbour below it.
UPSAMPLED_MARGIN = 0.5


def clip_head_inputs(model: ModelProto, channel_ranges: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[ModelProto, list[str]]:
    """Rewrite (in place) every channel Concat whose readers are all 1x1 depthwise convs (the
    heads' BNs) each read only by a ReLU, and whose inputs are convs (or bilinear Resizes of
    convs) read by nothing else: each channel c of the concat keeps only the interval the heads
    can see, [t_c, max_c] with t_c the lowest value any head's BN -> ReLU passes (all their
    scales positive; else the calibrated minimum), shifted to [0, max_c - t_c] by a ReLU on the
    producing conv (its bias minus t_c, the readers' biases plus a_c t_c), and every channel
    scaled to the median such length (the producer divides, the readers multiply). Exact for
    the convs read directly; a conv read through a Resize keeps UPSAMPLED_MARGIN more below t_c.
    The heads' BNs keep only the top of each channel (the pose head's a median 1/20 of its
    range) and one uint8 scale over the whole concat left them a few levels. -> (the model,
    names of the Concats rewritten)."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    producer, users, outputs = _index(graph)
    arr = lambda name: numpy_helper.to_array(inits[name])  # noqa: E731
    put = lambda name, v: inits[name].CopyFrom(numpy_helper.from_array(np.asarray(v, np.float32), name))  # noqa: E731
    relus, changed = {}, []
    for node in graph.node:
        if node.op_type != "Concat" or _attr(node, "axis", 1) != 1 or node.output[0] not in channel_ranges or node.output[0] in outputs:
            continue
        readers = users.get(node.output[0], [])
        ok = bool(readers)
        for r in readers:
            w = inits.get(r.input[1]) if r.op_type == "Conv" and len(r.input) > 2 and r.input[2] in inits else None
            ok &= w is not None and _attr(r, "group", 1) == int(w.dims[0]) and list(w.dims[1:]) == [1, 1, 1]
            nxt = users.get(r.output[0], [])
            ok &= len(nxt) == 1 and nxt[0].op_type == "Relu" and r.output[0] not in outputs
        parts = []  # (conv, upsampled) per concat input
        for i in node.input:
            src, up = producer.get(i), False
            if src is not None and src.op_type == "Resize" and _attr(src, "mode", b"nearest") in (b"linear", "linear") and len(users.get(src.input[0], [])) == 1:
                src, up = producer.get(src.input[0]), True
            ok &= src is not None and src.op_type == "Conv" and src.input[1] in inits and _attr(src, "group", 1) == 1 and len(users.get(src.output[0], [])) == 1
            parts.append((src, up))
        if not ok:
            continue
        lo, hi = (np.asarray(v, np.float64) for v in channel_ranges[node.output[0]])
        a = np.stack([arr(r.input[1]).reshape(-1) for r in readers]).astype(np.float64)
        b = np.stack([arr(r.input[2]) for r in readers]).astype(np.float64)
        if a.shape[1] != len(lo):
            continue
        positive = (a > 0).all(0)
        t = np.where(positive, (-b / np.where(a > 0, a, 1)).min(0), lo)
        t = np.clip(t, lo, hi)
        shift = t.copy()
        start = 0
        for src, up in parts:
            n = int(inits[src.input[1]].dims[0])
            if up:
                shift[start : start + n] -= UPSAMPLED_MARGIN * (hi - t)[start : start + n]
            start += n
        if start != len(lo):
            continue
        length = hi - shift
        active = length > 1e-6 * max(float(length.max()), 1e-12)  # a channel no head ever sees in calibration keeps its scale
        if not active.any():
            continue
        scale = np.where(active, length / np.median(length[active]), 1.0)
        for r in readers:  # a (x' s + shift) + b, x' the shifted, scaled channel
            put(r.input[2], arr(r.input[2]) + arr(r.input[1]).reshape(-1) * shift)
            put(r.input[1], arr(r.input[1]) * scale.reshape(-1, 1, 1, 1))
        start = 0
        for src, _ in parts:
            n = int(inits[src.input[1]].dims[0])
            sh, sc = shift[start : start + n], scale[start : start + n]
            start += n
            name = src.name or src.output[0]
            if len(src.input) < 3 or not src.input[2]:
                bias = numpy_helper.from_array(np.zeros(n, np.float32), f"{name}_bias")
                graph.initializer.append(bias)
                inits[bias.name] = graph.initializer[-1]
                del src.input[2:]
                src.input.append(bias.name)
            put(src.input[2], (arr(src.input[2]) - sh) / sc)
            put(src.input[1], arr(src.input[1]) / sc.reshape(-1, 1, 1, 1))
            out = src.output[0]
            src.output[0] = f"{out}_before_clip"
            relus[id(src)] = helper.make_node("Relu", [src.output[0]], [out], name=f"{name}_clip")
        changed.append(node.name or node.output[0])
    nodes = [m for n in graph.node for m in ((n, relus[id(n)]) if id(n) in relus else (n,))]
    del graph.node[:]
    graph.node.extend(nodes)
    return model, changed


def equalize_depthwise_relus(model: ModelProto, channel_ranges: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[ModelProto, list[str]]:
    """Rewrite (in place) every 1x1 depthwise conv (a head's BN) -> ReLU -> convs chain so that
    the ReLU's channels span the median range: channel c of the depthwise conv divided by
    s_c = max_c / median max (`channel_ranges` of the ReLU outputs), the reading convs' input
    channel c multiplied by s_c. Exact in float. -> (the model, names of the ReLUs rewritten)."""
    graph = model.graph
    inits = {t.name: t for t in graph.initializer}
    producer, users, outputs = _index(graph)
    changed = []
    for relu in graph.node:
        if relu.op_type != "Relu" or relu.output[0] not in channel_ranges or relu.output[0] in outputs:
            continue
        dw = producer.get(relu.input[0])
        if dw is None or dw.op_type != "Conv" or dw.input[1] not in inits or len(dw.input) < 3 or dw.input[2] not in inits or len(users.get(dw.output[0], [])) != 1:
            continue
        w = numpy_helper.to_array(inits[dw.input[1]])
        if _attr(dw, "group", 1) != w.shape[0] or w.shape[1:] != (1, 1, 1):
            continue
        readers = users.get(relu.output[0], [])
        if not readers or any(r.op_type != "Conv" or r.input[0] != relu.output[0] or r.input[1] not in inits or _attr(r, "group", 1) != 1 for r in readers):
            continue
        hi = np.asarray(channel_ranges[relu.output[0]][1], np.float64)
        active = hi > 1e-6
        if not active.any():
            continue
        s = np.where(active, hi / np.median(hi[active]), 1.0).astype(np.float32)
        inits[dw.input[1]].CopyFrom(numpy_helper.from_array(w / s.reshape(-1, 1, 1, 1), dw.input[1]))
        b = numpy_helper.to_array(inits[dw.input[2]])
        inits[dw.input[2]].CopyFrom(numpy_helper.from_array(b / s, dw.input[2]))
        for r in readers:
            rw = numpy_helper.to_array(inits[r.input[1]])
            inits[r.input[1]].CopyFrom(numpy_helper.from_array(rw * s.reshape(1, -1, 1, 1), r.input[1]))
        changed.append(relu.name or relu.output[0])
    return model, changed
