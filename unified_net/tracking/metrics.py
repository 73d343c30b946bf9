"""Tracking scored against a synthetic match's identities (motmetrics: CLEAR MOT and IDF1).

In: per frame and class the truth as (identity, (x, y)) and the hypotheses as (track id,
(x, y)), image pixels at the same anchor (ball: box centre; robot: bottom centre). A truth
object and a hypothesis match within `max_distance` pixels. A truth object whose identity is
None is don't-care (KITTI's rule for objects cut by the image border: a robot with more than
DONT_CARE_TRUNCATION of its extent outside the image): a hypothesis on it is neither a hit nor
a false positive, and missing it costs nothing. Out per class: MOTA, MOTP (mean matched
distance, px), IDF1, ID switches, the frames, objects, misses and false positives.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

Points = list[tuple[int | None, tuple[float, float]]]
# KITTI counts objects up to this truncation ("hard"); a robot cut further by the image border
# shows a sliver (down to a few pixels) whose visible box centre no detector can place.
DONT_CARE_TRUNCATION = 0.5


def anchor(cls: str, box) -> tuple[float, float]:
    """A truth box's anchor as the blob head places it: the ball's centre, else the bottom centre."""
    x1, y1, x2, y2 = box
    return ((x1 + x2) / 2, (y1 + y2) / 2) if cls == "ball" else ((x1 + x2) / 2, y2)


def read_truth(path: str | Path, topic: str = "/ground_truth") -> dict[int, dict[str, Points]]:
    """A synthetic match recording's ground truth -> {stamp_ns: {class: [(id, anchor)]}}, with id
    None for a robot truncated beyond DONT_CARE_TRUNCATION (recordings written before
    `truncated` was recorded count every robot). ValueError naming the file when it has no ground truth with identities (render it again
    with `unified-net synth --match`: recordings of earlier versions carry no `id`)."""
    from mcap.reader import make_reader

    truth: dict[int, dict[str, Points]] = {}
    with open(path, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=[topic]):
            gt = json.loads(message.data)
            stamp = int(gt["stamp"]["sec"]) * 1_000_000_000 + int(gt["stamp"]["nanosec"])
            objects: dict[str, Points] = {}
            for entry in [*gt.get("detections", []), *gt.get("robots", [])]:
                if "id" in entry:
                    identity = None if entry.get("truncated", 0.0) > DONT_CARE_TRUNCATION else int(entry["id"])
                    objects.setdefault(entry["class"], []).append((identity, anchor(entry["class"], entry["box"])))
                elif entry["class"] in ("ball", "robot"):
                    raise ValueError(f"{path}: the ground truth on {topic} carries no identities (written by an earlier version); render the match again with `unified-net synth --match`")
            truth[stamp] = objects
    if not truth:
        raise ValueError(f"{path}: no ground truth on {topic} (not a recording written by `unified-net synth --match`)")
    return truth


def accumulate(frames: Iterable[tuple[dict[str, Points], dict[str, Points]]], classes=("ball", "robot"), max_distance: float = 20.0) -> dict:
    """(truth, hypotheses) per frame, in time order -> a motmetrics accumulator per class (a
    truth object and a hypothesis match within `max_distance` pixels; don't-care truth removed
    with the hypotheses on it, see without_dont_care)."""
    import motmetrics as mm

    accumulators = {cls: mm.MOTAccumulator(auto_id=True) for cls in classes}
    for truth, hypotheses in frames:
        for cls, acc in accumulators.items():
            gt, hyp = without_dont_care(truth.get(cls, []), hypotheses.get(cls, []), max_distance)
            gt_xy = np.array([p for _, p in gt], np.float64).reshape(-1, 2)
            hyp_xy = np.array([p for _, p in hyp], np.float64).reshape(-1, 2)
            distances = mm.distances.norm2squared_matrix(gt_xy, hyp_xy, max_d2=max_distance**2)
            acc.update([i for i, _ in gt], [i for i, _ in hyp], np.sqrt(distances))
    return accumulators


def without_dont_care(truth: Points, hypotheses: Points, max_distance: float) -> tuple[Points, Points]:
    """One frame's truth and hypotheses of a class -> both without the don't-care truth (id None)
    and the hypotheses that a one-to-one assignment within max_distance over all the truth
    (scipy's linear_sum_assignment, as MOTChallenge's pre-processing for its distractors) gives
    to a don't-care object."""
    if all(i is not None for i, _ in truth):
        return truth, hypotheses
    kept = [t for t in truth if t[0] is not None]
    if hypotheses:
        from scipy.optimize import linear_sum_assignment

        gt_xy = np.array([p for _, p in truth], np.float64).reshape(-1, 2)
        hyp_xy = np.array([p for _, p in hypotheses], np.float64).reshape(-1, 2)
        d = np.linalg.norm(gt_xy[:, None] - hyp_xy[None], axis=2)
        rows, cols = linear_sum_assignment(np.where(d <= max_distance, d, 1e9))
        dropped = {c for r, c in zip(rows, cols) if d[r, c] <= max_distance and truth[r][0] is None}
        hypotheses = [h for k, h in enumerate(hypotheses) if k not in dropped]
    return kept, hypotheses


