"""Multi-robot pose head and codec: the paper's PoseNet head (limb + keypoint heatmaps).

Module: stride-4 features f4 (B, C_in, H/4, W/4) and the backbone stem (B, 64, H/2, W/2) ->
{"s4": (B, L + K + 1, H/4, W/4)  L limb maps (5 heatmaps, or 10 PAF channels), K keypoint
maps, 1 background; "s2": (B, K + 1, H/2, W/2) when multi-scale}. The s4 output is fed back
into the features (concat) before the stride-2 step, exactly as published. Keypoint maps are
linear (MSE training, the paper) or sigmoid probabilities (focal-loss training); limb and
background maps are always linear.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from heads.common import FOCAL_PRIOR_BIAS, cell_centres, gaussian_peaks, limb_channels, output_conv, pixel_to_cell, pool_mask
from heads.folding import CHANNEL_MULTIPLE, bn_as_depthwise, convt_as_conv, depthwise_head_bns, fold_into_pair, padded_bn, padded_input, padded_output
from heads.layers import init_decoder_weights, lateral, step, up2
from heads.meta import OUTPUT_STRIDE, HeadMeta
from heads.pose_grouping import group_robots
from unified_net.core.preprocess import Letterbox
from unified_net.core.results import RobotPose


def sigmoid_channels(x: torch.Tensor, start: int, stop: int) -> torch.Tensor:
    """(B, C, h, w) -> the same with sigmoid applied to channels [start, stop)."""
    return torch.cat([x[:, :start], torch.sigmoid(x[:, start:stop]), x[:, stop:]], 1)


class PoseHead(nn.Module):
    def __init__(self, in_channels: int, stem_channels: int, num_keypoints: int, num_limbs: int, limb_encoding: str, multi_scale: bool, s2_planes: int, sigmoid: bool = False):
        super().__init__()
        self.num_limb_channels, self.num_keypoints = limb_channels(limb_encoding, num_limbs), num_keypoints
        c4 = self.num_limb_channels + num_keypoints + 1
        self.s4 = output_conv(in_channels, c4)
        self.multi_scale = multi_scale
        self.sigmoid = sigmoid
        if multi_scale:
            self.s2_step = step(in_channels + c4, s2_planes)
            self.lat_stem = lateral(stem_channels, s2_planes)
            self.s2 = output_conv(2 * s2_planes, num_keypoints + 1)
        init_decoder_weights(self)
        if sigmoid:
            with torch.no_grad():
                self.s4[-1].bias[self.num_limb_channels : self.num_limb_channels + num_keypoints] = FOCAL_PRIOR_BIAS
                if multi_scale:
                    self.s2[-1].bias[:num_keypoints] = FOCAL_PRIOR_BIAS

    def activate_s4(self, o4: torch.Tensor) -> torch.Tensor:
        """Raw s4 conv output -> the published map (sigmoid on the keypoint channels when
        trained with the focal loss; extra channels after them stay as they are)."""
        nl = self.num_limb_channels
        return sigmoid_channels(o4, nl, nl + self.num_keypoints) if self.sigmoid else o4

    def activate_s2(self, o2: torch.Tensor) -> torch.Tensor:
        return sigmoid_channels(o2, 0, self.num_keypoints) if self.sigmoid else o2

    def forward(self, f4: torch.Tensor, feats: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        o4 = self.activate_s4(self.s4(f4))
        out = {"s4": o4}
        if self.multi_scale:
            x = up2(self.s2_step(torch.cat([f4, o4], 1)))
            out["s2"] = self.activate_s2(self.s2(torch.cat([x, self.lat_stem(feats["stem"])], 1)))
        return out


def mirror_channels(num_keypoints: int, skeleton: tuple[tuple[int, int], ...], flip_order: tuple[int, ...], limb_encoding: str | None) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """The (mirror_source, mirror_sign) of a map laid out as [limb maps] + K keypoint maps +
    one background map (heads.meta.MapSpec): limb_encoding None for a map without limbs (s2).

    A keypoint channel reads its flip_order partner. A limb (a, b) reads the limb
    (flip[a], flip[b]); a PAF pair (x, y) of it negates x when that limb points the same way
    in the skeleton, and y when it is listed as (flip[b], flip[a]) (its vector reversed). A
    skeleton without the mirror of one of its limbs is a ValueError."""
    source: list[int] = []
    sign: list[float] = []
    if limb_encoding is not None:
        index = {tuple(limb): i for i, limb in enumerate(skeleton)}
        for a, b in skeleton:
            fa, fb = flip_order[a], flip_order[b]
            if (fa, fb) in index:
                j, reversed_ = index[(fa, fb)], False
            elif (fb, fa) in index:
                j, reversed_ = index[(fb, fa)], True
            else:
                raise ValueError(f"the skeleton {list(skeleton)} has no mirror of the limb {(a, b)} (flip order {list(flip_order)})")
            if limb_encoding == "paf":
                source += [2 * j, 2 * j + 1]
                sign += [1.0, -1.0] if reversed_ else [-1.0, 1.0]
            else:
                source.append(j)
                sign.append(1.0)
    nl = len(source)
    source += [nl + flip_order[k] for k in range(num_keypoints)] + [nl + num_keypoints]
    sign += [1.0] * (num_keypoints + 1)
    return tuple(source), tuple(sign)


def _segment_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of grid points (px[None, :], py[:, None]) to the segment a-b, same units."""
    d = b - a
    n2 = float(d @ d)
    gx, gy = px[None, :] - a[0], py[:, None] - a[1]
    t = np.clip((gx * d[0] + gy * d[1]) / n2, 0.0, 1.0) if n2 > 0 else np.zeros_like(gx * gy)
    return np.hypot(gx - t * d[0], gy - t * d[1])


