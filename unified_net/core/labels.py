"""A sample's labels by geometric kind: boxes, points, keypoints and masks.

A `Sample` keeps them in `labels`, a dict from a label name to one of these (the built-in
loaders write "boxes", "keypoints" and "segmentation"; a source may add others, such as the
synthetic scenes' "marks"), and a task reads the names it is configured for. Each kind knows
how an affine moves it (`warp`) and how it is stored in a data pack (`to_json` / `from_json`),
so augmentation and packing handle a new task's labels without a new field.

Coordinates are pixels of the sample's image (x right, y down, continuous: pixel i covers
[i, i+1)). `labelled` sets say which classes an image labels: a labelled class without an
object is a real negative, a class outside the set is unlabelled there.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

# A box keeps at least this share of its area on the canvas, or it is dropped: a sliver at
# the border is no longer a recognisable ball or robot.
MIN_VISIBLE_SHARE = 0.4


def to_cv(affine: np.ndarray) -> np.ndarray:
    """3x3 affine in continuous pixel coordinates -> 2x3 matrix in OpenCV's pixel-centre ones."""
    shift = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]], dtype=np.float64)
    return (np.linalg.inv(shift) @ affine @ shift)[:2]


def _inside(xy: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    h, w = out_hw
    return (xy[..., 0] >= 0) & (xy[..., 1] >= 0) & (xy[..., 0] < w) & (xy[..., 1] < h)


def _move(xy: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """(..., 2) float32 points through the affine, in float32 (as the training data always was)."""
    return xy.astype(np.float32) @ affine[:2, :2].T.astype(np.float32) + affine[:2, 2].astype(np.float32)


@dataclass(frozen=True)
class Boxes:
    """xyxy: (N, 4) float32 pixels; classes: N names; labelled: the classes this image labels;
    attrs: per-box lists (e.g. TORSO-21's blurred / concealed flags), kept with their boxes."""

    xyxy: np.ndarray
    classes: tuple[str, ...]
    labelled: frozenset[str]
    attrs: dict[str, tuple] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "xyxy", np.asarray(self.xyxy, np.float32).reshape(-1, 4))
        object.__setattr__(self, "classes", tuple(self.classes))
        object.__setattr__(self, "labelled", frozenset(self.labelled))
        if len(self.classes) != len(self.xyxy):
            raise ValueError(f"{len(self.xyxy)} boxes but {len(self.classes)} class names")

    def keep(self, mask: np.ndarray, xyxy: np.ndarray | None = None) -> Boxes:
        """The boxes where `mask` is true (with new coordinates `xyxy` for those, if given)."""
        mask = np.asarray(mask, bool)
        return replace(
            self,
            xyxy=self.xyxy[mask] if xyxy is None else xyxy,
            classes=tuple(c for c, k in zip(self.classes, mask) if k),
            attrs={n: tuple(a for a, k in zip(v, mask) if k) for n, v in self.attrs.items()},
        )

    def warp(self, affine: np.ndarray, out_hw: tuple[int, int], flipped: bool) -> Boxes:
        """Each box is taken as the ellipse it encloses (exact for a ball under rotation, where
        warping the 4 corners would inflate it by up to sqrt(2)), clipped to the canvas; a box
        with under MIN_VISIBLE_SHARE of its area in view is dropped, a zero-area one (a point,
        a single keypoint's span) while its centre is in view."""
        if not len(self.xyxy):
            return self
        boxes = self.xyxy.astype(np.float64)
        lin, shift = affine[:2, :2], affine[:2, 2]
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2 @ lin.T + shift
        semi = (boxes[:, 2:] - boxes[:, :2]) / 2  # (N, 2) semi-axes a, b
        half = np.sqrt(((semi[:, None, :] * lin[None]) ** 2).sum(-1))  # (N, 2) half-extents in x, y
        warped = np.concatenate([centres - half, centres + half], axis=1)
        h, w = out_hw
        clipped = np.clip(warped, 0, [w, h, w, h])
        area = np.prod(warped[:, 2:] - warped[:, :2], axis=1)
        visible = np.prod(np.maximum(clipped[:, 2:] - clipped[:, :2], 0), axis=1)
        inside = (centres[:, 0] >= 0) & (centres[:, 0] <= w) & (centres[:, 1] >= 0) & (centres[:, 1] <= h)
        keep = np.where(area > 0, visible >= MIN_VISIBLE_SHARE * np.maximum(area, 1e-9), inside)
        return self.keep(keep, clipped[keep].astype(np.float32))

    def to_json(self) -> dict:
        return {"xyxy": self.xyxy.tolist(), "classes": list(self.classes), "labelled": sorted(self.labelled), "attrs": {k: list(v) for k, v in self.attrs.items()}}

    @classmethod
    def from_json(cls, d: dict) -> Boxes:
        return cls(np.asarray(d["xyxy"], np.float32), d["classes"], d["labelled"], {k: tuple(v) for k, v in d.get("attrs", {}).items()})


@dataclass(frozen=True)
class Points:
    """xy: (N, 2) float32 pixels; classes: N names; labelled: the classes this image labels.
    A point that an affine moves out of the canvas is dropped."""

    xy: np.ndarray
    classes: tuple[str, ...]
    labelled: frozenset[str]

    def __post_init__(self):
        object.__setattr__(self, "xy", np.asarray(self.xy, np.float32).reshape(-1, 2))
        object.__setattr__(self, "classes", tuple(self.classes))
        object.__setattr__(self, "labelled", frozenset(self.labelled))
        if len(self.classes) != len(self.xy):
            raise ValueError(f"{len(self.xy)} points but {len(self.classes)} class names")

    def warp(self, affine: np.ndarray, out_hw: tuple[int, int], flipped: bool) -> Points:
        xy = _move(self.xy, affine)
        keep = _inside(xy, out_hw)
        return replace(self, xy=xy[keep], classes=tuple(c for c, k in zip(self.classes, keep) if k))

    def as_boxes(self) -> Boxes:
        """Zero-area boxes at the points (for codecs that take boxes; centre-anchored classes)."""
        return Boxes(np.concatenate([self.xy, self.xy], axis=1), self.classes, self.labelled)

    def to_json(self) -> dict:
        return {"xy": self.xy.tolist(), "classes": list(self.classes), "labelled": sorted(self.labelled)}

    @classmethod
    def from_json(cls, d: dict) -> Points:
        return cls(np.asarray(d["xy"], np.float32), d["classes"], d["labelled"])


def flip_order(names: tuple[str, ...]) -> tuple[int, ...]:
    """Index of each keypoint after a horizontal flip: a name with "left" swaps with the same
    name with "right" (and back); a name without a partner stays."""
    swap = {"left": "right", "right": "left"}

    def mirrored(name: str) -> str:
        return "_".join(swap.get(part, part) for part in name.split("_"))

    index = {n: i for i, n in enumerate(names)}
    return tuple(index.get(mirrored(n), i) for i, n in enumerate(names))


@dataclass(frozen=True)
class Keypoints:
    """xyv: (R, K, 3) float32 x, y, v (v > 0: labelled) per instance, K = len(names).
    An affine that moves a keypoint out of the canvas makes it unlabelled; a flip swaps the
    left and right keypoints (by name, see `flip_order`)."""

    xyv: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "xyv", np.asarray(self.xyv, np.float32).reshape(-1, len(self.names), 3))

    def warp(self, affine: np.ndarray, out_hw: tuple[int, int], flipped: bool) -> Keypoints:
        if not self.xyv.size:
            return self
        kps = self.xyv.copy()
        kps[..., :2] = _move(kps[..., :2], affine)
        kps[~_inside(kps, out_hw), 2] = 0
        if flipped:
            kps = kps[:, list(flip_order(self.names))]
        return replace(self, xyv=kps)

    def to_json(self) -> dict:
        return {"xyv": self.xyv.tolist(), "names": list(self.names)}

    @classmethod
    def from_json(cls, d: dict) -> Keypoints:
        return cls(np.asarray(d["xyv"], np.float32), d["names"])


