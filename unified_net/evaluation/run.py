"""Evaluate a checkpoint on labelled data: images -> network -> parser -> metrics.

In: a checkpoint path and dataset sources (`SourceConfig`s; None = the validation sources of
the checkpoint's config). Each image is letterboxed at the test size (short side
cfg.model.input.test_short_side, as in the paper), run through the torch runner and parsed.
Out: {"robot_pose": {AP, AP50, ...}, "ball_goal": {precision, recall, F1, box_AP50,
per_class}, "field_lines": {IoU, mIoU, pixel_accuracy}, "num_images": N} with fractions in
[0, 1], only for the tasks that both the checkpoint predicts and the data labels.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import numpy as np
from tqdm import tqdm

from unified_net.config import SourceConfig
from unified_net.data.sample import Sample
from unified_net.evaluation import EvaluationError
from unified_net.evaluation.coco_pose import METRICS, PoseEvaluator
from unified_net.evaluation.detection import DetectionEvaluator
from unified_net.evaluation.segmentation import ConfusionMatrix
from unified_net.parser import FrameParser
from unified_net.preprocess import Letterbox, prepare
from unified_net.vocab import SEGMENTATION_CLASSES

log = logging.getLogger(__name__)

LABEL_CHECKS: dict[str, Callable[[Sample], bool]] = {
    "robot_pose": Sample.has_pose,
    "ball_goal": Sample.has_detection,
    "field_lines": Sample.has_segmentation,
}


def tasks_to_evaluate(checkpoint_tasks: Sequence[str], samples: Sequence[Sample], where: str) -> list[str]:
    """Tasks that the checkpoint predicts and at least one sample labels. A labelled task the
    checkpoint lacks is reported; none left is an EvaluationError."""
    labelled = [t for t, has in LABEL_CHECKS.items() if any(has(s) for s in samples)]
    if not labelled:
        raise EvaluationError(f"{where}: the data carries no pose, detection or segmentation labels")
    chosen = [t for t in labelled if t in checkpoint_tasks]
    missing = [t for t in labelled if t not in checkpoint_tasks]
    if not chosen:
        raise EvaluationError(
            f"{where}: the checkpoint has no {' or '.join(missing)} task, the only task(s) the data labels "
            f"(checkpoint tasks: {', '.join(checkpoint_tasks)})"
        )
    for t in missing:
        log.warning("%s: the data labels %s but the checkpoint has no such task; not evaluated", where, t)
    return chosen


def evaluate_samples(
    runner: Callable[[np.ndarray], dict[str, np.ndarray]],
    task_options: dict[str, dict],
    samples: Sequence[Sample],
    test_short_side: int = 384,
    where: str = "evaluation",
    progress: bool = False,
    cache: dict[int, tuple[dict[str, np.ndarray], Letterbox]] | None = None,
    only: Sequence[str] | None = None,
) -> dict:
    """Run `runner` (batch (1, 3, H, W) -> raw maps) on every sample and compute the metrics.
    Usable from training with an in-memory model wrapped in a TorchRunner. `cache` (sample
    index -> raw maps and letterbox) keeps the network's outputs, so that decoding options can be swept
    without running the network again; `only` restricts the evaluation to some tasks."""
    if not samples:
        raise EvaluationError(f"{where}: no images to evaluate")
    tasks = [t for t in tasks_to_evaluate(list(task_options), samples, where) if only is None or t in only]
    parser = FrameParser({t: task_options[t] for t in tasks})
    pose = PoseEvaluator() if "robot_pose" in tasks else None
    det_opts = task_options.get("ball_goal", {})
    det = DetectionEvaluator(det_opts.get("classes", [])) if "ball_goal" in tasks else None
    seg_classes = list(task_options.get("field_lines", {}).get("classes", SEGMENTATION_CLASSES))
    seg = ConfusionMatrix(len(SEGMENTATION_CLASSES)) if "field_lines" in tasks else None
    counted = 0
    for index, sample in enumerate(tqdm(samples, desc="eval", disable=not progress, dynamic_ncols=True)):
        wanted = [t for t in tasks if LABEL_CHECKS[t](sample)]
        if not wanted:
            continue
        if cache is not None and index in cache:
            outputs, lb = cache[index]  # a sweep over decoding options: no network, no resize
        else:
            batch, lb = prepare(sample.image, short_side=test_short_side)
            outputs = runner(batch)
            if cache is not None:
                cache[index] = (outputs, lb)
        (frame,) = parser.parse(outputs, [lb], image_ids=[sample.image_id])
        counted += 1
        if pose is not None and "robot_pose" in wanted:
            crowd = None if sample.valid is None else (sample.valid == 0)
            pose.add(sample.width, sample.height, sample.keypoints, frame.robots, crowd)
        if det is not None and "ball_goal" in wanted:
            boxes = np.zeros((0, 4), np.float32) if sample.boxes is None else sample.boxes
            # The match distance is set in network-input pixels: compare at the same scale.
            det.add(frame.detections, boxes, sample.box_classes or [], sample.det_labelled, det_opts.get("match_distance", 10.0) / lb.scale)
        if seg is not None and "field_lines" in wanted:
            seg.add(frame.segmentation, sample.seg)
    result: dict = {}
    if pose is not None:
        result["robot_pose"] = pose.result()
    if det is not None:
        result["ball_goal"] = det.result()
    if seg is not None:
        # Frame.segmentation holds vocab ids; report the task's classes in vocab order.
        full = seg.result(list(SEGMENTATION_CLASSES))
        full["IoU"] = {c: full["IoU"][c] for c in seg_classes}
        result["field_lines"] = full
    result["num_images"] = counted
    return result


def load_samples(sources: Sequence[SourceConfig], images_dir: str | None = None, progress: bool = True, limit: int | None = None) -> list[Sample]:
    """Sources -> their samples, in order. `images_dir` fills in sources without an image
    folder; `limit` caps the total (passed down so that the loaders decode no more)."""
    from unified_net.data.sources import load_source

    samples: list[Sample] = []
    for src in sources:
        left = None if limit is None else limit - len(samples)
        if left is not None and left <= 0:
            break
        update: dict = {}
        if images_dir is not None and src.images is None:
            update["images"] = images_dir
        if left is not None:
            update["limit"] = left if src.limit is None else min(src.limit, left)
        samples.extend(load_source(src.model_copy(update=update), progress=progress))
    return samples


def validation_sources(cfg, checkpoint_path: str) -> list[SourceConfig]:
    """The checkpoint config's data.val sources (the default data of eval and tune)."""
    if not cfg.data.val:
        raise EvaluationError(f"{checkpoint_path}: its config names no validation sources (data.val); pass --data KIND:PATH")
    return list(cfg.data.val)


