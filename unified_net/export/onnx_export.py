"""ONNX export: a UnifiedNet -> an .onnx file with the model's config embedded.

In: a UnifiedNet in eval mode and its Config. Out: an ONNX graph with one input "image"
(B, 3, H, W) float32 normalised RGB (B, H, W dynamic; H, W multiples of 32) and one output
per network map, named as the model's dict keys ("robot_pose.s4", ...), plus metadata_props
(class/keypoint names, skeleton, normalisation, input size, resolved config JSON) so a
runner needs no other file.

`cpu_friendly(model, cfg)` returns an equivalent module that runs faster on CPUs: BatchNorm
folded into the convs next to it (a BN before a ReLU whose input also feeds other heads
becomes a 1x1 depthwise conv), the stride-1 transposed convs as plain convs, and each head as
its task's `export_head` hook rewrites it (the pose head pads its feedback concat to a multiple
of 16 channels); the layer rewrites themselves are in heads.folding.
"""

from __future__ import annotations

import copy
import json
import logging
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.export import Dim
from torch.nn.utils.fusion import fuse_conv_bn_eval

from heads.folding import RewriteError, convt_as_conv, fold_into_pair
from heads.layers import up2
from unified_net.core.config import Config
from unified_net.core.outputs import staged
from unified_net.core.preprocess import MEAN_RGB, STD_RGB, fit_size
from unified_net.model.checkpoint import task_metadata
from unified_net.model.neck import PyramidDecoder
from unified_net.model.network import UnifiedNet, build_tasks, inference_model
from unified_net.runtime.onnx_runner import METADATA_PREFIX, OnnxRunner

INPUT_NAME = "image"


class ExportError(ValueError):
    """The model cannot be exported (or the exported graph disagrees with torch); a layer
    rewrite that cannot apply (heads.folding.RewriteError) is one."""


# ---------------------------------------------------------------------------------------
# CPU-friendly rewrite (exact up to float rounding)


def fold_backbone(backbone: nn.Module) -> nn.Module:
    """Every conv -> BN pair of the ResNet fused into one conv; the BNs become Identity."""
    backbone = copy.deepcopy(backbone)
    pairs = [(backbone, "conv1", "bn1")]
    for layer in (backbone.layer1, backbone.layer2, backbone.layer3, backbone.layer4):
        for block in layer:
            pairs += [(block, f"conv{i}", f"bn{i}") for i in (1, 2, 3) if hasattr(block, f"conv{i}")]
            if block.downsample is not None:
                pairs.append((block.downsample, "0", "1"))
    for parent, conv_name, bn_name in pairs:
        setattr(parent, conv_name, fuse_conv_bn_eval(getattr(parent, conv_name), getattr(parent, bn_name)))
        setattr(parent, bn_name, nn.Identity())
    return backbone


class CpuDecoder(nn.Module):
    """PyramidDecoder with plain convs and the pre-activation BNs of steps 3 and 2 folded
    into the convs that produce their input. Output: the same (B, 2 * planes, H/4, W/4)."""

    def __init__(self, dec: PyramidDecoder):
        super().__init__()
        self.out_channels = dec.out_channels
        conv4 = convt_as_conv(dec.step4[-1])
        conv3 = convt_as_conv(dec.step3[-1])
        self.conv4, self.lat3 = fold_into_pair(dec.step3[0], conv4, dec.lat3)
        self.conv3, self.lat2 = fold_into_pair(dec.step2[0], conv3, dec.lat2)
        # f4 feeds several heads, each with its own BN: nothing to fold it into.
        self.conv2 = convt_as_conv(dec.step2[-1])
        self.lat1 = copy.deepcopy(dec.lat1)

    def forward(self, feats: dict[str, torch.Tensor]) -> torch.Tensor:
        x = torch.cat([up2(self.conv4(feats["layer4"])), self.lat3(feats["layer3"])], 1)
        x = torch.cat([up2(self.conv3(F.relu(x))), self.lat2(feats["layer2"])], 1)
        return torch.cat([up2(self.conv2(F.relu(x))), self.lat1(feats["layer1"])], 1)


