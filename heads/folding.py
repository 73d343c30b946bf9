"""Inference rewrites of trained layers that keep their outputs (to float rounding) and give
ONNX Runtime a faster graph: BatchNorm folded into the convs beside it or turned into a 1x1
depthwise conv, stride-1 transposed convs as plain convs, and channel padding to the multiples
that the blocked CPU kernels want. In: eval-mode modules; out: new modules (inputs untouched).
Used by the export (unified_net.export.onnx_export) and by the heads' own CPU rewrites.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

CHANNEL_MULTIPLE = 16  # ONNX Runtime's blocked (AVX-512) conv kernels want multiples of 16


class RewriteError(ValueError):
    """A layer that the rewrite cannot express (e.g. a strided transposed conv)."""


def convt_as_conv(ct: nn.ConvTranspose2d) -> nn.Conv2d:
    """A stride-1 ConvTranspose2d as the equivalent Conv2d: kernel flipped in space,
    in/out channels swapped, padding k - 1 - p."""
    if ct.stride != (1, 1) or ct.dilation != (1, 1) or ct.groups != 1 or ct.output_padding != (0, 0):
        raise RewriteError(f"only stride-1, ungrouped transposed convs can become plain convs, got {ct}")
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
