"""Evaluate a checkpoint on labelled data: images -> network -> parser -> metrics.

In: a checkpoint path and dataset sources (`SourceConfig`s; None = the validation sources of
the checkpoint's config). Each image is letterboxed at the test size (short side
cfg.model.input.test_short_side, as in the paper), run through the torch runner and parsed.
Out: {"robot_pose": {AP, AP50, ...}, "ball_goal": {precision, recall, F1, box_AP50,
per_class}, "field_lines": {IoU, mIoU, pixel_accuracy}, "num_images": N} with fractions in
[0, 1], only for the tasks that both the checkpoint predicts and the data labels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from tasks.base import Task
from unified_net.core import registry
from unified_net.core.config import SourceConfig
from unified_net.core.preprocess import Letterbox, prepare
from unified_net.core.progress import progress as progress_bar
from unified_net.core.sample import Sample
from unified_net.data.sources import load_source
from unified_net.decode.parser import FrameParser
from unified_net.metrics import EvaluationError
from unified_net.metrics.people import PeopleEvaluator, load_people, people_report
from unified_net.runtime.runners import load_runner
from unified_net.runtime.tta import TtaOptions, TtaRunner


def tasks_to_evaluate(parser: FrameParser, samples: Sequence[Sample], where: str, only: Sequence[str] | None = None) -> list[Task]:
    """The parser's tasks that at least one sample labels (restricted to `only`). None left is
    an EvaluationError that says what the data labels."""
    chosen = [t for t in parser.tasks if (only is None or t.name in only) and any(t.is_labelled(s) for s in samples)]
    if chosen:
        return chosen
    labels = sorted({name for s in samples for name, label in s.labels.items() if getattr(label, "labelled", True)})  # boxes labelling no class: none
    if not labels:
        raise EvaluationError(f"{where}: the data carries no labels (no boxes, keypoints, masks or points)")
    reads = ", ".join(f"{t.name} reads {'/'.join(t.reads()) or 'nothing'}" for t in parser.tasks)
    raise EvaluationError(f"{where}: the data labels {' and '.join(labels)}, which none of the checkpoint's tasks learns from ({reads})")


def evaluate_samples(
    runner: Callable[[np.ndarray], dict[str, np.ndarray]],
    task_options: dict[str, dict],
    samples: Sequence[Sample],
    test_short_side: int = 384,
    where: str = "evaluation",
    progress: bool = False,
    cache: dict[int, tuple[dict[str, np.ndarray], Letterbox]] | None = None,
    only: Sequence[str] | None = None,
    desc: str = "eval",
    evaluators_out: dict | None = None,
    people: PeopleEvaluator | None = None,
) -> dict:
    """Run `runner` (batch (1, 3, H, W) -> raw maps) on every sample and compute the metrics.
    Usable from training with an in-memory model wrapped in a TorchRunner. `cache` (sample
    index -> raw maps and letterbox) keeps the network's outputs, so that decoding options can be swept
    without running the network again; `only` restricts the evaluation to some tasks.
    `progress`: a bar named `desc` over the samples (plain lines in a log: core.progress).
    `people`: also count the false robots on the people of its images, in the frames decoded at
    the tasks' own operating points (what `infer` shows), under result["people"]."""
    if not samples:
        raise EvaluationError(f"{where}: no images to evaluate")
    tasks = tasks_to_evaluate(FrameParser(task_options), samples, where, only)
    parser = FrameParser({t.name: t.evaluation_options() for t in tasks})
    evaluators = {t.name: t.evaluator() for t in tasks}
    if evaluators_out is not None:  # the caller reads them afterwards (eval --plots)
        evaluators_out.update(evaluators)
    # Every task of the model, labelled here or not: a pose on a person is a false robot on KidSize frames too.
    shown = FrameParser(task_options) if people is not None else None
    counted = 0
    with progress_bar(desc, total=len(samples), enabled=progress, unit="img", leave=False) as bar:
        for index, sample in enumerate(samples):
            bar.update(1)
            wanted = [t.name for t in parser.tasks if t.is_labelled(sample)]
            if not wanted and not (people is not None and people.wants(sample)):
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
            for name in wanted:
                evaluators[name].add(sample, frame, lb)
            if shown is not None and people.wants(sample):
                people.add(sample, shown.parse(outputs, [lb], image_ids=[sample.image_id])[0])
    result: dict = {name: e.result() for name, e in evaluators.items()}
    result["num_images"] = counted
    if people is not None:
        result["people"] = people.result()
    return result


