"""INT8 static quantization (QDQ) of an exported FP32 ONNX model, and its accuracy check.

In: an FP32 .onnx from unified_net.export.onnx_export, calibration frames from data specs
("KIND:PATH" as in `eval --data`, e.g. `synthetic:generate`, `coco_keypoints:ann.json`), image
folders / MCAP logs / videos, or a config's sources (SourceConfig: its options and split), and
labelled samples to compare on. Out: an INT8 .onnx (weights per channel int8, activations
uint8, QDQ format) with the same inputs, outputs and metadata, and a table of the change of
each headline metric (pose AP, detection F1 per class, IoU per class) against FP32.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from unified_net.core.config import Config, SourceConfig
from unified_net.core.outputs import staged
from unified_net.core.preprocess import Letterbox, prepare
from unified_net.core.progress import progress as progress_bar


class QuantizeError(ValueError):
    """Calibration data or a model that cannot be quantized; the message names the file."""


@dataclass
class CalibrationFrame:
    """One network input (1, 3, H, W) float32 with its letterbox and labels (a Sample or None)."""

    image_id: str
    batch: np.ndarray
    letterbox: Letterbox
    sample: object | None = None


def as_source(spec: str | SourceConfig, count: int) -> str | SourceConfig:
    """A --calib / --compare value -> an existing path (image folder, log, video) or a SourceConfig;
    `synthetic:generate` without a count renders `count` scenes (what the caller takes)."""
    if isinstance(spec, str):
        if Path(spec).exists():
            return spec
        if ":" not in spec:
            raise FileNotFoundError(f"{spec}: data not found (give an image folder, an MCAP log, a video or KIND:PATH)")
        spec = SourceConfig.parse_spec(spec)
    if spec.kind == "synthetic" and spec.path == "generate" and "count" not in spec.options:
        spec = spec.model_copy(update={"options": {**spec.options, "count": count}})
    return spec


def _iter_images(source: str | SourceConfig, limit: int) -> Iterator[tuple[str, np.ndarray, object | None]]:
    """(image id, BGR image, Sample or None): at most `limit` from one source (as_source)."""
    if isinstance(source, str):
        from unified_net.io.image_sources import ImageSource

        for frame in ImageSource(Path(source)):
            if frame.image is not None:
                yield frame.image_id, frame.image, None
        return
    from unified_net.data.sources import load_source

    update = {"limit": limit if source.limit is None else min(limit, source.limit)}
    for sample in load_source(source.model_copy(update=update), progress=False):
        yield sample.image_id, sample.image, sample


def _label(source: str | SourceConfig) -> str:
    return source if isinstance(source, str) else f"{source.kind}:{source.path}"


# Frames calibrated on by default. With 128, which 128 moved the shipped model's INT8 pose AP by
# a point (run 8's weights: -0.3 on one set of 119, -1.3 on today's 128); with 512 every metric of
# run 15 lies within its point of FP32 (README: INT8 accuracy). Min/max ranges need the rare frames.
CALIBRATION_FRAMES = 512


def calibration_frames(sources: Sequence[str | SourceConfig] | str, hw: tuple[int, int], limit: int = CALIBRATION_FRAMES) -> list[CalibrationFrame]:
    """Up to `limit` frames letterboxed to `hw` = (H, W) and normalised like the runners, an
    equal share from each source (the first frames of each; a source with fewer gives what it
    has, and the sources after it share the rest), so exactly `limit` where the data has them."""
    sources = [sources] if isinstance(sources, (str, SourceConfig)) else list(sources)
    if not sources:
        raise QuantizeError("no calibration sources given")
    resolved = [as_source(s, math.ceil(limit / len(sources))) for s in sources]  # every spec checked before any frame is read
    frames = []
    for i, source in enumerate(resolved):
        share = -(-(limit - len(frames)) // (len(resolved) - i))  # an equal share of what is left (rounded up)
        if share == 0:  # more sources than frames: the last ones are not needed
            break
        got = 0
        for image_id, image, sample in _iter_images(source, share):
            batch, lb = prepare(image, net_hw=hw)
            frames.append(CalibrationFrame(image_id, batch, lb, sample))
            got += 1
            if got >= share:
                break
        if got == 0:
            raise QuantizeError(f"{_label(source)}: no usable frames for calibration")
    if len(frames) < 2:
        raise QuantizeError(f"{', '.join(map(_label, resolved))}: {len(frames)} usable frames; calibration needs at least 2")
    return frames


def _reader(frames: list[CalibrationFrame], input_name: str):
    """The frames as ONNX Runtime's calibration data reader."""
    from onnxruntime.quantization import CalibrationDataReader

    class FrameReader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(frames)

        def get_next(self):
            f = next(self._it, None)
            return None if f is None else {input_name: f.batch}

    return FrameReader()


