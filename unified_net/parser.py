"""The parser: raw network outputs of all tasks -> one `Frame` per image, in original pixels.

In: `outputs`, a dict of (B, C, h, w) float32 arrays named as in the network output contract
(from the torch or the ONNX Runtime runner alike), and one `preprocess.Letterbox` per image.
Out: `results.Frame`s with detections (class, score, anchor point, box when `ball_goal.size`
is present), robot poses (6 keypoints x, y, score; robot score), the segmentation label map
at the original image size (vocab.SEGMENTATION_CLASSES ids) and the field boundary polyline.

Every map is decoded in network-input pixels first; `_to_original` is the one place that
undoes letterboxing and resizing. Non-finite or constant maps give empty results.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heads.blob import SIZE_SCALE, box_from_anchor
from unified_net.pose_grouping import GroupingOptions, group_robots
from unified_net.postprocess import argmax_over_zero, cell_to_input, field_boundary, finite_or, find_peaks_per_map, sample_grid
from unified_net.preprocess import Letterbox
from unified_net.results import Detection, Frame, RobotPose
from unified_net.vocab import DETECTION_CLASSES, SEGMENTATION_CLASSES

STRIDE = 4  # every task's main output map is at stride 4 (output contract)


class ParseError(ValueError):
    """Outputs that do not fit the parser's tasks (missing map, wrong shape, batch mismatch)."""


@dataclass(frozen=True)
class DetectionOptions:
    classes: tuple[str, ...] = DETECTION_CLASSES
    thresholds: tuple[float, ...] = (0.3,) * len(DETECTION_CLASSES)  # one per class
    nms_distance: float = 12.0  # input pixels
    nms_kernel: int = 3

    @classmethod
    def from_task_options(cls, options: dict) -> "DetectionOptions":
        classes = tuple(options.get("classes", DETECTION_CLASSES))
        t = options.get("threshold", 0.3)
        thresholds = tuple(float(t.get(c, 0.3)) if isinstance(t, dict) else float(t) for c in classes)
        return cls(classes=classes, thresholds=thresholds, nms_distance=float(options.get("nms_distance", cls.nms_distance)))


def _to_original(lb: Letterbox, xy: np.ndarray) -> np.ndarray:
    """(..., 2) network-input pixels -> original-image pixels: the only inverse mapping."""
    return lb.to_original(xy)


def _original_pixel_grid(lb: Letterbox) -> tuple[tuple[float, float], tuple[float, float]]:
    """The network-input coordinates of the original image's pixel centres as a regular grid:
    (origin (x, y) of pixel (0, 0), step (x, y) per pixel)."""
    (x0, y0), (x1, y1) = lb.to_network(np.array([[0.5, 0.5], [1.5, 1.5]]))
    return (float(x0), float(y0)), (float(x1 - x0), float(y1 - y0))


def _inside_content(lb: Letterbox, xy: np.ndarray) -> np.ndarray:
    """(N, 2) input pixels -> (N,) bool: on the image part of the canvas, with half a cell
    of slack for anchors on the bottom or right image edge."""
    h, w = lb.content_hw
    slack = STRIDE / 2
    return (xy[:, 0] >= 0) & (xy[:, 1] >= 0) & (xy[:, 0] < w + slack) & (xy[:, 1] < h + slack)


