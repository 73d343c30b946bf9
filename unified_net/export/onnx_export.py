"""ONNX export: a UnifiedNet -> an .onnx file with the model's config embedded.

In: a UnifiedNet in eval mode and its Config. Out: an ONNX graph with one input "image"
(B, 3, H, W) float32 normalised RGB (B, H, W dynamic; H, W multiples of 32) and one output
per network map, named as the model's dict keys ("robot_pose.s4", ...), plus metadata_props
(class/keypoint names, skeleton, normalisation, input size, resolved config JSON) so a
runner needs no other file.

`cpu_friendly(model)` returns an equivalent module that runs faster on CPUs: BatchNorm
folded into the convs next to it (a BN before a ReLU whose input also feeds other heads
becomes a 1x1 depthwise conv), the stride-1 transposed convs as plain convs, and the pose
feedback concat padded to a multiple of 16 channels.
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

from heads.layers import up2
from heads.pose import PoseHead
from unified_net.core.config import Config
from unified_net.core.outputs import staged
from unified_net.core.preprocess import MEAN_RGB, STD_RGB, fit_size
from unified_net.model.checkpoint import task_metadata
from unified_net.model.neck import PyramidDecoder
from unified_net.model.network import UnifiedNet, inference_model
from unified_net.runtime.onnx_runner import METADATA_PREFIX, OnnxRunner

INPUT_NAME = "image"
CHANNEL_MULTIPLE = 16  # ONNX Runtime's blocked (AVX-512) conv kernels want multiples of 16


class ExportError(ValueError):
    """The model cannot be exported (or the exported graph disagrees with torch)."""


# ---------------------------------------------------------------------------------------
# CPU-friendly rewrite (exact up to float rounding)


def convt_as_conv(ct: nn.ConvTranspose2d) -> nn.Conv2d:
    """A stride-1 ConvTranspose2d as the equivalent Conv2d: kernel flipped in space,
    in/out channels swapped, padding k - 1 - p."""
    if ct.stride != (1, 1) or ct.dilation != (1, 1) or ct.groups != 1 or ct.output_padding != (0, 0):
        raise ExportError(f"only stride-1, ungrouped transposed convs can become plain convs, got {ct}")
    k = ct.kernel_size
    conv = nn.Conv2d(ct.in_channels, ct.out_channels, k, 1, (k[0] - 1 - ct.padding[0], k[1] - 1 - ct.padding[1]), bias=ct.bias is not None)
    with torch.no_grad():
        conv.weight.copy_(ct.weight.flip(2, 3).transpose(0, 1))
        if ct.bias is not None:
            conv.bias.copy_(ct.bias)
    return conv


def bn_affine(bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Eval-mode BatchNorm as y = scale * x + shift, per channel."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    return scale, bn.bias - bn.running_mean * scale


def bn_as_depthwise(bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A BN that cannot be folded (it sits before a ReLU and its input feeds other heads) as a
    1x1 depthwise conv: the same affine, but ONNX Runtime keeps it in the blocked FP32 layout
    and quantizes it to INT8 with its neighbours instead of leaving a float island there."""
    scale, shift = bn_affine(bn)
    conv = nn.Conv2d(bn.num_features, bn.num_features, 1, groups=bn.num_features, bias=True)
    with torch.no_grad():
        conv.weight.copy_(scale.view(-1, 1, 1, 1))
        conv.bias.copy_(shift)
    return conv


def depthwise_head_bns(head: nn.Module) -> nn.Module:
    """Every BN -> ReLU -> conv block (heads.common.output_conv) of a head with its BN as a
    depthwise conv, in place."""
    for block in head.modules():
        if isinstance(block, nn.Sequential) and len(block) == 3 and isinstance(block[0], nn.BatchNorm2d) and isinstance(block[1], nn.ReLU):
            block[0] = bn_as_depthwise(block[0])
    return head


def scale_output(conv: nn.Conv2d, scale: torch.Tensor, shift: torch.Tensor) -> nn.Conv2d:
    """conv followed by a per-output-channel affine, as one conv (gains a bias if needed)."""
    out = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, conv.dilation, conv.groups, bias=True)
    with torch.no_grad():
        out.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        bias = conv.bias if conv.bias is not None else torch.zeros_like(scale)
        out.bias.copy_(bias * scale + shift)
    return out


def fold_into_pair(bn: nn.BatchNorm2d, upsampled: nn.Conv2d, lateral: nn.Conv2d) -> tuple[nn.Conv2d, nn.Conv2d]:
    """BN over cat([up2(upsampled(x)), lateral(y)]) folded into both convs: bilinear
    interpolation weights sum to 1, so a per-channel affine commutes with up2."""
    scale, shift = bn_affine(bn)
    n = upsampled.out_channels
    return scale_output(upsampled, scale[:n], shift[:n]), scale_output(lateral, scale[n:], shift[n:])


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