def cpu_friendly(model: UnifiedNet, cfg: Config) -> UnifiedNet:
    """An eval-mode copy of `model` with the same outputs (to float rounding) and a graph
    that ONNX Runtime runs faster: the backbone and decoder rewritten here, each head by its
    task's `export_head` hook (default: its BN -> ReLU -> conv blocks with depthwise BNs)."""
    fast = copy.deepcopy(model).eval()
    tasks = build_tasks(cfg)
    with torch.no_grad():
        fast.backbone = fold_backbone(model.backbone)
        fast.decoder = CpuDecoder(model.decoder)
        for name, head in model.heads.items():
            fast.heads[name] = tasks[name].export_head(head)
    return fast.eval()


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|: error relative to the map's own scale (elementwise ratios
    explode where a map crosses zero)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


def compare_outputs(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> dict[str, float]:
    """Per output name: relative error of `got` against `want` (same names, same shapes)."""
    if set(got) != set(want):
        raise ExportError(f"output names differ: {sorted(got)} vs {sorted(want)}")
    for k in want:
        if np.shape(got[k]) != np.shape(want[k]):
            raise ExportError(f"output {k!r}: shape {np.shape(got[k])} vs {np.shape(want[k])}")
    return {k: relative_error(got[k], want[k]) for k in want}


@torch.no_grad()
def torch_outputs(model: nn.Module, x: np.ndarray | torch.Tensor) -> dict[str, np.ndarray]:
    x = torch.as_tensor(np.asarray(x, np.float32))
    return {k: v.numpy() for k, v in model.eval()(x).items()}


def check_cpu_friendly(model: UnifiedNet, fast: UnifiedNet, hw: tuple[int, int], tolerance: float = 1e-5, seed: int = 0) -> dict[str, float]:
    """Run both models on one random input; raise ExportError beyond `tolerance`."""
    x = np.random.default_rng(seed).standard_normal((1, 3, *hw)).astype(np.float32)
    errors = compare_outputs(torch_outputs(fast, x), torch_outputs(model, x))
    bad = {k: e for k, e in errors.items() if e > tolerance}
    if bad:
        raise ExportError(f"CPU-friendly graph differs from the model: {bad} (tolerance {tolerance})")
    return errors


# ---------------------------------------------------------------------------------------
# ONNX export and metadata


def onnx_metadata(cfg: Config, graph: str, hw: tuple[int, int]) -> dict[str, str]:
    """metadata_props of an exported model, all JSON strings under the "unified_net." prefix."""
    tasks = task_metadata(cfg)
    props = {
        "format": "unified-net/1",
        "graph": graph,  # "published", "cpu-friendly" or "int8"
        "config": cfg.model_dump(mode="json"),
        "tasks": tasks,
        "class_names": {t: m["classes"] for t, m in tasks.items() if "classes" in m},
        "keypoint_names": next((m["keypoints"] for m in tasks.values() if "keypoints" in m), []),
        "skeleton": next((m["skeleton"] for m in tasks.values() if "skeleton" in m), []),
        "input": {
            "name": INPUT_NAME,
            "layout": "NCHW",
            "color": "RGB",
            "scale": 1.0 / 255.0,
            "mean": MEAN_RGB.tolist(),
            "std": STD_RGB.tolist(),
            "height": hw[0],
            "width": hw[1],
            "multiple": 32,
        },
    }
    return {METADATA_PREFIX + k: json.dumps(v) for k, v in props.items()}


def read_metadata(model_proto) -> dict[str, object]:
    """metadata_props of an ONNX ModelProto (or a path) -> {key without prefix: value}."""
    import onnx

    if isinstance(model_proto, (str, Path)):
        model_proto = onnx.load(str(model_proto), load_external_data=False)
    return {p.key[len(METADATA_PREFIX):]: json.loads(p.value) for p in model_proto.metadata_props if p.key.startswith(METADATA_PREFIX)}


def write_metadata(path: str | Path, props: dict[str, str], dest: str | Path | None = None) -> None:
    """Set metadata properties of the ONNX file `path` and save it, weights included, as one
    self-contained file to `dest` (default: in place)."""
    import onnx

    model = onnx.load(str(path))
    keep = [p for p in model.metadata_props if p.key not in props]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)
    for k, v in props.items():
        model.metadata_props.add(key=k, value=v)
    onnx.save(model, str(dest or path))


