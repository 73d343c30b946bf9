"""COCO keypoint AP for robots, as the HumanoidRobotPose paper reports it.

In: ground truth as a COCO keypoint dict (images, annotations with keypoints (3K values:
x, y, v for the category's K keypoints, by default vocab.KEYPOINT_NAMES), iscrowd, area) and detections as COCO result dicts
(image_id, category_id, keypoints, score), both in original-image pixels.
Out: {"AP", "AP50", "AP75", "AP_M", "AP_L", "AR", "AR50", "AR75", "AR_M", "AR_L"} as
fractions, None where undefined (and from PoseEvaluator the borrowing shares and the robots'
precision/recall/F1 at a score threshold). OKS with sigma 0.4 for every keypoint, maxDets 20, GT area =
the tight box around the labelled keypoints; crowd regions are ignored (dets on them count
neither way). faster-coco-eval computes the numbers; pycocotools is the second implementation
(backend="pycocotools") that a test holds it to.
"""

from __future__ import annotations

import contextlib
import copy
import io
import warnings

import cv2
import numpy as np

from unified_net.core.results import RobotPose
from unified_net.core.vocab import KEYPOINT_NAMES, SKELETON
from unified_net.metrics import EvaluationError

SIGMA = 0.4
METRICS = ("AP", "AP50", "AP75", "AP_M", "AP_L", "AR", "AR50", "AR75", "AR_M", "AR_L")


def category(names=KEYPOINT_NAMES, skeleton=SKELETON) -> dict:
    """The one COCO category scored: its keypoint names and 1-based skeleton (a task's own)."""
    return {"id": 1, "name": "robot", "supercategory": "robot", "keypoints": list(names), "skeleton": [[s + 1, d + 1] for s, d in skeleton]}


CATEGORY = category()


def _num_keypoints(gt: dict) -> int:
    return len(gt["categories"][0]["keypoints"])


def keypoint_annotation(keypoints: np.ndarray, image_id: int, ann_id: int) -> dict:
    """(K, 3) x, y, v -> a COCO GT annotation; area and bbox = tight box of the labelled points."""
    kps = np.asarray(keypoints, dtype=np.float64).reshape(-1, 3)
    labelled = kps[:, 2] > 0
    if labelled.any():
        x0, y0 = kps[labelled, :2].min(0)
        x1, y1 = kps[labelled, :2].max(0)
    else:
        x0 = y0 = x1 = y1 = 0.0
    flat = np.where(labelled[:, None], kps, 0.0)
    flat[labelled, 2] = 2  # COCO "labelled and visible"; the value is only tested for > 0
    return {
        "id": ann_id,
        "image_id": image_id,
        "category_id": 1,
        "keypoints": flat.ravel().tolist(),
        "num_keypoints": int(labelled.sum()),
        "area": float((x1 - x0) * (y1 - y0)),
        "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)],
        "iscrowd": 0,
    }


def coco_rle(segmentation: dict | list, h: int, w: int) -> dict:
    """COCO segmentation (polygons, uncompressed or compressed RLE) of an h x w image -> one pycocotools RLE dict."""
    from pycocotools import mask as mask_utils

    # Checked before pycocotools sees them: it allocates an RLE's own size (not the image's)
    # and rasterises polygons point by point, so 60000x60000 or 1e308 exhaust memory or segfault.
    if isinstance(segmentation, list):
        for polygon in segmentation:
            xy = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
            if not np.isfinite(xy).all() or (np.abs(xy) > 4 * max(h, w)).any():
                raise ValueError(f"crowd polygon coordinates beyond 4x the image's {w}x{h} (or not finite)")
        return mask_utils.merge(mask_utils.frPyObjects(segmentation, h, w))
    if list(segmentation["size"]) != [h, w]:
        raise ValueError(f"crowd RLE size {segmentation['size']} differs from the image {h}x{w} (h x w)")
    if isinstance(segmentation.get("counts"), list):
        return mask_utils.frPyObjects(segmentation, h, w)
    counts = segmentation["counts"]
    return {"size": segmentation["size"], "counts": counts.encode() if isinstance(counts, str) else counts}


