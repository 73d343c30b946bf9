"""INT8 graph: the conv padding rewrite is exact, and in the quantized tiny model as ONNX Runtime
optimises it every conv, concat, add and pool runs in INT8 and fits the fast symmetric kernel."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import numpy_helper
from test_export import HW, exported, lively, tiny  # noqa: F401  (fixtures)
from toy_data import make_toy_samples

from unified_net.core.preprocess import prepare
from unified_net.export.int8_graph import conv_fits_int8_kernel, pad_convs_for_int8
from unified_net.export.onnx_export import read_metadata

# Ops other than QLinear*/Nhwc* allowed in the optimised INT8 graph: layout and Q/DQ glue, the
# heads' output slices and sigmoid, the stem's channel pad and the (uint8) Resize.
OTHER_OPS_ALLOWED = {"QuantizeLinear", "DequantizeLinear", "Transpose", "Slice", "Resize", "Sigmoid", "Pad"}


def _conv_shapes(model: onnx.ModelProto) -> list[tuple[str, tuple[int, ...], int]]:
    inits = {t.name: t for t in model.graph.initializer}
    out = []
    for n in model.graph.node:
        if n.op_type in ("Conv", "QLinearConv"):
            w = n.input[1] if n.op_type == "Conv" else n.input[3]
            group = next((a.i for a in n.attribute if a.name == "group"), 1)
            if w in inits:
                out.append((n.name, tuple(inits[w].dims), group))
    return out


def _session(path, optimized=None) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if optimized:
        opts.optimized_model_filepath = str(optimized)
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def test_conv_padding_is_exact(exported, tmp_path):  # noqa: F811
    model = onnx.load(str(exported))
    before = [s for s in _conv_shapes(model) if not conv_fits_int8_kernel(s[1][0], s[1][1], s[2])]
    assert before, "the tiny model has small-output head convs and a 3-channel stem: something to pad"
    padded, changed = pad_convs_for_int8(model)
    assert sorted(changed) == sorted(s[0] for s in before)
    assert all(conv_fits_int8_kernel(s[1][0], s[1][1], s[2]) for s in _conv_shapes(padded))
    onnx.checker.check_model(padded)
    onnx.save(padded, str(tmp_path / "padded.onnx"))
    x = np.random.default_rng(0).standard_normal((2, 3, *HW)).astype(np.float32)
    a, b = _session(exported), _session(tmp_path / "padded.onnx")
    assert [o.name for o in a.get_outputs()] == [o.name for o in b.get_outputs()]
    for u, v in zip(a.run(None, {"image": x}), b.run(None, {"image": x})):
        assert u.shape == v.shape
        np.testing.assert_allclose(v, u, rtol=0, atol=1e-5 * max(1.0, float(np.abs(u).max())))


def test_quantized_graph_runs_in_int8(tiny, exported, tmp_path):  # noqa: F811
    from unified_net.export.quantize import CalibrationFrame, quantize_int8

    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(4, seed=5)]
    q = quantize_int8(exported, tmp_path / "tiny.int8.onnx", frames)
    _session(q, tmp_path / "optimized.onnx")
    opt = onnx.load(str(tmp_path / "optimized.onnx"))
    kept = set(read_metadata(q)["float_nodes"])  # the mixed-range concats and their convs, float by choice
    ops = [n.op_type for n in opt.graph.node if n.name not in kept]
    assert "Conv" not in ops and "Concat" not in ops and "Add" not in ops and "MaxPool" not in ops and "Relu" not in ops, sorted(set(ops))
    others = {op for op in ops if not op.startswith(("QLinear", "Nhwc"))}
    assert others <= OTHER_OPS_ALLOWED, others - OTHER_OPS_ALLOWED
    convs = _conv_shapes(opt)
    assert len(convs) == ops.count("QLinearConv") > 10
    # QLinearConv weights are (M, C/g, kh, kw) in ORT's optimised graph as in ONNX
    assert all(conv_fits_int8_kernel(s[1][0], s[1][1], s[2]) for s in convs), [s for s in convs if not conv_fits_int8_kernel(s[1][0], s[1][1], s[2])]
    # No float Resize between quantized ops: each reads a quantized tensor, not a DequantizeLinear.
    qdq = onnx.load(str(q))
    producer = {o: n.op_type for n in qdq.graph.node for o in n.output}
    resizes = [n for n in qdq.graph.node if n.op_type == "Resize"]
    assert resizes and all(producer.get(n.input[0]) != "DequantizeLinear" for n in resizes)
    assert ops.count("Resize") == len(resizes) and ops.count("DequantizeLinear") <= len(int8_outputs(opt)) + 2


def test_concat_equalization_is_exact_and_evens_the_ranges(exported, tmp_path):  # noqa: F811
    from unified_net.export.int8_graph import equalize_concats
    from unified_net.export.quantize import CalibrationFrame, concat_channel_ranges

    model = pad_convs_for_int8(onnx.load(str(exported)))[0]
    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(3, seed=5)]
    ranges = concat_channel_ranges(model, frames)
    assert ranges and all(r.ndim == 1 and (r >= 0).all() for r in ranges.values())
    wide = {k: np.where(np.arange(len(r)) % 7 == 0, r * 100, r) for k, r in ranges.items()}  # every 7th channel 100x wider
    model, changed = equalize_concats(model, wide)
    assert changed, "the tiny decoder has conv -> [resize ->] concat -> conv chains"
    onnx.save(model, str(tmp_path / "equalized.onnx"))
    after = concat_channel_ranges(model, frames)
    for name in changed:  # the wide channels now at most the median: no channel 100x the others
        cat = next(n.output[0] for n in model.graph.node if (n.name or n.output[0]) == name)
        assert after[cat].max() <= 2 * np.median(wide[cat]), cat
    x = np.random.default_rng(0).standard_normal((1, 3, *HW)).astype(np.float32)
    for u, v in zip(_session(exported).run(None, {"image": x}), _session(tmp_path / "equalized.onnx").run(None, {"image": x})):
        np.testing.assert_allclose(v, u, rtol=0, atol=1e-4 * max(1.0, float(np.abs(u).max())))


def test_mixed_range_concats_stay_float():
    from onnx import TensorProto, helper
    from onnxruntime.quantization.calibrate import CalibrationMethod, TensorsData

    from unified_net.export.quantize import mixed_range_concats

    w = numpy_helper.from_array(np.ones((4, 4, 1, 1), np.float32), "w")
    nodes = [helper.make_node("Concat", ["wide", "narrow"], ["cat"], name="cat", axis=1), helper.make_node("Conv", ["cat", "w"], ["y"], name="conv"),
             helper.make_node("Concat", ["wide", "wide2"], ["cat2"], name="cat2", axis=1), helper.make_node("Conv", ["cat2", "w"], ["y2"], name="conv2")]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 2, 4, 4]) for n in ("wide", "narrow", "wide2")],
                              [helper.make_tensor_value_info(n, TensorProto.FLOAT, None) for n in ("y", "y2")], [w])
    span = {"wide": (-50.0, 60.0), "narrow": (0.0, 1.2), "wide2": (-10.0, 12.0), "cat": (-50.0, 60.0), "cat2": (-50.0, 60.0)}
    ranges = TensorsData(CalibrationMethod.MinMax, {k: (np.float32(lo), np.float32(hi)) for k, (lo, hi) in span.items()})
    # "narrow" would get 3 of the 255 levels: its concat and the conv reading it stay float; 10-12 x 2 of 110 is enough.
    assert mixed_range_concats(helper.make_model(graph), ranges) == ["cat", "conv"]


def int8_outputs(model: onnx.ModelProto) -> list[str]:
    return [o.name for o in model.graph.output]


@pytest.mark.parametrize("m, c, group, fits", [(3, 256, 1, False), (16, 256, 1, True), (12, 256, 1, False), (20, 256, 1, True), (64, 3, 1, False), (64, 4, 1, True), (256, 1, 256, True)])
def test_kernel_fit_rule(m, c, group, fits):
    assert conv_fits_int8_kernel(m, c, group) == fits


def test_padded_weights_are_zero_beyond_the_original(exported):  # noqa: F811
    model = onnx.load(str(exported))
    shapes = {t.name: numpy_helper.to_array(t).copy() for t in model.graph.initializer}
    padded, changed = pad_convs_for_int8(model)
    new = {t.name: numpy_helper.to_array(t) for t in padded.graph.initializer}
    for n in padded.graph.node:
        if (n.name or n.output[0]) in changed and n.op_type == "Conv":
            w0, w1 = shapes[n.input[1]], new[n.input[1]]
            m, c = w0.shape[:2]
            assert np.array_equal(w1[:m, :c], w0) and not w1[m:].any() and not w1[:, c:].any()


def test_float_modules_keep_their_tensors_float(tiny, exported, tmp_path):  # noqa: F811
    from unified_net.export.quantize import CalibrationFrame, QuantizeError, module_float_nodes, quantize_int8

    with pytest.raises(QuantizeError, match="heads.pose: no layer"):
        module_float_nodes(onnx.load(str(exported)), ["heads.pose"])

    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(4, seed=5)]
    plain = onnx.load(str(quantize_int8(exported, tmp_path / "plain.int8.onnx", frames, log=lambda *_: None)))
    mixed = onnx.load(str(quantize_int8(exported, tmp_path / "mixed.int8.onnx", frames, log=lambda *_: None, float_modules=["decoder"])))

    def decoder_convs(model):  # decoder conv -> (its weight straight from an initializer, its output quantized)
        producer = {o: n for n in model.graph.node for o in n.output}
        readers = {}
        for n in model.graph.node:
            for i in n.input:
                readers.setdefault(i, []).append(n.op_type)
        out = {}
        for n in (n for n in model.graph.node if n.op_type == "Conv"):
            w = producer.get(n.input[1])  # a DequantizeLinear of the int8 weights, or none: float weights
            if (n.input[1] if w is None else w.input[0]).startswith("decoder."):
                out[n.name] = (w is None, "QuantizeLinear" in readers.get(n.output[0], []))
        return out

    assert decoder_convs(plain) and all(not float_w and quantized for float_w, quantized in decoder_convs(plain).values())
    assert decoder_convs(mixed).keys() == decoder_convs(plain).keys()
    assert all(float_w and not quantized for float_w, quantized in decoder_convs(mixed).values()), decoder_convs(mixed)
    assert set(decoder_convs(mixed)) <= set(read_metadata(tmp_path / "mixed.int8.onnx")["float_nodes"])