def _result_tasks(result: dict, task_options: dict[str, dict] | None) -> list[Task]:
    """The tasks of a result's entries (default options where none are given)."""
    options = task_options or {}
    return FrameParser({name: options.get(name, {}) for name in result if name in options or name in registry.task_types()}).tasks


def headline_numbers(result: dict, task_options: dict[str, dict] | None = None) -> dict[str, float]:
    """An evaluation result -> each task's headline numbers (e.g. pose AP, detection F1, IoU
    per class), for comparisons such as INT8 against FP32."""
    out: dict[str, float] = {}
    for task in _result_tasks(result, task_options):
        out.update(task.headline(result[task.name]))
    return out


def load_samples(sources: Sequence[SourceConfig], images_dir: str | None = None, progress: bool = True, limit: int | None = None) -> list[Sample]:
    """Sources -> their samples, in order. `images_dir` fills in sources without an image
    folder; `limit` caps the total (passed down so that the loaders decode no more)."""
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
    tta: TtaOptions | None = None,
    plots: Path | None = None,
    people: str | Path | None = None,
) -> dict:
    """Checkpoint + data -> metrics dict (see the module docstring); `short_side` replaces the
    checkpoint's test size (to choose the inference size); `tta` averages the network's maps
    over mirrored / rescaled passes (runtime.tta; None: the real-time single pass). With
    `plots` (a folder), each task's `plot` hook draws its curves there from a second decoding of
    the same network outputs (its `plot_options`); the files are listed under "plots". `people`:
    a people file (metrics.people) whose images are counted for false robots on people."""
    runner, cfg, test_short_side = load_runner(checkpoint_path, "torch", threads)
    if tta is not None and tta.enabled:
        runner = TtaRunner.from_tasks(runner, cfg.tasks, tta)
    sources = sources if sources is not None else validation_sources(cfg, checkpoint_path)
    samples = load_samples(sources, images_dir, progress, limit)
    where = ", ".join(s.path for s in sources)
    if short_side is not None and short_side <= 0:
        raise EvaluationError(f"--short-side {short_side}: must be a positive number of pixels")
    cache: dict | None = {} if plots is not None else None
    counter = PeopleEvaluator(load_people(people)) if people is not None else None
    if counter is not None and not any(counter.wants(s) for s in samples):
        names = sorted({s.source for s in samples})
        raise EvaluationError(f"{people}: none of its images is among the evaluated ones (sources {', '.join(names)}; the file names sources {', '.join(sorted({k[0] for k in counter.people}))})")
    result = evaluate_samples(runner, cfg.tasks, samples, short_side or test_short_side, where, progress, cache=cache, people=counter)
    if plots is not None:
        result["plots"] = [str(p) for p in draw_plots(runner, cfg.tasks, samples, short_side or test_short_side, where, cache, Path(plots))]
    return result


def draw_plots(runner, task_options: dict[str, dict], samples, short_side: int, where: str, cache: dict, folder: Path) -> list[Path]:
    """Each task's plots from the cached network outputs decoded with its plot_options."""
    folder.mkdir(parents=True, exist_ok=True)
    tasks = FrameParser(task_options).tasks
    options = {t.name: t.plot_options() for t in tasks}
    options = {name: o for name, o in options.items() if o is not None}
    if not options:
        return []
    evaluators: dict = {}
    evaluate_samples(runner, options, samples, short_side, where, cache=cache, evaluators_out=evaluators)
    return [path for t in tasks if t.name in evaluators for path in t.plot(evaluators[t.name], folder)]


def format_report(result: dict, task_options: dict[str, dict] | None = None) -> str:
    """The metrics as text: the number of images, then each task's lines (pose as the paper's
    Table 2 row, percent)."""
    lines = [f"images evaluated: {result.get('num_images', 0)}"]
    for task in _result_tasks(result, task_options):
        lines += task.report_lines(result[task.name])
    if "people" in result:
        lines += people_report(result["people"])
    return "\n".join(lines)