@dataclass(frozen=True)
class Mask:
    """values: (H, W) uint8 class indices into `classes`; `ignore` marks unlabelled pixels
    (and the padding an affine brings in)."""

    values: np.ndarray
    classes: tuple[str, ...]
    ignore: int = 255

    def __post_init__(self):
        object.__setattr__(self, "classes", tuple(self.classes))

    def warp(self, affine: np.ndarray, out_hw: tuple[int, int], flipped: bool) -> Mask:
        h, w = out_hw
        warped = cv2.warpAffine(self.values, to_cv(affine), (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=self.ignore)
        return replace(self, values=warped)

    def values_in(self, classes) -> np.ndarray:
        """The values re-indexed into `classes` by name (a class not among them, and the ignore
        value, become 255)."""
        classes = tuple(classes)
        if classes == self.classes and self.ignore == 255:
            return self.values
        lut = np.full(256, 255, np.uint8)
        for value, name in enumerate(self.classes):
            if name in classes and value != self.ignore:
                lut[value] = classes.index(name)
        return lut[self.values]

    def resized(self, wh: tuple[int, int]) -> Mask:
        return replace(self, values=cv2.resize(self.values, wh, interpolation=cv2.INTER_NEAREST))

    def to_json(self) -> dict:
        return {"classes": list(self.classes), "ignore": self.ignore}  # the values go to a PNG

    @classmethod
    def from_json(cls, d: dict, values: np.ndarray) -> Mask:
        return cls(values, d["classes"], d["ignore"])


Label = Boxes | Points | Keypoints | Mask
KINDS = {"boxes": Boxes, "points": Points, "keypoints": Keypoints, "mask": Mask}


def kind_of(label: Label) -> str:
    return next(k for k, cls in KINDS.items() if isinstance(label, cls))


def scene_labels(boxes: np.ndarray, classes, keypoints: np.ndarray, seg: np.ndarray) -> dict[str, Label]:
    """The built-in labels of a fully labelled scene (the synthetic ones): boxes of every
    detection class (all labelled), robot keypoints in vocab.KEYPOINT_NAMES order and the
    segmentation in vocab.SEGMENTATION_CLASSES indices."""
    from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SEG_IGNORE, SEGMENTATION_CLASSES

    return {
        "boxes": Boxes(boxes, classes, DETECTION_CLASSES),
        "keypoints": Keypoints(keypoints, KEYPOINT_NAMES),
        "segmentation": Mask(seg, SEGMENTATION_CLASSES, SEG_IGNORE),
    }
