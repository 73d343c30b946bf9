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
