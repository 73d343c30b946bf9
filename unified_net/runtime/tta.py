"""Test-time augmentation (TTA) for recorded logs: the network on the image, its mirror and other
scales, the maps brought back onto the plain input's grid and averaged, then the same parser.

`TtaRunner` wraps a runner ((B, 3, H, W) float32 normalised network input -> {"task.map":
(B, C, H/s, W/s)}) and is a runner itself, so `infer`, `eval` and `bench` use it unchanged.
How each map follows a mirror (which channels swap, which change sign) and a scale (which
channels are lengths) comes from the tasks' `HeadMeta` (heads.meta.MapSpec); this module knows
no task.

Geometry (grid convention of heads/common.py: cell j of a stride-s map is centred on input
x = (j + 0.5) s). The mirror is that of the whole padded canvas about its centre x = W / 2: cell
j of the mirror's map sits where cell w - 1 - j of the plain map does, so reversing the x axis
aligns the maps exactly (W is a multiple of 32, so of every stride). Letterbox padding (right
of the image, when the image is narrower than the canvas) is on the left in the mirror pass;
the maps are still exactly aligned, the network just sees the padding on the other side. A
scale pass resizes the canvas by exactly `scale` (bilinear, antialiased when shrinking) and pads
it with the padding value up to multiples of 32, so input pixel x is x * scale there; its maps
are sampled bilinearly back at the plain grid's cell centres.

Averaging: the arithmetic mean over the passes of the maps as the network publishes them:
heatmaps (sigmoid probabilities, or linear maps of MSE-trained heads), limb maps and PAFs, box
sizes (divided by the pass's scale first), and segmentation logits (a mean of logits: the
softmax of it is the normalised geometric mean of the passes' class probabilities).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from heads.meta import HeadMeta, MapSpec
from unified_net.core.preprocess import MEAN_RGB, STD_RGB

Runner = Callable[[np.ndarray], dict[str, np.ndarray]]
TTA_MODES = ("none", "flip")
INPUT_MULTIPLE = 32  # network inputs are multiples of this (the backbone's stride)
MAX_SCALE = 3.0  # a larger pass costs scale^2 times the plain one: a typo, not a choice
PAD_VALUE = (-MEAN_RGB / STD_RGB).astype(np.float32)  # a zero (black) padding pixel, normalised, per RGB channel


@dataclass(frozen=True)
class TtaOptions:
    """What test-time augmentation runs: `flip` adds the mirror of every pass, `scales` extra
    input scales (factors of the plain input size, 1.0 excluded; the plain pass always runs)."""

    flip: bool = False
    scales: tuple[float, ...] = ()

    @property
    def enabled(self) -> bool:
        return self.flip or bool(self.scales)

    @property
    def passes(self) -> int:
        """Network calls per frame."""
        return (1 + len(self.scales)) * (2 if self.flip else 1)

    @property
    def work(self) -> float:
        """Network work per frame in plain passes (a pass at scale s costs about s^2)."""
        return (1 + sum(s * s for s in self.scales)) * (2 if self.flip else 1)

    def describe(self) -> str:
        parts = (["flip"] if self.flip else []) + ([f"scales 1,{','.join(f'{s:g}' for s in self.scales)}"] if self.scales else [])
        return " + ".join(parts) or "none"


def parse_tta(mode: str, scales: str | Sequence[float] | None = None) -> TtaOptions:
    """--tta MODE (none, flip) and --tta-scales "0.8,1.2" -> TtaOptions; a bad value is a
    one-line ValueError naming the flag."""
    if mode not in TTA_MODES:
        raise ValueError(f"--tta {mode!r}: expected one of {', '.join(TTA_MODES)}")
    values: list[float] = []
    if isinstance(scales, str):
        for item in scales.split(","):
            try:
                values.append(float(item))
            except ValueError:
                raise ValueError(f"--tta-scales {scales!r}: expected comma-separated numbers, e.g. 0.8,1.2") from None
    elif scales is not None:
        values = [float(v) for v in scales]
    for v in values:
        if not (np.isfinite(v) and 0 < v <= MAX_SCALE):
            raise ValueError(f"--tta-scales: {v:g} is not a scale in (0, {MAX_SCALE:g}]")
    extra = tuple(dict.fromkeys(v for v in values if v != 1.0))  # 1.0 is the plain pass; repeats once
    return TtaOptions(flip=mode == "flip", scales=extra)


def unmirror(maps: np.ndarray, spec: MapSpec) -> np.ndarray:
    """(B, C, h, w) maps of the mirrored input -> the same for the plain input (a new array):
    x axis reversed, channels taken from spec.mirror_source, times spec.mirror_sign."""
    out = maps[:, :, :, ::-1]
    if spec.mirror_source:
        out = out[:, list(spec.mirror_source)]
    if spec.mirror_sign and any(v != 1.0 for v in spec.mirror_sign):
        out = out * np.asarray(spec.mirror_sign, maps.dtype)[None, :, None, None]
    return np.ascontiguousarray(out)


def scaled_input(batch: np.ndarray, scale: float) -> np.ndarray:
    """(B, 3, H, W) normalised input -> the canvas resized by exactly `scale` (input pixel x is
    x * scale), padded right and bottom with the padding value to multiples of 32."""
    x = torch.from_numpy(np.ascontiguousarray(batch, np.float32))
    # scale_factor without recompute: the sampling positions use `scale` itself, not the
    # rounded output size, so the geometry is exact on both axes.
    resized = F.interpolate(x, scale_factor=scale, mode="bilinear", align_corners=False, antialias=scale < 1, recompute_scale_factor=False)
    h, w = resized.shape[2:]
    ph, pw = -(-h // INPUT_MULTIPLE) * INPUT_MULTIPLE, -(-w // INPUT_MULTIPLE) * INPUT_MULTIPLE
    out = np.empty((x.shape[0], 3, ph, pw), np.float32)
    out[:] = PAD_VALUE[None, :, None, None]
    out[:, :, :h, :w] = resized.numpy()
    return out


class TtaRunner:
    """A runner that averages the plain runner's maps over the TTA passes (module docstring).

    runner: the plain runner; metas: the HeadMeta of each task whose maps it outputs (maps of
    other outputs are the plain pass's, unaveraged); options: the passes. Calling it: (B, 3, H,
    W) float32 normalised input -> the plain runner's output dict, every described map averaged.
    `threads` is the plain runner's (the pipeline schedules by it)."""

    def __init__(self, runner: Runner, metas: Sequence[HeadMeta], options: TtaOptions):
        self.runner, self.options = runner, options
        self.specs = {f"{meta.task}.{spec.name}": spec for meta in metas for spec in meta.maps}
        self.threads = getattr(runner, "threads", None)

    @classmethod
    def from_tasks(cls, runner: Runner, task_options: dict[str, dict], options: TtaOptions) -> TtaRunner:
        """The wrapper for a checkpoint config's `tasks` (task name -> options)."""
        from unified_net.decode.parser import FrameParser

        return cls(runner, FrameParser(task_options).metas, options)

    def __call__(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        plain = self.runner(batch)
        net_h, net_w = batch.shape[2:]
        sums = {k: v.astype(np.float32, copy=True) for k, v in plain.items() if k in self.specs}
        counts = dict.fromkeys(sums, 1)

        def add(outputs: dict[str, np.ndarray], scale: float, input_hw: tuple[int, int], mirrored: bool) -> None:
            for key in sums:
                if key not in outputs:
                    continue
                spec, m = self.specs[key], outputs[key]
                if mirrored:
                    m = unmirror(m, spec)
                if scale != 1.0:
                    m = resample(m, scale, input_hw, spec.stride, (net_h // spec.stride, net_w // spec.stride))
                    if spec.length_channels:
                        m[:, list(spec.length_channels)] /= scale
                sums[key] += m
                counts[key] += 1

        if self.options.flip:
            add(self.runner(np.ascontiguousarray(batch[:, :, :, ::-1])), 1.0, (net_h, net_w), True)
        for scale in self.options.scales:
            x = scaled_input(batch, scale)
            hw = x.shape[2:]
            add(self.runner(x), scale, hw, False)
            if self.options.flip:
                add(self.runner(np.ascontiguousarray(x[:, :, :, ::-1])), scale, hw, True)
        out = dict(plain)
        out.update({k: s / counts[k] for k, s in sums.items()})
        return out


def resample(maps: np.ndarray, scale: float, input_hw: tuple[int, int], stride: int, plain_hw: tuple[int, int]) -> np.ndarray:
    """(B, C, h', w') maps of a pass at `scale` whose (padded) input was input_hw = (H', W')
    pixels -> (B, C, *plain_hw) on the plain input's grid of cells at `stride`: bilinear samples
    at the plain cells' centres ((j + 0.5) stride, which is (j + 0.5) stride scale in the pass).
    Exact up to interpolation: a map that is linear in x and y comes back unchanged."""
    hp, wp = input_hw
    ys = (torch.arange(plain_hw[0], dtype=torch.float32) + 0.5) * stride * scale / hp * 2 - 1
    xs = (torch.arange(plain_hw[1], dtype=torch.float32) + 0.5) * stride * scale / wp * 2 - 1
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), -1)  # (h, w, 2) of (x, y)
    grid = grid[None].expand(maps.shape[0], -1, -1, -1)
    # border: a plain cell centre past the pass's last cell centre reads that edge cell
    out = F.grid_sample(torch.from_numpy(np.ascontiguousarray(maps, np.float32)), grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out.numpy()