def summarise(accumulators: list[dict]) -> dict[str, dict]:
    """One accumulator dict per recording (accumulate) -> per class MOTA, MOTP, IDF1, ID switches
    and the counts, over all the recordings together (motmetrics' overall: identities stay
    apart between recordings)."""
    import motmetrics as mm

    names = ["mota", "motp", "idf1", "num_switches", "num_frames", "num_objects", "num_misses", "num_false_positives"]
    host = mm.metrics.create()
    out = {}
    for cls in accumulators[0]:
        accs = [a[cls] for a in accumulators]
        table = host.compute_many(accs, metrics=names, names=[str(i) for i in range(len(accs))], generate_overall=len(accs) > 1)
        row = table.iloc[-1]  # the single recording's row, or OVERALL
        out[cls] = {
            "MOTA": _number(row["mota"]), "MOTP_px": _number(row["motp"]), "IDF1": _number(row["idf1"]),
            "id_switches": int(row["num_switches"]), "frames": int(row["num_frames"]), "objects": int(row["num_objects"]),
            "misses": int(row["num_misses"]), "false_positives": int(row["num_false_positives"]),
        }
    return out


def mot_metrics(frames: Iterable[tuple[dict[str, Points], dict[str, Points]]], classes=("ball", "robot"), max_distance: float = 20.0) -> dict[str, dict]:
    """(truth, hypotheses) per frame, in time order -> per class MOTA, MOTP, IDF1, ID switches."""
    return summarise([accumulate(frames, classes, max_distance)])


def _number(value) -> float | None:
    value = float(value)
    return None if not np.isfinite(value) else value


def tracks_of_lines(jsonl: str | Path, truth: dict[int, dict[str, Points]], classes=("ball", "robot"), max_distance: float = 20.0) -> tuple[dict, dict]:
    """infer's JSON lines of a recording (tracked detections: `track_id`, `x`, `y`) scored
    against its truth (read_truth), frame by frame by stamp -> (summarise's result plus the
    frames of the truth that no line covers, the accumulators for pooling recordings)."""
    hyp: dict[int, dict[str, Points]] = {}
    for line in Path(jsonl).read_text().splitlines():
        d = json.loads(line)
        objects: dict[str, Points] = {}
        for det in d.get("detections", []):
            if det["class"] in classes and "track_id" in det:
                objects.setdefault(det["class"], []).append((int(det["track_id"]), (float(det["x"]), float(det["y"]))))
        hyp[int(d["stamp_ns"])] = objects
    stamps = sorted(truth)
    accumulators = accumulate(((truth[t], hyp.get(t, {})) for t in stamps), classes, max_distance)
    result = summarise([accumulators])
    result["frames_without_results"] = sum(1 for t in stamps if t not in hyp)
    return result, accumulators


def track_report(result: dict) -> list[str]:
    """mot_metrics' result -> report lines (per cent)."""

    def pct(v):
        return "  n/a" if v is None else f"{100 * v:5.1f}"

    lines = []
    for cls, m in result.items():
        if isinstance(m, dict):
            lines.append(f"  {cls:<6} MOTA {pct(m['MOTA'])}  IDF1 {pct(m['IDF1'])}  ID switches {m['id_switches']}  "
                         f"(objects {m['objects']}, misses {m['misses']}, false {m['false_positives']}, MOTP {m['MOTP_px'] or 0:.1f} px)")
    return lines