def crowd_annotations(crowd: np.ndarray, image_id: int, first_id: int, num_keypoints: int = len(KEYPOINT_NAMES)) -> list[dict]:
    """(H, W) mask, nonzero = unlabelled robots -> one COCO crowd annotation per connected
    region (RLE segmentation, its pixel area and bounding box)."""
    from pycocotools import mask as mask_utils

    count, labels, stats, _ = cv2.connectedComponentsWithStats((np.asarray(crowd) > 0).astype(np.uint8), connectivity=8)
    anns = []
    for region in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[region])
        rle = mask_utils.encode(np.asfortranarray((labels == region).astype(np.uint8)))
        rle["counts"] = rle["counts"].decode()
        anns.append({
            "id": first_id + len(anns),
            "image_id": image_id,
            "category_id": 1,
            "keypoints": [0] * (3 * num_keypoints),
            "num_keypoints": 0,
            "area": float(area),
            "bbox": [float(x), float(y), float(w), float(h)],
            "iscrowd": 1,
            "segmentation": rle,
        })
    return anns


def robot_detections(robots: list[RobotPose] | tuple[RobotPose, ...], image_id: int) -> list[dict]:
    """Decoded robots -> COCO keypoint results. Missing keypoints stay at (0, 0) with v = 0, as
    in the reference evaluation (OKS gives them no credit)."""
    out = []
    for r in robots:
        kps = np.asarray(r.keypoints, dtype=np.float64).copy()
        present = kps[:, 2] > 0
        kps[~present] = 0.0
        kps[present, 2] = 1.0
        out.append({"image_id": image_id, "category_id": 1, "keypoints": kps.ravel().tolist(), "score": float(r.score)})
    return out


def normalise_coco_ground_truth(data: dict, source: str = "<annotations>") -> dict:
    """A COCO keypoint file's dict -> GT with area and bbox recomputed from the labelled
    keypoints (the HumanoidRobotPose file stores bbox as [x, y, h, w]) and crowd boxes taken
    from their masks. Keypoints must be in vocab.KEYPOINT_NAMES order."""
    images = data.get("images") if isinstance(data, dict) else None
    if not images:
        raise EvaluationError(f"{source}: the annotation file lists no images, nothing to evaluate")
    sizes = {im["id"]: (im["height"], im["width"]) for im in images}
    anns = []
    for ann in data.get("annotations", []):
        if ann.get("image_id") not in sizes:
            continue
        if ann.get("iscrowd"):
            from pycocotools import mask as mask_utils

            rle = coco_rle(ann["segmentation"], *sizes[ann["image_id"]])
            crowd = dict(ann, bbox=[float(v) for v in mask_utils.toBbox(rle)], area=float(mask_utils.area(rle)), num_keypoints=0)
            anns.append(crowd)
        else:
            anns.append(keypoint_annotation(np.asarray(ann["keypoints"], dtype=np.float64).reshape(-1, 3), ann["image_id"], ann["id"]))
    return {"images": [{"id": im["id"], "width": im["width"], "height": im["height"]} for im in images], "annotations": anns, "categories": [CATEGORY]}


def _stats_to_dict(stats: np.ndarray) -> dict[str, float | None]:
    return {name: (None if v < 0 else float(v)) for name, v in zip(METRICS, stats)}


