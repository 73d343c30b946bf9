"""Pictures of an evaluation (`eval --plots DIR`), drawn with matplotlib into PNG files.

In: a detection class's scored predictions (score, matched to a truth object or not) and its
number of truth objects; a confusion matrix (truth rows, predicted columns) and its class
names. Out: PNG files: the precision-recall curve, F1 against the score threshold (with the
best threshold marked), and the confusion matrix normalised per truth row (the counts written
in the cells).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on a robot or a CI machine
    import matplotlib.pyplot as plt

    return plt


def detection_curves(scores, matched, num_gt: int) -> dict[str, np.ndarray]:
    """Predictions best first -> thresholds (their scores), precision, recall and F1 when
    keeping the predictions scored at least each threshold."""
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    score = np.asarray(scores, np.float64)[order]
    tp = np.cumsum(np.asarray(matched, np.float64)[order])
    fp = np.arange(1, len(score) + 1) - tp
    precision = tp / np.maximum(tp + fp, 1)
    recall = tp / max(num_gt, 1)
    f1 = np.where(precision + recall > 0, 2 * precision * recall / np.maximum(precision + recall, 1e-12), 0.0)
    return {"threshold": score, "precision": precision, "recall": recall, "f1": f1}


def plot_detection_class(scores, matched, num_gt: int, name: str, folder: Path, current: float | None = None) -> list[Path]:
    """The PR curve and F1-versus-threshold of one class -> [pr_NAME.png, f1_NAME.png]."""
    plt = _pyplot()
    curves = detection_curves(scores, matched, num_gt)
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)
    pr, f1 = folder / f"pr_{safe}.png", folder / f"f1_{safe}.png"
    fig, ax = plt.subplots(figsize=(5, 4), dpi=100)
    ax.plot(curves["recall"], curves["precision"], color="tab:blue")
    ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="recall", ylabel="precision", title=f"{name}: precision-recall ({num_gt} objects)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(pr)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 4), dpi=100)
    ax.plot(curves["threshold"], curves["f1"], color="tab:green")
    if len(curves["f1"]):
        best = int(np.argmax(curves["f1"]))
        ax.axvline(curves["threshold"][best], color="tab:green", ls=":", label=f"best F1 {curves['f1'][best]:.2f} at {curves['threshold'][best]:.2f}")
    if current is not None:
        ax.axvline(current, color="tab:red", ls="--", label=f"operating point {current:.2f}")
    ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="score threshold", ylabel="F1", title=f"{name}: F1 against the threshold")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(f1)
    plt.close(fig)
    return [pr, f1]


def plot_confusion(matrix: np.ndarray, classes, name: str, folder: Path) -> Path:
    """(K, K) counts, truth rows x predicted columns -> confusion_NAME.png, rows normalised."""
    plt = _pyplot()
    matrix = np.asarray(matrix, np.float64)
    share = matrix / np.maximum(matrix.sum(1, keepdims=True), 1)
    path = folder / f"confusion_{name}.png"
    fig, ax = plt.subplots(figsize=(1.6 * len(classes) + 2, 1.4 * len(classes) + 1.5), dpi=100)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(classes)):
        for j in range(len(classes)):
            ax.text(j, i, f"{share[i, j]:.3f}\n({int(matrix[i, j])})", ha="center", va="center", color="white" if share[i, j] > 0.5 else "black", fontsize=8)
    ax.set(xticks=range(len(classes)), yticks=range(len(classes)), xticklabels=classes, yticklabels=classes, xlabel="predicted", ylabel="truth", title=f"{name}: pixels per truth class")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
