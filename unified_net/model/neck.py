"""The paper's pyramid decoder: backbone features -> stride-4 features.

Input: backbone feature dict (stem, layer1..layer4). Output: (B, 2 * planes, H/4, W/4).
Each step: [BN -> ReLU] -> 3x3 stride-1 ConvTranspose (a 3x3 conv that keeps the size, kept
as ConvTranspose so the parameter layout matches the published model) -> bilinear x2
(align_corners=True, as published) -> concat with a 1x1 lateral of the next finer level.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from heads.meta import OUTPUT_STRIDE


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


class PyramidDecoder(nn.Module):
    out_stride = OUTPUT_STRIDE

    def __init__(self, channels: dict[str, int], planes: int = 128):
        super().__init__()
        self.planes = planes
        self.out_channels = 2 * planes
        self.lat3 = lateral(channels["layer3"], planes)
        self.lat2 = lateral(channels["layer2"], planes)
        self.lat1 = lateral(channels["layer1"], planes)
        self.step4 = step(channels["layer4"], planes, pre_activation=False)
        self.step3 = step(2 * planes, planes)
        self.step2 = step(2 * planes, planes)
        init_decoder_weights(self)

    def forward(self, feats: dict[str, torch.Tensor]) -> torch.Tensor:
        x = torch.cat([up2(self.step4(feats["layer4"])), self.lat3(feats["layer3"])], 1)
        x = torch.cat([up2(self.step3(x)), self.lat2(feats["layer2"])], 1)
        return torch.cat([up2(self.step2(x)), self.lat1(feats["layer1"])], 1)
