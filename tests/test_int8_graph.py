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
    q = quantize_int8(exported, tmp_path / "tiny.int8.onnx", frames, float_modules=())  # every layer INT8 (the default keeps two decoder convs float)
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

    with pytest.raises(QuantizeError, match=r"heads.pose: no layer .*\(under heads: .*heads.robot_pose"):
        module_float_nodes(onnx.load(str(exported)), ["heads.pose"])
    with pytest.raises(QuantizeError, match=r"neck: no layer .*\(its modules: backbone, decoder, heads\)"):
        module_float_nodes(onnx.load(str(exported)), ["neck"])

    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(4, seed=5)]
    plain = onnx.load(str(quantize_int8(exported, tmp_path / "plain.int8.onnx", frames, log=lambda *_: None, float_modules=())))
    mixed = onnx.load(str(quantize_int8(exported, tmp_path / "mixed.int8.onnx", frames, log=lambda *_: None, float_modules=["decoder"])))
    default = onnx.load(str(quantize_int8(exported, tmp_path / "default.int8.onnx", frames, log=lambda *_: None)))

    def decoder_convs(model):  # decoder conv -> (its module, its weight straight from an initializer, its output quantized)
        producer = {o: n for n in model.graph.node for o in n.output}
        readers = {}
        for n in model.graph.node:
            for i in n.input:
                readers.setdefault(i, []).append(n.op_type)
        out = {}
        for n in (n for n in model.graph.node if n.op_type == "Conv"):
            w = producer.get(n.input[1])  # a DequantizeLinear of the int8 weights, or none: float weights
            weight = n.input[1] if w is None else w.input[0]
            if weight.startswith("decoder."):
                out[n.name] = (weight.rsplit(".", 1)[0], w is None, "QuantizeLinear" in readers.get(n.output[0], []))
        return out

    assert decoder_convs(plain) and all(not float_w and quantized for _, float_w, quantized in decoder_convs(plain).values())
    assert decoder_convs(mixed).keys() == decoder_convs(plain).keys()
    assert all(float_w and not quantized for _, float_w, quantized in decoder_convs(mixed).values()), decoder_convs(mixed)
    assert set(decoder_convs(mixed)) <= set(read_metadata(tmp_path / "mixed.int8.onnx")["float_nodes"])
    # By default the two convs that make the stride-8 concat stay float, the other decoder convs INT8.
    assert read_metadata(default)["float_modules"] == ["decoder.conv3", "decoder.lat2"] and read_metadata(plain)["float_modules"] == []
    float_convs = {module for module, float_w, quantized in decoder_convs(default).values() if float_w and not quantized}
    assert float_convs == {"decoder.conv3", "decoder.lat2"}, decoder_convs(default)


def _lean_model(top_slice_bns: bool = False):
    """The tiny model as the shipped config builds and decodes it: focal (sigmoid) keypoint and
    ball maps, robot_pose.fuse_s2 false (no stride-2 branch in the graph, so the decoder output is
    read by the four heads' BNs alone). top_slice_bns: the heads' BNs pass only the top tenth of
    each decoder channel on the toy frames, as the trained model's pose BN does."""
    import torch

    from unified_net.core.config import load_config, validate_tree
    from unified_net.model.network import build_model

    tree = load_config("configs/tiny.yaml").model_dump(mode="json")
    tree["tasks"]["robot_pose"] = {**tree["tasks"]["robot_pose"], "fuse_s2": False, "keypoint_loss": "focal"}
    tree["tasks"]["ball_goal"] = {**tree["tasks"]["ball_goal"], "heatmap_loss": "focal"}
    cfg = validate_tree(tree)
    torch.manual_seed(0)
    model = lively(build_model(cfg, log=lambda *_: None)).eval()
    if top_slice_bns:
        with torch.no_grad():
            f4 = torch.cat([model.decoder(model.backbone(torch.from_numpy(f.batch))) for f in _frames()]).transpose(0, 1).flatten(1)
            top, spread = torch.quantile(f4, 0.9, dim=1), f4.std(1)
            for head in model.heads.values():
                for block in head.modules():
                    if isinstance(block, torch.nn.Sequential) and isinstance(block[0], torch.nn.BatchNorm2d) and block[0].num_features == len(top):
                        block[0].running_mean.copy_(top)
                        block[0].running_var.copy_((spread / 4) ** 2)
                        block[0].weight.fill_(1.0)
                        block[0].bias.zero_()
    return model, cfg


@pytest.fixture(scope="module")
def lean(tmp_path_factory):
    from unified_net.export.onnx_export import export_onnx

    model, cfg = _lean_model()
    return export_onnx(model, cfg, tmp_path_factory.mktemp("lean") / "lean.onnx", HW)


def _frames(n: int = 4, seed: int = 5):
    from unified_net.export.quantize import CalibrationFrame

    return [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(n, seed=seed)]


def _outputs(model: onnx.ModelProto, frames) -> list[list[np.ndarray]]:
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return [session.run(None, {"image": f.batch}) for f in frames]


