"""What a task's head puts out, typed: the one description read by the head, its codec, the
parser, evaluation, ONNX / checkpoint metadata and the writers.

In: built by each task (`Task.head_meta()`) from its options. Out: a frozen `HeadMeta` with the
maps ("<task>.<map>" outputs, their channels and stride), the class / keypoint vocabulary and
the operating points that decoding uses; `to_json()` is the metadata written beside the weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

OUTPUT_STRIDE = 4  # the decoder's output stride: every head's main maps are at 1/4 of the input


@dataclass(frozen=True)
class MapSpec:
    """One output map of a head: name (without the task prefix), channels, stride in input
    pixels; optional maps may be absent from a model's outputs (e.g. an export without them)."""

    name: str
    channels: int
    stride: int = OUTPUT_STRIDE
    optional: bool = False
    # How the map follows a horizontal mirror of the input (test-time augmentation,
    # unified_net/runtime/tta.py). With M the map of an image and M' the map of its mirror
    # image, channel c of M is estimated as mirror_sign[c] * M'[mirror_source[c]] read with its
    # x axis reversed. () means the identity and all +1: right for class heatmaps, box sizes and
    # segmentation logits. Keypoint maps swap left and right (the flip order), limb maps swap
    # with their keypoints, and vector maps negate their x component.
    mirror_source: tuple[int, ...] = ()
    mirror_sign: tuple[float, ...] = ()
    # Channels whose values are lengths in network-input pixels (box sizes): a pass at a scaled
    # input measures them scaled, so multi-scale averaging divides them by the scale first.
    length_channels: tuple[int, ...] = ()

    def __post_init__(self):
        if self.mirror_source and sorted(self.mirror_source) != list(range(self.channels)):
            raise ValueError(f"map {self.name}: mirror_source {self.mirror_source} is not a permutation of its {self.channels} channels")
        if self.mirror_sign and (len(self.mirror_sign) != self.channels or any(v not in (1.0, -1.0) for v in self.mirror_sign)):
            raise ValueError(f"map {self.name}: mirror_sign needs one +1 or -1 per channel ({self.channels}), got {self.mirror_sign}")
        if any(not 0 <= c < self.channels for c in self.length_channels):
            raise ValueError(f"map {self.name}: length_channels {self.length_channels} outside its {self.channels} channels")


@dataclass(frozen=True)
class HeadMeta:
    """A task's output contract. Sequences are tuples and operating points a tuple of
    (name, value) pairs, so that the object is hashable and cannot be changed by a reader."""

    task: str
    maps: tuple[MapSpec, ...]
    classes: tuple[str, ...] = ()
    keypoints: tuple[str, ...] = ()
    skeleton: tuple[tuple[int, int], ...] = ()
    flip_order: tuple[int, ...] = ()
    centre_anchored: tuple[str, ...] = ()  # detection classes anchored at their box centre (the rest at its bottom centre)
    operating_points: tuple[tuple[str, Any], ...] = field(default=())

    def map(self, name: str) -> MapSpec:
        for spec in self.maps:
            if spec.name == name:
                return spec
        raise KeyError(f"{self.task} has no map {name!r} (maps: {', '.join(m.name for m in self.maps)})")

    def to_json(self) -> dict:
        """The plain-JSON metadata stored in checkpoints and ONNX files (names that viewers
        and other tools need)."""
        out: dict[str, Any] = {}
        if self.classes:
            out["classes"] = list(self.classes)
        if self.centre_anchored:
            out["centre_anchored"] = list(self.centre_anchored)
        if self.keypoints:
            out["keypoints"] = list(self.keypoints)
            out["skeleton"] = [list(limb) for limb in self.skeleton]
            out["flip_order"] = list(self.flip_order)
        return out
