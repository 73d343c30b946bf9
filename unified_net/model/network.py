"""The unified network: ResNet backbone -> pyramid decoder -> one head per task.

Input: (B, 3, H, W) normalised RGB, H and W multiples of 32.
Output: dict "<task>.<map>" -> raw float maps (see each head), the same in training,
evaluation and the ONNX graph; no decoding in the module.
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from tasks.base import Task
from unified_net.core import registry
from unified_net.core.config import Config, require_path
from unified_net.model.backbone import ResNet, load_pretrained
from unified_net.model.neck import PyramidDecoder


def build_tasks(cfg: Config) -> dict[str, Task]:
    return {name: registry.build_task(name, opts) for name, opts in cfg.tasks.items()}


class UnifiedNet(nn.Module):
    def __init__(self, cfg: Config, tasks: dict[str, Task] | None = None):
        super().__init__()
        tasks = tasks or build_tasks(cfg)
        self.backbone = ResNet(cfg.model.backbone)
        self.decoder = PyramidDecoder(self.backbone.channels, cfg.model.planes)
        self.heads = nn.ModuleDict(
            {name: t.build_head(self.decoder.out_channels, self.backbone.channels, cfg.model.planes) for name, t in tasks.items()}
        )

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        feats = self.backbone(x)
        f4 = self.decoder(feats)
        out: dict[str, torch.Tensor] = {}
        for name, head in self.heads.items():
            for key, value in head(f4, feats).items():
                out[f"{name}.{key}"] = value
        return out


def build_model(cfg: Config, tasks: dict[str, Task] | None = None, log=print) -> UnifiedNet:
    """Model from a config; loads `model.pretrained` into the backbone when set."""
    model = UnifiedNet(cfg, tasks)
    if cfg.model.pretrained:
        report = load_pretrained(model.backbone, require_path(cfg.model, "pretrained", "backbone weights"))
        log(f"loaded backbone weights from {cfg.model.pretrained}: {len(report['missing'])} missing, {len(report['unexpected'])} unexpected keys")
        for key in report["missing"][:10]:
            log(f"  missing: {key}")
        for key in report["unexpected"][:10]:
            log(f"  unexpected: {key}")
    return model


def inference_model(model: UnifiedNet, cfg: Config) -> UnifiedNet:
    """The model as exported inference runs it: `model` itself, or an eval-mode copy whose heads
    are replaced where a task's `inference_head` hook says its decoding reads less than the head
    computes (e.g. the pose head without its stride-2 branch when fuse_s2 is off: the same
    weights, 21 % of the unified model's multiply-adds at 512x384)."""
    lean_heads = {name: head for name, task in build_tasks(cfg).items() if (head := task.inference_head(model.heads[name])) is not None}
    if not lean_heads:
        return model
    lean = copy.deepcopy(model).eval()
    for name, head in lean_heads.items():
        lean.heads[name] = head.eval()
    return lean


def split_outputs(outputs: dict[str, torch.Tensor], task: str) -> dict[str, torch.Tensor]:
    """The maps of one task with the "<task>." prefix removed."""
    prefix = task + "."
    return {k[len(prefix):]: v for k, v in outputs.items() if k.startswith(prefix)}


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def count_gmacs(model: nn.Module, hw: tuple[int, int]) -> float:
    """Multiply-accumulates of one (1, 3, H, W) forward in G (FLOP counter / 2)."""
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(torch.zeros(1, 3, *hw))
    return counter.get_total_flops() / 2e9