def keypoint_ap(gt: dict, detections: list[dict], backend: str = "faster", sigma: float = SIGMA, source: str = "<ground truth>") -> dict[str, float | None]:
    """COCO keypoint metrics of `detections` against `gt` (see the module docstring)."""
    if not gt.get("images"):
        raise EvaluationError(f"{source}: no images to evaluate")
    known = {im["id"] for im in gt["images"]}
    unknown = sorted({d["image_id"] for d in detections} - known, key=str)
    if unknown:
        raise EvaluationError(f"{source}: {len(unknown)} predicted image ids are not in the ground truth, e.g. {unknown[:5]}")
    has_gt = any(not a.get("iscrowd") and a.get("num_keypoints", 0) > 0 for a in gt.get("annotations", []))
    if not detections:
        return {name: (0.0 if has_gt else None) for name in METRICS}
    gt = copy.deepcopy(gt)
    gt.setdefault("categories", [CATEGORY])  # a task's own keypoints come with their category
    detections = copy.deepcopy(detections)
    sigmas = [sigma] * _num_keypoints(gt)
    if backend == "faster":
        from faster_coco_eval import COCO, COCOeval_faster

        coco_gt = COCO(gt)
        ev = COCOeval_faster(coco_gt, coco_gt.loadRes(detections), iouType="keypoints", kpt_oks_sigmas=sigmas, print_function=lambda *a, **k: None)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
        return _stats_to_dict(np.asarray(ev.stats))
    if backend == "pycocotools":
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            coco_gt = COCO()
            coco_gt.dataset = gt
            coco_gt.createIndex()
            ev = COCOeval(coco_gt, coco_gt.loadRes(detections), iouType="keypoints")
            ev.params.kpt_oks_sigmas = np.array(sigmas)
            ev.evaluate()
            ev.accumulate()
            ev.summarize()
        return _stats_to_dict(np.asarray(ev.stats))
    raise ValueError(f"unknown COCO backend {backend!r}; use 'faster' or 'pycocotools'")


def _oks(pred: np.ndarray, gt: np.ndarray, area: float, sigma: float = SIGMA) -> float:
    """OKS of a (6, 3) prediction with a (6, 3) GT (labelled v > 0), as COCO computes it."""
    labelled = gt[:, 2] > 0
    if not labelled.any():
        return 0.0
    d2 = ((pred[labelled, :2] - gt[labelled, :2]) ** 2).sum(1)
    return float(np.exp(-d2 / (2 * max(area, 1e-9) * (2 * sigma) ** 2)).mean())


def greedy_matches(gt: dict, detections: list[dict], min_oks: float = 0.5):
    """Each image's detections, best first, matched one-to-one to the free GT robot of highest
    OKS (at least min_oks). Yields (detection, (6, 3) keypoints, the image's GT robots (list of
    (6, 3)), matched GT index or None, the image's crowd boxes [x, y, w, h]). Best first, so a
    score threshold keeps the matches of the detections above it."""
    k = _num_keypoints(gt)
    gts: dict[int, list[dict]] = {}
    crowds: dict[int, list[list[float]]] = {}
    for a in gt["annotations"]:
        if a.get("iscrowd"):
            crowds.setdefault(a["image_id"], []).append(a["bbox"])
        else:
            gts.setdefault(a["image_id"], []).append(a)
    dets: dict[int, list[dict]] = {}
    for d in detections:
        dets.setdefault(d["image_id"], []).append(d)
    for image_id, image_dets in dets.items():
        truth = gts.get(image_id, [])
        gt_kps = [np.asarray(a["keypoints"], np.float64).reshape(k, 3) for a in truth]
        crowd = crowds.get(image_id, [])
        taken: set[int] = set()
        for d in sorted(image_dets, key=lambda d: -d["score"]):
            pred = np.asarray(d["keypoints"], np.float64).reshape(k, 3)
            scores = [(-1.0 if g in taken else _oks(pred, gt_kps[g], truth[g]["area"])) for g in range(len(truth))]
            g = int(np.argmax(scores)) if scores and max(scores) >= min_oks else None
            if g is not None:
                taken.add(g)
            yield d, pred, gt_kps, g, crowd


def borrowed_keypoints(gt: dict, detections: list[dict], min_oks: float = 0.5) -> dict[str, float | None]:
    """How often a skeleton takes keypoints from a neighbour. Of the detections matched by
    `greedy_matches`, a keypoint is borrowed when it lies closer to the same keypoint of another
    labelled robot of the image than to its own robot's. Out: "borrowed_keypoints" (share of
    the matched keypoints) and "borrowing_robots" (share of matched detections with any), None
    when nothing matched."""
    k = _num_keypoints(gt)
    kept = borrowed = robots = borrowing = 0
    for _, pred, gt_kps, g, _ in greedy_matches(gt, detections, min_oks):
        if g is None:
            continue
        own = gt_kps[g]
        here = (pred[:, 2] > 0) & (own[:, 2] > 0)
        d_own = np.hypot(*(pred[:, :2] - own[:, :2]).T)
        d_other = np.full(k, np.inf)
        for h, other in enumerate(gt_kps):
            if h != g:
                d_other = np.where(other[:, 2] > 0, np.minimum(d_other, np.hypot(*(pred[:, :2] - other[:, :2]).T)), d_other)
        took = here & (d_other < d_own)
        kept += int(here.sum())
        borrowed += int(took.sum())
        robots += 1
        borrowing += int(took.any())
    return {"borrowed_keypoints": borrowed / kept if kept else None, "borrowing_robots": borrowing / robots if robots else None}