class PoseCodec:
    """Keypoints (R, K, 3) on an (H, W) canvas <-> heatmap maps at strides 4 and 2, for the
    vocabulary of `keypoints` (names) joined by the (src, dst) limbs of `skeleton`. Decoding
    groups robots with `grouping`, the task's options (thresholds, top-k, limb rules)."""

    def __init__(self, keypoints: tuple[str, ...], skeleton: tuple[tuple[int, int], ...], sigma: float, limb_sigma: float, limb_encoding: str, multi_scale: bool, grouping=None):
        self.keypoints = tuple(keypoints)
        self.skeleton = tuple(tuple(limb) for limb in skeleton)
        self.k = len(self.keypoints)
        self.sigma = sigma
        self.limb_sigma = limb_sigma
        self.limb_encoding = limb_encoding
        self.multi_scale = multi_scale
        self.grouping = grouping

    @classmethod
    def from_meta(cls, meta: HeadMeta, sigma: float, limb_sigma: float, limb_encoding: str, multi_scale: bool, grouping=None) -> PoseCodec:
        """The codec of a task's contract: its keypoints and skeleton."""
        return cls(meta.keypoints, meta.skeleton, sigma, limb_sigma, limb_encoding, multi_scale, grouping)

    def decode(self, maps: dict[str, np.ndarray], lb: Letterbox) -> dict:
        """{"s4": (L + K + 1, h, w)[, "s2": (K + 1, 2h, 2w)]} of one image -> {"robots": tuple
        of RobotPose in original pixels, best first}. Maps of the wrong shape: ValueError."""
        grouped = group_robots(maps["s4"], maps.get("s2"), self.grouping, self.skeleton, self.k)
        if not grouped:
            return {"robots": ()}
        kps = np.stack([r.keypoints for r in grouped])  # (R, K, 3), one mapping for all robots
        present = kps[..., 2] > 0
        kps[..., :2] = np.where(present[..., None], np.clip(lb.to_original(kps[..., :2]), 0, [lb.orig_w, lb.orig_h]), kps[..., :2])
        return {"robots": tuple(RobotPose(k, r.score, self.keypoints) for k, r in zip(kps, grouped))}

    def keypoint_maps(self, keypoints: np.ndarray | None, hw: tuple[int, int], stride: int) -> np.ndarray:
        """(K + 1, H/s, W/s): Gaussians (max over robots) + background = 1 - max."""
        h, w = hw[0] // stride, hw[1] // stride
        maps = np.zeros((self.k + 1, h, w), np.float32)
        if keypoints is not None and len(keypoints):
            for j in range(self.k):
                pts = keypoints[:, j]
                pts = pts[pts[:, 2] > 0, :2]
                if len(pts):
                    maps[j] = gaussian_peaks(pixel_to_cell(pts, stride), np.full(len(pts), self.sigma), (h, w))
        maps[self.k] = 1.0 - maps[: self.k].max(0)
        return maps

    def limb_maps(self, keypoints: np.ndarray | None, hw: tuple[int, int], stride: int = OUTPUT_STRIDE) -> np.ndarray:
        """(L, H/4, W/4) heatmaps exp(-d^2 / 2 limb_sigma^2), d in input pixels to the limb
        segment, averaged over the robots whose band covers the cell; or (2L, ...) PAFs."""
        h, w = hw[0] // stride, hw[1] // stride
        xs, ys = cell_centres(w, stride), cell_centres(h, stride)
        paf = self.limb_encoding == "paf"
        out = np.zeros((limb_channels(self.limb_encoding, len(self.skeleton)), h, w), np.float32)
        if keypoints is None:
            return out
        for li, (a, b) in enumerate(self.skeleton):
            total = np.zeros((2 if paf else 1, h, w), np.float32)
            count = np.zeros((h, w), np.float32)
            for robot in keypoints:
                if robot[a, 2] <= 0 or robot[b, 2] <= 0:
                    continue
                pa, pb = robot[a, :2].astype(np.float32), robot[b, :2].astype(np.float32)
                dist = _segment_distance(xs, ys, pa, pb)
                if paf:
                    length = float(np.linalg.norm(pb - pa))
                    if length < 1e-3:
                        continue
                    band = dist <= self.limb_sigma
                    unit = (pb - pa) / length
                    total[0] += band * unit[0]
                    total[1] += band * unit[1]
                else:
                    g = np.exp(-(dist**2) / (2 * self.limb_sigma**2))
                    band = g > 0.01
                    total[0] += g * band
                count += band
            avg = total / np.maximum(count, 1.0)
            if paf:
                out[2 * li : 2 * li + 2] = avg
            else:
                out[li] = avg[0]
        return out

    def encode(self, keypoints: np.ndarray | None, valid: np.ndarray | None, hw: tuple[int, int]) -> dict[str, np.ndarray]:
        t = {
            "keypoints_s4": self.keypoint_maps(keypoints, hw, OUTPUT_STRIDE),
            "limbs": self.limb_maps(keypoints, hw, OUTPUT_STRIDE),
            "mask_s4": pool_mask(valid, hw, OUTPUT_STRIDE),
        }
        if self.multi_scale:
            t["keypoints_s2"] = self.keypoint_maps(keypoints, hw, 2)
            t["mask_s2"] = pool_mask(valid, hw, 2)
        return t

    @staticmethod
    def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, C, h, w) maps, (B, 1, h, w) mask -> (B,) mean squared error over all cells, masked
        cells counting zero (the paper's masked MSE)."""
        return (mask * (pred - target) ** 2).mean((1, 2, 3))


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
