"""The paper's pyramid decoder: backbone features -> stride-4 features.

Input: backbone feature dict (stem, layer1..layer4). Output: (B, 2 * planes, H/4, W/4).
Each step: [BN -> ReLU] -> 3x3 stride-1 ConvTranspose (a 3x3 conv that keeps the size, kept
as ConvTranspose so the parameter layout matches the published model) -> bilinear x2
(align_corners=True, as published) -> concat with a 1x1 lateral of the next finer level.
The blocks (and the paper's init) are in heads.layers, shared with the pose head.
"""

from __future__ import annotations

import torch
from torch import nn

from heads.layers import init_decoder_weights, lateral, step, up2
from heads.meta import OUTPUT_STRIDE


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