def channel_min_max(model, frames: list[CalibrationFrame], names: Sequence[str], tick: Callable[[int], object] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """An ONNX model (ModelProto), frames and names of its 4-D tensors -> per tensor the per-channel
    minima and maxima over the frames (FP32); tick(1) after each frame (a progress bar's update)."""
    import onnx
    import onnxruntime as ort

    probe = onnx.ModelProto()
    probe.CopyFrom(model)
    outputs = {o.name for o in probe.graph.output}
    probe.graph.output.extend(onnx.helper.make_tensor_value_info(n, onnx.TensorProto.FLOAT, None) for n in names if n not in outputs)
    session = ort.InferenceSession(probe.SerializeToString(), providers=["CPUExecutionProvider"])
    ranges: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for f in frames:
        for name, value in zip(names, session.run(list(names), {probe.graph.input[0].name: f.batch})):
            if value.ndim == 4:
                lo, hi = value.min(axis=(0, 2, 3)), value.max(axis=(0, 2, 3))
                ranges[name] = (lo, hi) if name not in ranges else (np.minimum(ranges[name][0], lo), np.maximum(ranges[name][1], hi))
        if tick is not None:
            tick(1)
    return ranges


def concat_channel_ranges(model, frames: list[CalibrationFrame], tick: Callable[[int], object] | None = None) -> dict[str, np.ndarray]:
    """An ONNX model (ModelProto) and frames -> per channel max |value| of every channel Concat's
    output over the frames (FP32), for int8_graph.equalize_concats."""
    outputs = {o.name for o in model.graph.output}
    names = [n.output[0] for n in model.graph.node if n.op_type == "Concat" and n.output[0] not in outputs]
    return {k: np.maximum(-lo, hi) for k, (lo, hi) in channel_min_max(model, frames, names, tick).items()}


# Passes over the calibration frames in quantize_int8 (int8_ready_graph's four range probes, then
# ONNX Runtime's calibration), for the progress total.
CALIBRATION_PASSES = 5
CALIBRATION_CHUNK = 8  # frames per calibration pass: ORT holds all their intermediate tensors (tens of MB each)
# The ops quantized (a BatchNormalization left standing, before a ReLU, not foldable, stays FP32).
OP_TYPES = ["Conv", "Add", "Concat", "Resize", "MaxPool", "Relu", "Pad"]
# A Concat input whose calibrated range is under this share of the output's would get fewer than
# about 255 * share uint8 levels in the shared per-tensor scale (the fed-back pose maps, 0..1.2,
# beside decoder features of +-60 got 3 levels): such a Concat and its conv consumers stay float.
MIN_RANGE_SHARE = 1 / 16
# The two convs whose outputs make the stride-8 decoder concat (the CPU graph's names for the
# stride-16 step and the stride-8 lateral), kept in float by default: in INT8 they cost the
# shipped model about a point of robot F1, in float about 5 % of the INT8 latency (README, INT8).
DEFAULT_FLOAT_MODULES = ("decoder.conv3", "decoder.lat2")


def _span(ranges, name: str) -> float | None:
    r = ranges.data.get(name) if name in ranges else None
    return None if r is None else float(np.max(r.range_value[1]) - np.min(r.range_value[0]))


def mixed_range_concats(model, ranges) -> list[str]:
    """An ONNX model and its calibrated ranges (TensorsData) -> names of the Concats with an
    input far narrower than the output (MIN_RANGE_SHARE) and of the Convs that read them: the
    nodes to keep in float."""
    keep = []
    for node in model.graph.node:
        if node.op_type != "Concat":
            continue
        out = _span(ranges, node.output[0])
        spans = [_span(ranges, i) for i in node.input]
        if out and any(s is not None and s < out * MIN_RANGE_SHARE for s in spans):
            keep.append(node.name)
            keep += [n.name for n in model.graph.node if n.op_type == "Conv" and node.output[0] in n.input]
    return keep


def _layers_near(name: str, inits) -> str:
    """For the error on an unknown layer name: the layer names one level below the longest
    leading part of `name` that names layers ("under decoder: decoder.conv2, ..."), or the
    top-level modules. They are the exported graph's names: folded BN convs are decoder.conv2..
    where the model says decoder.step2.0."""
    layers = [i for i in inits if i.endswith((".weight", ".bias"))]
    parts = name.split(".")
    depth = 0
    while depth < len(parts) - 1 and any(i.startswith(".".join(parts[: depth + 1]) + ".") for i in layers):
        depth += 1
    under = ".".join(parts[:depth]) + "." if depth else ""
    names = sorted({".".join(i.split(".")[: depth + 1]) for i in layers if i.startswith(under)})
    return f"{f'under {under[:-1]}' if depth else 'its modules'}: {', '.join(names)}"


def module_float_nodes(model, prefixes: Sequence[str]) -> list[str]:
    """An ONNX model and model-module prefixes (e.g. "decoder", "heads.robot_pose": the start of
    the weights' names) -> names of the quantizable nodes to keep in float: every node with a
    weight of such a module, and every weightless node (ReLU, Concat, Resize, ...) all of whose
    tensor inputs come from nodes kept in float. Keeping a tensor in float needs its producer
    and all its readers float: ONNX Runtime puts one Q/DQ pair on a tensor as soon as one
    reader is quantized (the heads share the decoder output)."""
    prefixes = tuple(p.rstrip(".") + "." for p in prefixes)
    inits = {t.name for t in model.graph.initializer}
    for p in prefixes:
        if not any(i.startswith(p) for i in inits):
            raise QuantizeError(f"--int8-float {p[:-1]}: no layer of the model is named so ({_layers_near(p[:-1], inits)})")
    float_tensors: set[str] = set()
    names = []
    for node in model.graph.node:  # in topological order
        params = [i for i in node.input if i in inits and i.endswith((".weight", ".bias"))]  # not a Resize's scales, a Slice's ends
        activations = [i for i in node.input if i and i not in inits]
        if params:
            keep = any(p.startswith(prefixes) for p in params)
        else:
            keep = bool(activations) and all(i in float_tensors for i in activations)
        if keep:
            float_tensors.update(node.output)
            if node.op_type in OP_TYPES:
                names.append(node.name)
    return names


def int8_ready_graph(model, frames: list[CalibrationFrame], tick: Callable[[int], object] | None = None) -> tuple[object, list[str], list[str]]:
    """An FP32 ONNX model (ModelProto, changed in place) and calibration frames -> (the same function
    as a graph that quantizes well, the head output tensors whose calibrated range is to be [-1, 1],
    the nodes to leave in float between them and the graph outputs). The rewrites are exact in
    float but for the clip before an upsampling (int8_graph.UPSAMPLED_MARGIN)."""
    from unified_net.export import int8_graph as g

    # Every conv in the shape of the fast INT8 kernel.
    model = g.pad_convs_for_int8(model)[0]
    # The decoder concats' channels on one scale: their widest channels reach 50x the median on
    # real frames, which a per-tensor uint8 scale cannot hold beside the rest.
    model = g.equalize_concats(model, concat_channel_ranges(model, frames, tick))[0]
    # The shared decoder output cut to what the heads' BN -> ReLU can see, each channel on one
    # scale: the pose head's BN keeps the top twentieth of a channel's range.
    concats = [n.output[0] for n in model.graph.node if n.op_type == "Concat"]
    model = g.clip_head_inputs(model, channel_min_max(model, frames, concats, tick))[0]
    # The heads' BN -> ReLU outputs, the output convs' inputs, on one scale per channel.
    # (only the ReLUs after a depthwise conv are probed: the backbone's would cost a pass over every activation)
    producer = {o: n for n in model.graph.node for o in n.output}
    relus = [n.output[0] for n in model.graph.node if n.op_type == "Relu" and getattr(producer.get(n.input[0]), "op_type", None) == "Conv"
             and any(a.name == "group" and a.i > 1 for a in producer[n.input[0]].attribute)]
    model = g.equalize_depthwise_relus(model, channel_min_max(model, frames, relus, tick))[0]
    # Each head output conv's channels on [-1, 1] (a float Mul and Add after it): limb maps of
    # 0..1 beside keypoint logits of -24..6 got 9 levels of the shared scale.
    heads_out = g.output_conv_tensors(model)
    return g.normalize_output_convs(model, channel_min_max(model, frames, list(heads_out), tick))


def default_float_modules(model) -> list[str]:
    """DEFAULT_FLOAT_MODULES where the ONNX model has all of them (the CPU-friendly graph), else
    none (the published graph names its decoder convs differently)."""
    inits = [t.name for t in model.graph.initializer]
    found = all(any(i.startswith(m + ".") for i in inits) for m in DEFAULT_FLOAT_MODULES)
    return list(DEFAULT_FLOAT_MODULES) if found else []


def quantize_int8(fp32_path: str | Path, out: str | Path, frames: list[CalibrationFrame], log=print, float_modules: Sequence[str] | None = None, progress: bool = False) -> Path:
    """Static QDQ quantization calibrated (min/max) on `frames` of the graph int8_ready_graph makes,
    the bilinear resizes in uint8 (int8_graph), the concats still mixing ranges in float
    (mixed_range_concats), and the nodes of `float_modules` (module_float_nodes, e.g. ["decoder",
    "heads"]; None: default_float_modules, () for none) in float; metadata copied, graph "int8".
    `progress`: one bar over the CALIBRATION_PASSES passes over the frames."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.calibrate import TensorData, create_calibrator, save_tensors_data

    from unified_net.export.onnx_export import METADATA_PREFIX, write_metadata

    fp32_path, out = Path(fp32_path), Path(out)
    model = onnx.load(str(fp32_path))
    input_name = model.graph.input[0].name
    float_modules = default_float_modules(model) if float_modules is None else list(float_modules)
    module_float_nodes(model, float_modules)  # a name that matches no layer: refused before the minutes of calibration
    props = {p.key: p.value for p in model.metadata_props}
    props[METADATA_PREFIX + "graph"] = json.dumps("int8")
    props[METADATA_PREFIX + "calibration_frames"] = json.dumps(len(frames))
    props[METADATA_PREFIX + "float_modules"] = json.dumps(float_modules)
    bar = progress_bar("int8 calibration", total=CALIBRATION_PASSES * len(frames), enabled=progress, unit="frame")
    with staged(out) as final, tempfile.TemporaryDirectory() as tmp, bar:
        # Shape inference + ORT's own graph clean-up first, as onnxruntime recommends.
        from onnxruntime.quantization.shape_inference import quant_pre_process

        pre = Path(tmp) / "pre.onnx"
        try:
            quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
        except Exception as err:  # the pre-processing is an optimisation, not a requirement
            log(f"quantization pre-processing skipped ({type(err).__name__}: {str(err)[:120]})")
            pre = fp32_path
        from unified_net.export.int8_graph import integer_resizes

        padded = Path(tmp) / "padded.onnx"
        padded_model, unit_outputs, output_side = int8_ready_graph(onnx.load(str(pre)), frames, bar.update)
        onnx.save(padded_model, str(padded))
        # Calibrate once, choose the float nodes from the ranges, quantize with those ranges.
        method = CalibrationMethod.MinMax
        calibrator = create_calibrator(padded, OP_TYPES, augmented_model_path=str(Path(tmp) / "augmented.onnx"), calibrate_method=method)
        for start in range(0, len(frames), CALIBRATION_CHUNK):  # ORT keeps every tensor of the frames of one call
            calibrator.collect_data(_reader(frames[start : start + CALIBRATION_CHUNK], input_name))
            bar.update(len(frames[start : start + CALIBRATION_CHUNK]))
        ranges = calibrator.compute_data()
        del calibrator
        for name in (n for n in unit_outputs if n in ranges):  # they saturate outside [-1, 1] (sigmoid floor)
            ranges[name] = TensorData(lowest=np.array(-1.0, np.float32), highest=np.array(1.0, np.float32))
        cache = Path(tmp) / "ranges.json"
        save_tensors_data(ranges, cache)
        keep_float = list(dict.fromkeys(mixed_range_concats(padded_model, ranges) + module_float_nodes(padded_model, float_modules) + output_side))
        props[METADATA_PREFIX + "float_nodes"] = json.dumps(keep_float)
        quantized = Path(tmp) / "int8.onnx"
        quantize_static(
            str(padded), str(quantized), None,
            quant_format=QuantFormat.QDQ, per_channel=True,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,  # U8S8: the VNNI kernels
            calibrate_method=method, calibration_cache_path=str(cache),
            op_types_to_quantize=OP_TYPES, nodes_to_exclude=keep_float,
            extra_options={"WeightSymmetric": True, "ActivationSymmetric": False},
        )
        # Bilinear resizes on the uint8 tensors (ORT keeps DQ -> Resize -> Q in float).
        onnx.save(integer_resizes(onnx.load(str(quantized)))[0], str(quantized))
        write_metadata(quantized, props, dest=final)  # one self-contained file, renamed over `out` last
    return out


# ---------------------------------------------------------------------------------------
# accuracy change INT8 vs FP32


# Largest accepted drop per labelled metric (the targets: pose AP 1 point, F1 and IoU 0.01).
MAX_DROP = 0.01


@dataclass
class Comparison:
    """INT8 against FP32 on labelled samples: metric -> (FP32, INT8), the headline numbers of
    unified_net.evaluation (pose AP, detection F1 overall and per class, IoU per class)."""

    images: int
    where: str
    metrics: dict[str, tuple[float, float]] = field(default_factory=dict)

    def lines(self) -> list[str]:
        """One table: a row per metric with both values, the change and PASS/MISS (drop <= MAX_DROP)."""
        width = max([len(k) for k in self.metrics] + [6])
        out = [f"INT8 vs FP32 on {self.images} labelled images ({self.where}); allowed drop {MAX_DROP}", f"  {'metric':<{width}}  FP32    INT8    change"]
        for k, (a, b) in self.metrics.items():
            out.append(f"  {k:<{width}}  {a:.4f}  {b:.4f}  {b - a:+.4f}  {'PASS' if a - b <= MAX_DROP else 'MISS'}")
        return out


def compare_int8(fp32_runner, int8_runner, samples: Sequence, cfg: Config, where: str = "comparison data", progress: bool = False) -> Comparison:
    """Evaluate both runners on the labelled `samples` as `unified-net eval` does (test size
    cfg.model.input.test_short_side) -> a Comparison of their headline numbers; `progress`: a
    bar for each pass."""
    from unified_net.evaluation.run import evaluate_samples, headline_numbers

    size = cfg.model.input.test_short_side
    a, b = (evaluate_samples(r, cfg.tasks, samples, size, where, progress, desc=f"int8 compare: {name}") for name, r in (("FP32", fp32_runner), ("INT8", int8_runner)))
    ha, hb = headline_numbers(a, cfg.tasks), headline_numbers(b, cfg.tasks)
    return Comparison(a["num_images"], where, {k: (ha[k], hb[k]) for k in ha if k in hb})
