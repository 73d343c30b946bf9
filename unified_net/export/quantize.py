"""INT8 static quantization (QDQ) of an exported FP32 ONNX model, and its accuracy check.

In: an FP32 .onnx from unified_net.export.onnx_export, calibration frames from a data spec
("KIND:PATH" as in `eval --data`, e.g. `synthetic:generate`, `coco_keypoints:ann.json`) or an
image folder / MCAP log / video. Out: an INT8 .onnx (weights per channel int8, activations
uint8, QDQ format) with the same inputs, outputs and metadata, plus a comparison with FP32
on the held-out part of the frames (every 4th frame; the rest calibrates).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from unified_net.core.config import Config
from unified_net.core.outputs import staged
from unified_net.core.preprocess import Letterbox, prepare

HOLDOUT_EVERY = 4  # every 4th frame is held out for the accuracy check


class QuantizeError(ValueError):
    """Calibration data or a model that cannot be quantized; the message names the file."""


@dataclass
class CalibrationFrame:
    """One network input (1, 3, H, W) float32 with its letterbox and labels (a Sample or None)."""

    image_id: str
    batch: np.ndarray
    letterbox: Letterbox
    sample: object | None = None


def _iter_images(spec: str) -> Iterator[tuple[str, np.ndarray, object | None]]:
    """(image id, BGR image, Sample or None) from a data spec or an image folder/log/video."""
    path = Path(spec)
    if path.exists():
        from unified_net.io.image_sources import ImageSource

        for frame in ImageSource(path):
            if frame.image is not None:
                yield frame.image_id, frame.image, None
        return
    if ":" not in spec:
        raise FileNotFoundError(f"{spec}: calibration data not found (give an image folder, an MCAP log, a video or KIND:PATH)")
    from unified_net.core.config import SourceConfig
    from unified_net.data.sources import load_source

    for sample in load_source(SourceConfig.parse_spec(spec), progress=False):
        yield sample.image_id, sample.image, sample


def calibration_frames(spec: str, hw: tuple[int, int], limit: int = 64) -> list[CalibrationFrame]:
    """Up to `limit` frames letterboxed to `hw` = (H, W) and normalised like the runners."""
    frames = []
    for image_id, image, sample in _iter_images(spec):
        batch, lb = prepare(image, net_hw=hw)
        frames.append(CalibrationFrame(image_id, batch, lb, sample))
        if len(frames) >= limit:
            break
    if len(frames) < 2:
        raise QuantizeError(f"{spec}: {len(frames)} usable frames; calibration needs at least 2")
    return frames


def split_holdout(frames: list) -> tuple[list, list]:
    """(calibration, held-out): every HOLDOUT_EVERY-th frame is held out, spread over the set."""
    held = frames[HOLDOUT_EVERY - 1 :: HOLDOUT_EVERY] or frames[-1:]
    calib = [f for f in frames if all(f is not h for h in held)]
    return calib, held


def _reader(frames: list[CalibrationFrame], input_name: str):
    from onnxruntime.quantization import CalibrationDataReader

    class FrameReader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(frames)

        def get_next(self):
            f = next(self._it, None)
            return None if f is None else {input_name: f.batch}

    return FrameReader()


def quantize_int8(fp32_path: str | Path, out: str | Path, frames: list[CalibrationFrame], log=print) -> Path:
    """Static QDQ quantization calibrated (min/max) on `frames`, every conv padded to the fast
    INT8 kernel's shape and the bilinear resizes in uint8 (int8_graph); metadata copied, graph "int8"."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    from unified_net.export.onnx_export import METADATA_PREFIX, write_metadata

    fp32_path, out = Path(fp32_path), Path(out)
    model = onnx.load(str(fp32_path))
    input_name = model.graph.input[0].name
    props = {p.key: p.value for p in model.metadata_props}
    props[METADATA_PREFIX + "graph"] = json.dumps("int8")
    props[METADATA_PREFIX + "calibration_frames"] = json.dumps(len(frames))
    with staged(out) as final, tempfile.TemporaryDirectory() as tmp:
        # Shape inference + ORT's own graph clean-up first, as onnxruntime recommends.
        from onnxruntime.quantization.shape_inference import quant_pre_process

        pre = Path(tmp) / "pre.onnx"
        try:
            quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
        except Exception as err:  # the pre-processing is an optimisation, not a requirement
            log(f"quantization pre-processing skipped ({type(err).__name__}: {str(err)[:120]})")
            pre = fp32_path
        # Every conv in the shape of the fast INT8 kernel (int8_graph): exact, FP32 stays as exported.
        from unified_net.export.int8_graph import integer_resizes, pad_convs_for_int8

        padded = Path(tmp) / "padded.onnx"
        onnx.save(pad_convs_for_int8(onnx.load(str(pre)))[0], str(padded))
        quantized = Path(tmp) / "int8.onnx"
        quantize_static(
            str(padded), str(quantized), _reader(frames, input_name),
            quant_format=QuantFormat.QDQ, per_channel=True,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,  # U8S8: the VNNI kernels
            calibrate_method=CalibrationMethod.MinMax,
            # A BatchNormalization left standing (before a ReLU, not foldable) stays FP32.
            op_types_to_quantize=["Conv", "Add", "Concat", "Resize", "MaxPool", "Relu", "Pad"],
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
class Agreement:
    """INT8 against FP32 on the held-out frames. `agreement`: FP32's parsed results serve as
    the reference (detection F1, segmentation IoU per class, the share of FP32 keypoints INT8
    reproduces within the match distance). `labelled`: metric -> (FP32, INT8) from
    unified_net.evaluation on the held-out frames that carry labels (empty without labels)."""

    frames: int
    raw_relative_error: dict[str, float] = field(default_factory=dict)
    agreement: dict[str, float] = field(default_factory=dict)
    labelled: dict[str, tuple[float, float]] = field(default_factory=dict)

    def lines(self) -> list[str]:
        out = [f"INT8 vs FP32 on {self.frames} held-out frames"]
        out += [f"  raw max relative error {k}: {v:.4f}" for k, v in self.raw_relative_error.items()]
        out += [f"  agreement with FP32 results, {k}: {v:.4f}" for k, v in self.agreement.items()]
        for k, (a, b) in self.labelled.items():
            verdict = "PASS" if a - b <= MAX_DROP else "MISS"
            out.append(f"  {k} on labels: FP32 {a:.4f}, INT8 {b:.4f} (change {b - a:+.4f}, allowed drop {MAX_DROP}) {verdict}")
        if not self.labelled:
            out.append("  (no labelled held-out frames: accuracy on labels not measured)")
        return out


def _match_points(ref: list[tuple[float, float]], got: list[tuple[float, float]], radius: float) -> int:
    """Reference and candidate points, radius -> the number of one-to-one matches within it (closest pairs first)."""
    from unified_net.evaluation.detection import greedy_match

    if not ref or not got:
        return 0
    d = np.hypot(np.subtract.outer([p[0] for p in ref], [p[0] for p in got]), np.subtract.outer([p[1] for p in ref], [p[1] for p in got]))
    return int((greedy_match(d, radius) >= 0).sum())


def frame_agreement(ref_frames: list, got_frames: list, match_distance: float = 10.0) -> dict[str, float]:
    """Parsed Frames (reference, candidate) -> detection F1, per-class IoU, keypoint recall
    and robot-count agreement; a metric whose reference is empty on every frame is omitted."""
    tp = n_ref = n_got = 0
    kp_hit = kp_ref = robots_same = 0
    inter: dict[int, int] = {}
    union: dict[int, int] = {}
    for ref, got in zip(ref_frames, got_frames):
        for cls in {d.cls for d in ref.detections} | {d.cls for d in got.detections}:
            r = [(d.x, d.y) for d in ref.detections if d.cls == cls]
            g = [(d.x, d.y) for d in got.detections if d.cls == cls]
            tp += _match_points(r, g, match_distance)
            n_ref, n_got = n_ref + len(r), n_got + len(g)
        for k in range(6):
            r = [tuple(p.keypoints[k, :2]) for p in ref.robots if p.keypoints[k, 2] > 0]
            g = [tuple(p.keypoints[k, :2]) for p in got.robots if p.keypoints[k, 2] > 0]
            kp_hit += _match_points(r, g, match_distance)
            kp_ref += len(r)
        robots_same += len(ref.robots) == len(got.robots)
        if ref.segmentation is not None and got.segmentation is not None:
            for c in np.union1d(np.unique(ref.segmentation), np.unique(got.segmentation)):
                a, b = ref.segmentation == c, got.segmentation == c
                inter[int(c)] = inter.get(int(c), 0) + int((a & b).sum())
                union[int(c)] = union.get(int(c), 0) + int((a | b).sum())
    metrics: dict[str, float] = {}
    if n_ref or n_got:
        metrics["detection_f1"] = 2 * tp / max(1, n_ref + n_got)
    if kp_ref:
        metrics["keypoint_recall"] = kp_hit / kp_ref
    if ref_frames and any(f.robots for f in ref_frames):
        metrics["robot_count_agreement"] = robots_same / len(ref_frames)
    from unified_net.core.vocab import SEGMENTATION_CLASSES

    for c in sorted(union):
        if union[c]:
            metrics[f"iou_{SEGMENTATION_CLASSES[c]}"] = inter[c] / union[c]
    return metrics


def compare_int8(fp32_runner, int8_runner, frames: list[CalibrationFrame], cfg: Config, match_distance: float | None = None) -> Agreement:
    """Run both runners on `frames` (the held-out part), compare raw maps and parsed frames."""
    from unified_net.decode.parser import FrameParser
    from unified_net.export.onnx_export import relative_error

    parser = FrameParser(cfg.tasks)
    if match_distance is None:
        match_distance = float(cfg.tasks.get("ball_goal", {}).get("match_distance", 10.0))
    errors: dict[str, float] = {}
    ref_frames, got_frames = [], []
    for f in frames:
        a, b = fp32_runner(f.batch), int8_runner(f.batch)
        for k in a:
            errors[k] = max(errors.get(k, 0.0), relative_error(b[k], a[k]))
        ref_frames += parser.parse(a, [f.letterbox])
        got_frames += parser.parse(b, [f.letterbox])
    result = Agreement(len(frames), errors, frame_agreement(ref_frames, got_frames, match_distance))
    samples = [f.sample for f in frames if f.sample is not None]
    if samples:
        from unified_net.evaluation import EvaluationError
        from unified_net.evaluation.run import evaluate_samples, headline_numbers

        try:
            a, b = (headline_numbers(evaluate_samples(r, cfg.tasks, samples, min(frames[0].batch.shape[2:]), "calibration hold-out"), cfg.tasks) for r in (fp32_runner, int8_runner))
        except EvaluationError:  # held-out samples without labels of the model's tasks
            a, b = {}, {}
        result.labelled = {k: (a[k], b[k]) for k in a if k in b}
    return result
