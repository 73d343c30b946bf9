"""What every task provides: options, a head, target encoding, a masked loss, its output
contract (`HeadMeta`), decoding, and the hooks that evaluation needs.

A task binds a name, its classes, a head (heads/), the head's codec and a loss weight.
Targets are numpy arrays per sample (collated to tensors); losses are dicts of named
scalars, each normalised by the task's own weight sum so unlabelled samples count zero.
Decoding turns one image's maps into the task's own result object (core.results: `Detections`,
`RobotPoses`, `Segmentation`, or a type of the plugin's own with `json_keys()` and `to_json()`),
kept per task instance in `Frame.results`, so the parser, evaluation and the writers loop over
tasks and a new task touches its own package only.
"""

from __future__ import annotations

import copy
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from heads.folding import depthwise_head_bns
from heads.meta import HeadMeta
from tasks.tuning import sweep_operating_points
from unified_net.core.preprocess import Letterbox
from unified_net.core.results import Frame
from unified_net.core.sample import Sample


class TaskOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    weight: float = Field(1.0, ge=0, allow_inf_nan=False)  # the task's weight in the total loss


class TaskEvaluator(Protocol):
    """Accumulates one task's metrics over a data set."""

    def add(self, sample: Sample, frame: Frame, lb: Letterbox) -> None: ...

    def result(self) -> dict: ...


class Task:
    Options: ClassVar[type[TaskOptions]] = TaskOptions

    def __init__(self, name: str, options: dict[str, Any] | TaskOptions):
        self.name = name
        self.opts = options if isinstance(options, TaskOptions) else self.Options.model_validate(options)

    def build_head(self, in_channels: int, feature_channels: dict[str, int], planes: int) -> nn.Module:
        raise NotImplementedError

    def encode(self, sample: Sample, hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """One augmented sample on an (H, W) canvas -> this task's targets (numpy)."""
        raise NotImplementedError

    def loss(self, outputs: dict[str, torch.Tensor], targets: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Raw maps of this task (keys without the task prefix) + collated targets ->
        named loss terms; their sum is the task loss."""
        raise NotImplementedError

    def inference_head(self, head: nn.Module) -> nn.Module | None:
        """The trained head as inference runs it when the decoding reads less than it computes
        (a new module: `head` itself is left as it is), else None (the default)."""
        return None

    def export_head(self, head: nn.Module) -> nn.Module:
        """The trained head as the exported graph runs it: a new module with the same outputs (to
        float rounding) that ONNX Runtime runs faster (heads.folding). Default: a copy with every
        BN -> ReLU -> conv block's BN as a 1x1 depthwise conv."""
        return depthwise_head_bns(copy.deepcopy(head))

    def head_meta(self) -> HeadMeta:
        """The head's output contract: maps, vocabulary, operating points."""
        raise NotImplementedError

    def metadata(self) -> dict[str, Any]:
        """Names that export metadata and viewers need (classes, keypoints, skeleton)."""
        return self.head_meta().to_json()

    def decode(self, maps: dict[str, np.ndarray], lb: Letterbox) -> Any:
        """One image's maps of this task (keys without the task prefix, no batch axis) -> this
        task's result in original pixels (e.g. `Detections`), stored as Frame.results[name];
        a ValueError means maps that do not fit the task."""
        raise NotImplementedError

    def reads(self) -> dict[str, frozenset[str] | None]:
        """The Sample labels this task learns from: label name -> the classes it reads there
        (None: the label as a whole). Loaded sources are checked against the configured tasks'
        `reads`, so a class no task reads is named, not dropped in silence."""
        return {}

    def is_labelled(self, sample: Sample) -> bool:
        """Whether the sample carries this task's labels (evaluation counts it)."""
        raise NotImplementedError

    def evaluation_options(self) -> dict[str, Any]:
        """The options evaluation decodes with (default: the task's own)."""
        return self.opts.model_dump()

    def evaluator(self) -> TaskEvaluator:
        raise NotImplementedError

    def tune(self, evaluate: Callable[[dict], dict], options: dict) -> tuple[dict[str, Any], list[str]]:
        """Operating points chosen on validation data (`unified-net tune`): `evaluate(options)`
        decodes the cached outputs with this task's options replaced and returns its metrics
        (`evaluator().result()`); `options` are the current ones (with `type`). -> (the options
        to store, report lines: a title, then a Markdown table). Default: each threshold-like
        operating point of head_meta() swept in turn by the first headline number."""
        chosen, lines = sweep_operating_points(evaluate, options, self.head_meta().operating_points, self.headline)
        return chosen, [f"{self.name}: operating points {', '.join(chosen) or '(none to sweep)'} (best first headline number)", *lines]

    def track_options(self) -> dict[str, Any] | None:
        """The options to decode with when the results are tracked across frames, or None (the
        task's own): a task whose detections a tracker follows may decode weaker candidates
        here (lower thresholds), which `weak` tells apart."""
        return None

    def weak(self, item: Any) -> bool:
        """True for a result item that only `track_options` decodes (below the task's operating
        point): the tracker keeps it where it continues a track, and drops it otherwise."""
        return False

    def plot_options(self) -> dict[str, Any] | None:
        """The options `eval --plots` decodes with to draw this task's curves (e.g. its
        thresholds lowered, so that a curve reaches below the operating point), or None: no
        plots (the default)."""
        return None

    def plot(self, evaluator: TaskEvaluator, folder: Path) -> list[Path]:
        """PNG files of this task's evaluation (its `evaluator()` after the plot pass) in `folder`."""
        return []

    def report_lines(self, result: dict) -> list[str]:
        """This task's metrics (`evaluator().result()`) as lines of text for `eval`."""
        return [f"{self.name}: {result}"]

    def headline(self, result: dict) -> dict[str, float]:
        """The few numbers that stand for the task (e.g. {"pose AP": 0.36}), for comparisons
        such as FP32 against INT8; None values are left out."""
        return {}


def unread_labels(samples: Iterable[Sample], tasks: Iterable[Task]) -> Counter:
    """(label name, class or None) -> how many objects of it (or samples, for a label without
    classes) no configured task reads."""
    wanted: dict[str, set | None] = {}
    for task in tasks:
        for name, classes in task.reads().items():
            known = wanted.get(name, set())
            wanted[name] = None if classes is None or known is None else known | set(classes)
    unread: Counter = Counter()
    for sample in samples:
        for name, label in sample.labels.items():
            if name not in wanted:
                unread[(name, None)] += 1
            elif wanted[name] is not None:
                unread.update((name, c) for c in getattr(label, "classes", ()) if c not in wanted[name])
    return unread


def describe_unread(source: str, unread: Counter) -> str:
    """One warning line for `unread_labels`' counts of one source."""
    parts = [f"label {name!r} ({n} samples)" if cls is None else f"{name} class {cls!r} ({n})" for (name, cls), n in sorted(unread.items(), key=str)]
    return f"source {source}: no configured task reads " + ", ".join(parts) + " (a task's `classes` / `labels` options choose what it reads)"