class FrameParser:
    """Built from a checkpoint config's resolved `tasks` dict (task name -> options)."""

    def __init__(self, task_options: dict[str, dict], field_boundary_step: int = 4):
        self.task_options = dict(task_options)
        self.pose = GroupingOptions.from_task_options(task_options["robot_pose"]) if "robot_pose" in task_options else None
        self.det = DetectionOptions.from_task_options(task_options["ball_goal"]) if "ball_goal" in task_options else None
        self.seg_classes = tuple(task_options["field_lines"].get("classes", SEGMENTATION_CLASSES)) if "field_lines" in task_options else None
        if self.seg_classes is not None:
            unknown = [c for c in self.seg_classes if c not in SEGMENTATION_CLASSES]
            if unknown:
                raise ParseError(f"field_lines classes {unknown} are not in {list(SEGMENTATION_CLASSES)}")
            # Task class index -> vocab id, so Frame.segmentation always uses vocab ids.
            self.seg_lut = np.array([SEGMENTATION_CLASSES.index(c) for c in self.seg_classes], dtype=np.uint8)
            self.seg_identity = bool(np.array_equal(self.seg_lut, np.arange(len(self.seg_lut))))  # skip a full-image lookup
            self.field_ids = tuple(SEGMENTATION_CLASSES.index(c) for c in ("field", "lines"))
        self.field_boundary_step = field_boundary_step

    def _required(self, outputs: dict[str, np.ndarray], key: str, batch: int, net_hw: tuple[int, int], stride: int) -> np.ndarray:
        if key not in outputs:
            raise ParseError(f"network outputs lack {key!r} (have: {', '.join(sorted(outputs)) or 'none'})")
        arr = np.asarray(outputs[key])
        want = (net_hw[0] // stride, net_hw[1] // stride)
        if arr.ndim != 4 or arr.shape[0] != batch or tuple(arr.shape[2:]) != want:
            raise ParseError(f"output {key!r} has shape {arr.shape}, expected ({batch}, C, {want[0]}, {want[1]}) for a {net_hw[0]}x{net_hw[1]} input")
        return arr

    def parse(
        self,
        outputs: dict[str, np.ndarray],
        letterboxes: list[Letterbox],
        image_ids: list[str] | None = None,
        topics: list[str] | None = None,
        stamps: list[int | None] | None = None,
    ) -> list[Frame]:
        """A batch of raw outputs -> one Frame per letterbox (same order)."""
        batch = len(letterboxes)
        if batch == 0:
            return []
        net_hw = (letterboxes[0].net_h, letterboxes[0].net_w)
        if any((lb.net_h, lb.net_w) != net_hw for lb in letterboxes):
            raise ParseError("all images of a batch must share one network input size")
        for name, values in (("image_ids", image_ids), ("topics", topics), ("stamps", stamps)):
            if values is not None and len(values) != batch:
                raise ParseError(f"{name} has {len(values)} entries for {batch} images")
        pose_s4 = pose_s2 = heat = size = logits = None
        if self.pose is not None:
            pose_s4 = self._required(outputs, "robot_pose.s4", batch, net_hw, 4)
            if self.pose.multi_scale and "robot_pose.s2" in outputs:
                pose_s2 = self._required(outputs, "robot_pose.s2", batch, net_hw, 2)
        if self.det is not None:
            heat = self._required(outputs, "ball_goal.heatmap", batch, net_hw, STRIDE)
            if heat.shape[1] != len(self.det.classes):
                raise ParseError(f"ball_goal.heatmap has {heat.shape[1]} channels for the classes {list(self.det.classes)}")
            if "ball_goal.size" in outputs:
                size = self._required(outputs, "ball_goal.size", batch, net_hw, STRIDE)
        if self.seg_classes is not None:
            logits = self._required(outputs, "field_lines.logits", batch, net_hw, STRIDE)
            if logits.shape[1] != len(self.seg_classes):
                raise ParseError(f"field_lines.logits has {logits.shape[1]} channels for the classes {list(self.seg_classes)}")

        frames = []
        for b, lb in enumerate(letterboxes):
            detections: tuple[Detection, ...] = ()
            robots: tuple[RobotPose, ...] = ()
            seg = boundary = None
            if heat is not None:
                detections = self.detections(heat[b], None if size is None else size[b], lb)
            if pose_s4 is not None:
                robots = self.robots(pose_s4[b], None if pose_s2 is None else pose_s2[b], lb)
            if logits is not None:
                seg = self.segmentation(logits[b], lb)
                boundary = field_boundary(seg, self.field_ids, self.field_boundary_step)
            frames.append(
                Frame(
                    width=lb.orig_w,
                    height=lb.orig_h,
                    detections=detections,
                    robots=robots,
                    segmentation=seg,
                    field_boundary=boundary,
                    image_id="" if image_ids is None else str(image_ids[b]),
                    topic="" if topics is None else topics[b],
                    stamp_ns=None if stamps is None else stamps[b],
                )
            )
        return frames

    def detections(self, heat: np.ndarray, size: np.ndarray | None, lb: Letterbox) -> tuple[Detection, ...]:
        """(C, h, w) blob maps [+ (2, h, w) sizes] of one image -> detections, best first."""
        opts = self.det
        out = []
        per_class = find_peaks_per_map(heat, min(opts.thresholds), kernel=opts.nms_kernel, min_distance=opts.nms_distance / STRIDE)
        limit = np.array([lb.orig_w, lb.orig_h], np.float32)
        for cls, threshold, peaks in zip(opts.classes, opts.thresholds, per_class):
            peaks = peaks[peaks[:, 2] > threshold]
            if not len(peaks):
                continue
            anchors = cell_to_input(peaks[:, :2], STRIDE)
            keep = _inside_content(lb, anchors)
            peaks, anchors = peaks[keep], anchors[keep]
            points = np.clip(_to_original(lb, anchors), 0, limit).tolist()
            boxes: list = [None] * len(peaks)
            if size is not None:
                iu = np.clip(np.rint(peaks[:, 0]).astype(np.int64), 0, size.shape[2] - 1)
                iv = np.clip(np.rint(peaks[:, 1]).astype(np.int64), 0, size.shape[1] - 1)
                wh = size[:, iv, iu].T.astype(np.float64)  # (n, 2) box width, height in size units
                wh = np.where(np.isfinite(wh), np.maximum(wh, 0.0), 0.0) * SIZE_SCALE
                corners = [box_from_anchor(cls, x, y, bw, bh) for (x, y), (bw, bh) in zip(anchors.tolist(), wh.tolist())]
                corners = np.clip(_to_original(lb, np.array(corners).reshape(-1, 2, 2)), 0, limit)
                boxes = [tuple(c) for c in corners.reshape(-1, 4).tolist()]
            for score, (ox, oy), box in zip(peaks[:, 2].tolist(), points, boxes):
                out.append(Detection(cls, min(1.0, score), ox, oy, box))
        out.sort(key=lambda d: -d.score)
        return tuple(out)

    def robots(self, s4: np.ndarray, s2: np.ndarray | None, lb: Letterbox) -> tuple[RobotPose, ...]:
        """One image's pose maps -> robot poses in original pixels, best first."""
        try:
            grouped = group_robots(s4, s2, self.pose)
        except ValueError as err:
            raise ParseError(str(err)) from None
        if not grouped:
            return ()
        kps = np.stack([r.keypoints for r in grouped])  # (R, K, 3), one mapping for all robots
        present = kps[..., 2] > 0
        kps[..., :2] = np.where(present[..., None], np.clip(_to_original(lb, kps[..., :2]), 0, [lb.orig_w, lb.orig_h]), kps[..., :2])
        return tuple(RobotPose(k, r.score) for k, r in zip(kps, grouped))

    def segmentation(self, logits: np.ndarray, lb: Letterbox) -> np.ndarray:
        """(C, h, w) class logits -> (orig_h, orig_w) uint8 vocab class ids. Logits are
        interpolated bilinearly at every original pixel (so the padded canvas is never read),
        then argmax; non-finite logits count as 0 (ties go to the first class, background)."""
        origin, step = _original_pixel_grid(lb)
        logits = finite_or(logits, 0.0)
        # Bilinear sampling is linear: sampling the margins over class 0 gives the same argmax
        # with one full-size plane less to interpolate and compare.
        margins = sample_grid(logits[1:] - logits[:1], STRIDE, origin, step, (lb.orig_h, lb.orig_w))
        labels = argmax_over_zero(margins)
        return labels if self.seg_identity else self.seg_lut[labels]