def _export_graph(model: nn.Module, out: Path, hw: tuple[int, int], names: list[str], log) -> str:
    """torch.onnx.export with dynamic batch/H/W; returns which exporter produced the file."""
    x = torch.zeros(1, 3, *hw)
    # The exporter logs a warning per torchvision op it cannot register; none are used here.
    logging.getLogger("torch.onnx._internal.exporter._registration").setLevel(logging.ERROR)
    try:
        # Skip connections need H, W divisible by 32: derived dims express that.
        h, w = Dim("h32", min=1, max=256), Dim("w32", min=1, max=256)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                model, (x,), str(out), dynamo=True, input_names=[INPUT_NAME], output_names=names,
                dynamic_shapes={"x": {0: Dim("batch", min=1, max=1024), 2: 32 * h, 3: 32 * w}}, optimize=True, verbose=False,
            )
        return "dynamo"
    except Exception as err:  # the dynamo exporter's failures come from many layers; fall back
        log(f"dynamo export failed ({type(err).__name__}: {str(err)[:200]}); using the TorchScript exporter")
    axes = {INPUT_NAME: {0: "batch", 2: "height", 3: "width"}}
    axes.update({n: {0: "batch", 2: f"{n}_h", 3: f"{n}_w"} for n in names})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (x,), str(out), dynamo=False, input_names=[INPUT_NAME], output_names=names, dynamic_axes=axes, opset_version=17)
    return "torchscript"


def export_onnx(
    model: UnifiedNet,
    cfg: Config,
    out: str | Path,
    hw: tuple[int, int] | None = None,
    fast: bool = True,
    check: bool = True,
    log=print,
) -> Path:
    """Export `model` (the CPU-friendly rewrite when `fast`, without the maps that the
    config's decoding does not read: see `inference_model`) to `out`; `hw` is the example and
    recorded input size (default: the config's test size for 4:3 images). With `check`, ONNX
    Runtime outputs are compared with torch at batch 1 and 2 (ExportError beyond 1e-4)."""
    out = Path(out)
    hw = hw or default_input_size(cfg)
    if hw[0] % 32 or hw[1] % 32 or min(hw) <= 0:
        raise ExportError(f"input size {hw[1]}x{hw[0]}: height and width must be positive multiples of 32")
    model = model.eval()
    graph_model = model
    if fast:  # without the outputs that the decoding does not read
        model = inference_model(model, cfg)
        try:
            graph_model = cpu_friendly(model, cfg)
        except RewriteError as err:
            raise ExportError(f"the CPU-friendly rewrite does not apply: {err}") from None
        check_cpu_friendly(model, graph_model, hw)
    with torch.no_grad():
        names = list(graph_model(torch.zeros(1, 3, *hw)).keys())
    # The exporter writes its weights beside the graph (NAME.onnx.data): export into a scratch
    # folder, save one self-contained file to a temporary beside `out`, check that one, and only
    # then rename it over `out` (a kill or a failed check leaves the previous model as it was).
    with staged(out) as tmp, tempfile.TemporaryDirectory(prefix="unified-net-export-") as scratch:
        graph = Path(scratch) / out.name
        exporter = _export_graph(graph_model, graph, hw, names, log)
        write_metadata(graph, onnx_metadata(cfg, "cpu-friendly" if fast else "published", hw) | {METADATA_PREFIX + "exporter": json.dumps(exporter)}, dest=tmp)
        if check:
            runner = OnnxRunner(tmp, threads=1)
            rng = np.random.default_rng(1)
            for batch in (1, 2):
                x = rng.standard_normal((batch, 3, *hw)).astype(np.float32)
                errors = compare_outputs(runner(x), torch_outputs(model, x))
                bad = {k: e for k, e in errors.items() if e > 1e-4}
                if bad:
                    raise ExportError(f"{out}: ONNX Runtime outputs differ from torch at batch {batch}: {bad}")
    return out


def default_input_size(cfg: Config) -> tuple[int, int]:
    """The test-time size of a 640x480 camera image under this config (paper: 512x384)."""
    return fit_size(480, 640, cfg.model.input.test_short_side)