def padded_bn(bn: nn.BatchNorm2d, channels: int) -> nn.BatchNorm2d:
    """The same eval-mode BN with zero-output channels appended up to `channels`."""
    scale, shift = bn_affine(bn)
    pad = channels - bn.num_features
    out = nn.BatchNorm2d(channels, eps=0.0).eval()
    with torch.no_grad():
        out.weight.copy_(F.pad(scale, (0, pad)))
        out.bias.copy_(F.pad(shift, (0, pad)))
        out.running_mean.zero_()
        out.running_var.fill_(1.0)
    return out


def padded_input(conv: nn.Conv2d, channels: int) -> nn.Conv2d:
    """The same conv with zero-weight input channels appended up to `channels`."""
    out = nn.Conv2d(channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=conv.bias is not None)
    with torch.no_grad():
        out.weight.zero_()
        out.weight[:, : conv.in_channels] = conv.weight
        if conv.bias is not None:
            out.bias.copy_(conv.bias)
    return out


def padded_output(conv: nn.Conv2d, channels: int) -> nn.Conv2d:
    """The same conv with zero-weight, zero-bias output channels appended up to `channels`."""
    out = nn.Conv2d(conv.in_channels, channels, conv.kernel_size, conv.stride, conv.padding, bias=True)
    with torch.no_grad():
        out.weight.zero_()
        out.bias.zero_()
        out.weight[: conv.out_channels] = conv.weight
        if conv.bias is not None:
            out.bias[: conv.out_channels] = conv.bias
    return out


class CpuPoseHead(nn.Module):
    """PoseHead with the fed-back concat padded to a multiple of 16 channels: the s4 conv
    computes zero extra channels (zero weights) that the concat takes along and the s4
    output drops; the stride-1 step as a plain conv; the s2 head's BN folded into the two
    convs feeding it; BNs before ReLUs as depthwise convs. Outputs: the same s4 (and s2)."""

    # The keypoint activation has no weights: the same methods, on the attributes copied below.
    activate_s4 = PoseHead.activate_s4
    activate_s2 = PoseHead.activate_s2

    def __init__(self, head: PoseHead):
        super().__init__()
        self.multi_scale = head.multi_scale
        self.sigmoid, self.num_limb_channels, self.num_keypoints = head.sigmoid, head.num_limb_channels, head.num_keypoints
        bn4, _, conv4 = head.s4
        self.c4 = conv4.out_channels
        if not head.multi_scale:
            self.s4 = depthwise_head_bns(copy.deepcopy(head.s4))
            return
        bn, conv_t = head.s2_step[0], head.s2_step[-1]
        total = -(-bn.num_features // CHANNEL_MULTIPLE) * CHANNEL_MULTIPLE
        self.s4 = nn.Sequential(bn_as_depthwise(bn4), nn.ReLU(inplace=True), padded_output(conv4, self.c4 + total - bn.num_features))
        self.s2_bn = bn_as_depthwise(padded_bn(bn, total))
        step = padded_input(convt_as_conv(conv_t), total)
        self.s2_step, self.lat_stem = fold_into_pair(head.s2[0], step, head.lat_stem)
        self.s2_conv = copy.deepcopy(head.s2[-1])

    def forward(self, f4: torch.Tensor, feats: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        o4 = self.activate_s4(self.s4(f4))
        if not self.multi_scale:
            return {"s4": o4}
        x = up2(self.s2_step(F.relu(self.s2_bn(torch.cat([f4, o4], 1)))))
        return {"s4": o4[:, : self.c4], "s2": self.activate_s2(self.s2_conv(F.relu(torch.cat([x, self.lat_stem(feats["stem"])], 1))))}


def cpu_friendly(model: UnifiedNet) -> UnifiedNet:
    """An eval-mode copy of `model` with the same outputs (to float rounding) and a graph
    that ONNX Runtime runs faster; heads without a CPU rewrite are copied as they are."""
    fast = copy.deepcopy(model).eval()
    with torch.no_grad():
        fast.backbone = fold_backbone(model.backbone)
        fast.decoder = CpuDecoder(model.decoder)
        for name, head in model.heads.items():
            fast.heads[name] = CpuPoseHead(head) if isinstance(head, PoseHead) else depthwise_head_bns(copy.deepcopy(head))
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
        graph_model = cpu_friendly(model)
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