def evaluate(
    checkpoint_path: str,
    sources: list[SourceConfig] | None = None,
    images_dir: str | None = None,
    limit: int | None = None,
    progress: bool = True,
    threads: int | None = None,
    short_side: int | None = None,
) -> dict:
    """Checkpoint + data -> metrics dict (see the module docstring); `short_side` replaces the
    checkpoint's test size (to choose the inference size)."""
    from unified_net.checkpoint import load_model
    from unified_net.runners import TorchRunner

    model, cfg = load_model(checkpoint_path)
    sources = sources if sources is not None else validation_sources(cfg, checkpoint_path)
    samples = load_samples(sources, images_dir, progress, limit)
    where = ", ".join(s.path for s in sources)
    if short_side is not None and short_side <= 0:
        raise EvaluationError(f"--short-side {short_side}: must be a positive number of pixels")
    return evaluate_samples(TorchRunner(model, threads=threads), cfg.tasks, samples, short_side or cfg.model.input.test_short_side, where, progress)


def _pct(value: float | None) -> str:
    return "  -  " if value is None else f"{100 * value:5.1f}"


def format_report(result: dict) -> str:
    """The metrics as text: pose as the paper's Table 2 row (percent), then detection and
    segmentation lines."""
    lines = [f"images evaluated: {result.get('num_images', 0)}"]
    if "robot_pose" in result:
        pose = result["robot_pose"]
        lines.append("robot pose (COCO keypoint AP, OKS sigma 0.4, maxDets 20):")
        lines.append("  " + " ".join(f"{m:>5}" for m in METRICS))
        lines.append("  " + " ".join(_pct(pose[m]) for m in METRICS))
    if "ball_goal" in result:
        det = result["ball_goal"]
        lines.append(f"detection: precision {_pct(det['precision'])}  recall {_pct(det['recall'])}  F1 {_pct(det['F1'])}  box AP50 {_pct(det['box_AP50'])}")
        for cls, m in det["per_class"].items():
            lines.append(f"  {cls:<9} precision {_pct(m['precision'])}  recall {_pct(m['recall'])}  F1 {_pct(m['F1'])}  box AP50 {_pct(m['box_AP50'])}  (tp {m['tp']}, fp {m['fp']}, fn {m['fn']})")
    if "field_lines" in result:
        seg = result["field_lines"]
        ious = "  ".join(f"{c} {_pct(v)}" for c, v in seg["IoU"].items())
        lines.append(f"segmentation IoU: {ious}  mIoU {_pct(seg['mIoU'])}  pixel accuracy {_pct(seg['pixel_accuracy'])}")
    return "\n".join(lines)