def _in_boxes(pred: np.ndarray, boxes: list[list[float]]) -> bool:
    """Whether the centroid of a (6, 3) prediction's present keypoints lies in one of the boxes."""
    present = pred[:, 2] > 0
    if not present.any() or not boxes:
        return False
    x, y = pred[present, :2].mean(0)
    return any(bx <= x <= bx + bw and by <= y <= by + bh for bx, by, bw, bh in boxes)


def robot_f1(gt: dict, detections: list[dict], min_score: float, min_oks: float = 0.5) -> dict[str, float | None]:
    """Robots as detections at a score threshold: the detections with score >= min_score,
    matched by `greedy_matches` (OKS >= min_oks); unmatched ones on a crowd box count neither
    way, labelled GT robots left unmatched are misses. Out: "precision", "recall", "F1" (None
    where undefined) and "min_score"."""
    tp = fp = 0
    for d, pred, _, g, crowd in greedy_matches(gt, detections, min_oks):
        if d["score"] < min_score:
            continue
        if g is not None:
            tp += 1
        elif not _in_boxes(pred, crowd):
            fp += 1
    labelled = sum(1 for a in gt["annotations"] if not a.get("iscrowd") and a.get("num_keypoints", 0) > 0)
    precision = tp / (tp + fp) if tp + fp else None
    recall = tp / labelled if labelled else None
    f1 = 2 * tp / (2 * tp + fp + labelled - tp) if (tp + fp + labelled) else None
    return {"precision": precision, "recall": recall, "F1": f1, "min_score": float(min_score)}


class PoseEvaluator:
    """Collects GT and decoded robots image by image, then computes keypoint AP once."""

    def __init__(self, min_score: float = 0.0, names=KEYPOINT_NAMES, skeleton=SKELETON) -> None:
        self.min_score = min_score  # the F1 counts the robots scored at least this
        self.category = category(names, skeleton)
        self.images: list[dict] = []
        self.annotations: list[dict] = []
        self.detections: list[dict] = []

    def add(self, width: int, height: int, gt_keypoints: np.ndarray, robots, crowd: np.ndarray | None = None) -> int:
        """One image: GT (R, K, 3) x, y, v, decoded robots, optional (H, W) crowd mask."""
        image_id = len(self.images) + 1
        self.images.append({"id": image_id, "width": int(width), "height": int(height)})
        k = len(self.category["keypoints"])
        for kps in np.asarray(gt_keypoints, dtype=np.float32).reshape(-1, k, 3):
            self.annotations.append(keypoint_annotation(kps, image_id, len(self.annotations) + 1))
        if crowd is not None and np.any(crowd):
            self.annotations.extend(crowd_annotations(crowd, image_id, len(self.annotations) + 1, k))
        self.detections.extend(robot_detections(robots, image_id))
        return image_id

    def ground_truth(self) -> dict:
        return {"images": self.images, "annotations": self.annotations, "categories": [self.category]}

    def result(self, backend: str = "faster") -> dict[str, float | None]:
        """The COCO metrics (METRICS) over all robots, the neighbour-borrowing shares
        (borrowed_keypoints) and precision/recall/F1 of the robots at min_score (robot_f1)."""
        gt = self.ground_truth()
        ap = keypoint_ap(gt, self.detections, backend=backend, source="pose evaluation")
        return ap | borrowed_keypoints(gt, self.detections) | robot_f1(gt, self.detections, self.min_score)