def test_head_input_clip_narrows_the_shared_tensor_and_keeps_the_outputs(lean, monkeypatch):  # noqa: F811
    from unified_net.export import int8_graph
    from unified_net.export.quantize import channel_min_max

    frames = _frames()
    base = pad_convs_for_int8(onnx.load(str(lean)))[0]
    before = _outputs(base, frames)
    concats = [n.output[0] for n in base.graph.node if n.op_type == "Concat"]
    ranges = channel_min_max(base, frames, concats)

    def rewritten(margin):
        monkeypatch.setattr(int8_graph, "UPSAMPLED_MARGIN", margin)
        model = onnx.ModelProto()
        model.CopyFrom(base)
        model, changed = int8_graph.clip_head_inputs(model, ranges)
        assert changed == ["node_cat_2"], "the decoder output, read by the four heads' BNs"
        error = np.mean([np.linalg.norm(b - a) / np.linalg.norm(a) for u, v in zip(before, _outputs(model, frames)) for a, b in zip(u, v)])
        return model, error

    model, error = rewritten(int8_graph.UPSAMPLED_MARGIN)
    cat = next(n.output[0] for n in model.graph.node if n.name == "node_cat_2")
    lo, hi = channel_min_max(model, frames, [cat])[cat]
    assert lo.min() >= 0  # shifted onto [0, length]: the ReLUs before the concat
    old_lo, old_hi = ranges[cat]
    # one uint8 scale spans max(hi) - min(lo): at least twice finer than over the raw decoder output
    assert hi.max() - lo.min() < (old_hi.max() - old_lo.min()) / 2
    producer = {o: n for n in model.graph.node for o in n.output}
    feeding = [producer[i] for i in producer[cat].input]
    # a ReLU on the conv before the resize, and on the lateral conv (that had no bias) straight before the concat
    assert [n.op_type for n in feeding] == ["Resize", "Relu"] and producer[feeding[0].input[0]].op_type == "Relu"
    # exact but for the clip below the upsampled half (the random tiny model's maps are wilder than trained ones)
    assert error < 1e-2, error
    assert rewritten(0.0)[1] > 2 * error  # the margin is what keeps the interpolated cells near the thresholds


def test_output_convs_normalised_onto_unit_range(lean):  # noqa: F811
    from unified_net.export.int8_graph import SIGMOID_FLOOR, normalize_output_convs, output_conv_tensors
    from unified_net.export.quantize import channel_min_max

    frames = _frames()
    model = pad_convs_for_int8(onnx.load(str(lean)))[0]
    before = _outputs(model, frames)
    heads = output_conv_tensors(model)
    producer = {o: n for n in model.graph.node for o in n.output}
    names = sorted(producer[t].input[1] for t in heads)
    assert names == ["heads.ball_goal.heatmap.2.weight", "heads.ball_goal.size.2.weight", "heads.field_lines.logits.2.weight", "heads.robot_pose.s4.2.weight"]
    # sigmoid maps (focal losses): the ball/goal/robot heatmap, the pose keypoints (after 5 limb maps, before the background)
    sig = {producer[t].input[1]: m for t, m in heads.items()}
    assert sig["heads.ball_goal.heatmap.2.weight"][:3].all() and not sig["heads.ball_goal.size.2.weight"][:2].any()
    assert sig["heads.robot_pose.s4.2.weight"][:12].tolist() == [False] * 5 + [True] * 6 + [False]
    assert not sig["heads.field_lines.logits.2.weight"][:3].any()
    model, unit, float_nodes = normalize_output_convs(model, channel_min_max(model, frames, list(heads)))
    assert len(unit) == 4 and {"Mul", "Add", "Sigmoid", "Slice"} <= {n.op_type for n in model.graph.node if n.name in float_nodes}
    lo, hi = zip(*channel_min_max(model, frames, unit).values())
    assert min(v.min() for v in lo) >= -1 - 1e-4 and max(v.max() for v in hi) <= 1 + 1e-4
    assert SIGMOID_FLOOR < -4  # a floor that no decoder threshold reaches (p < 2 %)
    for u, v in zip(before, _outputs(model, frames)):
        for a, b in zip(u, v):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-4 * max(1.0, float(np.abs(a).max())))


def test_int8_ready_graph_quantizes_closer_to_fp32(tmp_path, monkeypatch):
    """With heads' BNs that keep the top of each decoder channel (as trained ones do), the
    rewrites cut the INT8 error of the maps against FP32."""
    from unified_net.export import int8_graph, quantize
    from unified_net.export.int8_graph import equalize_concats
    from unified_net.export.onnx_export import export_onnx

    # The random tiny model's upsampled maps are wilder than trained ones: at the default margin
    # (0.5) its clip alone changes the maps by 4e-3, near the whole INT8 error; 2e-3 on real frames.
    monkeypatch.setattr(int8_graph, "UPSAMPLED_MARGIN", 1.0)
    float_modules = ["backbone", "decoder"]  # the heads and their shared input in INT8: where the rewrites act
    top = export_onnx(*_lean_model(top_slice_bns=True), tmp_path / "top.onnx", HW)
    frames = _frames(6)
    fp32 = _outputs(onnx.load(str(top)), frames)

    def error(path):
        got = _outputs(onnx.load(str(path)), frames)
        return float(np.mean([np.linalg.norm(b - a) / np.linalg.norm(a) for u, v in zip(fp32, got) for a, b in zip(u, v)]))

    new = error(quantize.quantize_int8(top, tmp_path / "new.int8.onnx", frames, log=lambda *_: None, float_modules=float_modules))

    def old_graph(model, frames, tick=None):  # before: conv padding and concat equalization only
        model = pad_convs_for_int8(model)[0]
        return equalize_concats(model, quantize.concat_channel_ranges(model, frames))[0], [], []

    monkeypatch.setattr(quantize, "int8_ready_graph", old_graph)
    old = error(quantize.quantize_int8(top, tmp_path / "old.int8.onnx", frames, log=lambda *_: None, float_modules=float_modules))
    assert new < 0.8 * old, (new, old)
