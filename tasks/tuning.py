"""Choosing a task's operating points (decoding thresholds) on validation data by sweeping
them over cached network outputs: the strategies a task's `tune` hook uses.

In: `evaluate(options) -> metrics`, which decodes the cached outputs with this task's options
replaced by `options` and returns its evaluator's result, and the current options.
Out: (the chosen options, the table of the sweep as Markdown lines). The sweeps:
- `choose_blob_thresholds` (detection): one blob threshold per class, the one with the best F1;
- `choose_pose_options` (pose): keypoint peak threshold x limb minimum share x limb minimum
  value, the combination with the best keypoint AP; then, at those, the keypoint peaks' NMS
  window with the stride-2 maps fused or not (`fuse_s2`), again by AP (coordinate descent, not
  the full product: each evaluation decodes every image); when another window wins, the
  threshold grid once more at that window (the best thresholds move with it); then the limb
  line score (mean or a low quantile of the samples, `limb_quantile`); last the robots' minimum
  score, by the F1 of robots matched at OKS >= 0.5 (the AP, which ranks all robots, does not
  depend on it: `infer` users see the robots above it);
- `sweep_operating_points` (any task, the default): each threshold-like operating point of the
  task's HeadMeta in turn, by its first headline number.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np

Evaluate = Callable[[dict], dict]  # this task's options -> this task's metrics

BLOB_THRESHOLDS = tuple(round(float(t), 2) for t in np.arange(0.05, 0.951, 0.05))
PEAK_THRESHOLDS = (0.05, 0.1, 0.15, 0.2, 0.3)
LIMB_MIN_SHARES = (0.0, 0.15, 0.3, 0.5, 0.8)
LIMB_MIN_VALUES = (0.0, 0.01, 0.02, 0.05, 0.1)
# NMS windows in cells of the grid the peaks are found on: stride 2 (s2 fused) or stride 4 (s4
# alone). Up to about 45 input px: a robot's weak, broad blobs have several maxima that far apart.
PEAK_NMS_KERNELS = {True: (3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23), False: (3, 5, 7, 9, 11, 13)}
# Line scores of a limb candidate: the mean (None, the paper), or a low quantile of its samples.
LIMB_QUANTILES = (None, 0.25, 0.4, 0.5)
MIN_SCORES = tuple(round(float(t), 2) for t in np.arange(0.0, 0.601, 0.05))


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def choose_blob_thresholds(evaluate: Evaluate, options: dict) -> tuple[dict[str, float], list[str]]:
    """Sweep one shared threshold, read each class's F1 at every value -> the best per class
    (ties: the higher threshold); classes without labelled objects keep their threshold."""
    per_class: dict[str, list[tuple[float, float | None, dict]]] = {c: [] for c in options["classes"]}
    for t in BLOB_THRESHOLDS:
        result = evaluate({**options, "threshold": t})["per_class"]
        for c in per_class:
            per_class[c].append((t, result[c]["F1"], result[c]))
    current = options["threshold"]
    chosen, lines = {}, ["| class | threshold | precision | recall | F1 |", "|---|---|---|---|---|"]
    for c, rows in per_class.items():
        if all(r["tp"] + r["fn"] == 0 for _, _, r in rows):  # nothing of this class in the data
            chosen[c] = float(current.get(c, 0.3)) if isinstance(current, dict) else float(current)
            lines.append(f"| {c} | {chosen[c]:.2f} (kept: no labelled {c}) | - | - | - |")
            continue
        t, f1, r = max(rows, key=lambda row: (row[1] or 0.0, row[0]))
        chosen[c] = t
        lines.append(f"| {c} | {t:.2f} | {_fmt(r['precision'])} | {_fmt(r['recall'])} | {_fmt(f1)} |")
    return chosen, lines


def choose_pose_options(evaluate: Evaluate, options: dict) -> tuple[dict[str, float], list[str]]:
    """Grid over the grouping thresholds at the options' NMS window, then over the window (and
    the stride-2 fusion, where the maps have a stride-2 scale) at the best thresholds, then (if
    they changed) the grid again there, then the limb quantile -> the options with the best AP
    (ties: the first tried);
    then the robot min score with the best F1."""
    best, best_ap, lines = None, -1.0, ["| peak threshold | limb min share | limb min value | peak NMS window | s2 fused | limb quantile | AP | AP50 | AR |", "|---|---|---|---|---|---|---|---|---|"]

    tried: set[tuple] = set()

    def trial_of(trial: dict) -> None:
        nonlocal best, best_ap
        trial = {"limb_quantile": options.get("limb_quantile"), **trial}  # one key per decoding, whatever the caller left out
        key = tuple(sorted(trial.items()))
        if key in tried:
            return
        tried.add(key)
        result = evaluate({**options, **trial})
        ap = result["AP"] if result["AP"] is not None else -1.0
        cells = " | ".join(str(trial[k]) for k in ("peak_threshold", "limb_min_share", "limb_min_value", "peak_nms_kernel", "fuse_s2", "limb_quantile"))
        lines.append(f"| {cells} | {_fmt(result['AP'])} | {_fmt(result['AP50'])} | {_fmt(result['AR'])} |")
        if ap > best_ap:
            best, best_ap = trial, ap

    def grid_at(window: dict) -> None:
        for peak, share, value in itertools.product(PEAK_THRESHOLDS, LIMB_MIN_SHARES, LIMB_MIN_VALUES):
            trial_of({"peak_threshold": peak, "limb_min_share": share, "limb_min_value": value, **window})

    start = {"peak_nms_kernel": options.get("peak_nms_kernel", 3), "fuse_s2": options.get("fuse_s2", True)}
    grid_at(start)
    if best is None:  # no AP anywhere: nothing to refine
        return best, lines
    thresholds = {k: v for k, v in best.items() if k not in start}
    multi_scale = options.get("multi_scale", True)  # without stride-2 maps, fuse_s2 changes nothing
    for fuse in (True, False) if multi_scale else (start["fuse_s2"],):
        for k in PEAK_NMS_KERNELS[fuse and multi_scale]:
            trial_of({**thresholds, "peak_nms_kernel": k, "fuse_s2": fuse})
    window = {k: best[k] for k in start}
    if window != start:
        grid_at(window)
    for q in LIMB_QUANTILES:  # the line score, at the best thresholds and window
        trial_of({**best, "limb_quantile": q})
    lines += ["", "| robot min score | precision | recall | F1 |", "|---|---|---|---|"]
    rows = []
    for t in MIN_SCORES:
        r = evaluate({**options, **best, "min_score": t})
        rows.append((t, r["F1"]))
        lines.append(f"| {t:.2f} | {_fmt(r['precision'])} | {_fmt(r['recall'])} | {_fmt(r['F1'])} |")
    t, f1 = max(rows, key=lambda row: (row[1] or 0.0, row[0]))  # ties: the higher threshold
    return {**best, "min_score": t if f1 is not None else float(options.get("min_score", 0.0))}, lines


GENERIC_GRID = tuple(round(float(t), 2) for t in np.arange(0.05, 0.951, 0.05))


def sweep_operating_points(evaluate: Evaluate, options: dict, points: tuple[tuple[str, Any], ...], headline: Callable[[dict], dict]) -> tuple[dict[str, Any], list[str]]:
    """The default for a task without a sweep of its own: each operating point of its HeadMeta
    whose value is a number in [0, 1] (a threshold) swept over GENERIC_GRID in turn, at the best
    values so far, keeping the one with the best first headline number (ties: the higher)."""
    chosen: dict[str, Any] = {}
    lines = ["| option | value | headline |", "|---|---|---|"]
    for name, value in points:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            continue
        rows = []
        for t in GENERIC_GRID:
            numbers = headline(evaluate({**options, **chosen, name: t}))
            score = next(iter(numbers.values()), None)
            rows.append((score if score is not None else -1.0, t))
            lines.append(f"| {name} | {t:.2f} | {_fmt(score)} |")
        best, t = max(rows)
        chosen[name] = t if best >= 0 else value
    return chosen, lines


