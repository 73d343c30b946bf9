"""The decoder's building blocks, shared by the pyramid decoder (unified_net.model.neck) and the
pose head's stride-2 step (heads.pose).

In: channel counts (up2: a (B, C, h, w) tensor). Out: a 1x1 lateral conv without bias; a step
[BN -> ReLU] -> 3x3 stride-1 ConvTranspose (a 3x3 conv that keeps the size, kept as
ConvTranspose so the parameter layout matches the published model); bilinear x2 upsampling
(align_corners=True, as published, -> (B, C, 2h, 2w)); and the paper's weight init, in place.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def up2(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=True)


def lateral(in_ch: int, planes: int) -> nn.Conv2d:
    return nn.Conv2d(in_ch, planes, 1, bias=False)


def step(in_ch: int, planes: int, pre_activation: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = [nn.BatchNorm2d(in_ch), nn.ReLU(inplace=True)] if pre_activation else []
    layers.append(nn.ConvTranspose2d(in_ch, planes, 3, 1, 1))
    return nn.Sequential(*layers)


def init_decoder_weights(module: nn.Module) -> None:
    """The paper's init: conv weights N(0, 0.001), biases 0, BN gamma 1 / beta 0."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.normal_(m.weight, std=0.001)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
