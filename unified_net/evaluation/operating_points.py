"""Operating points chosen on validation data: the decoding thresholds that the checkpoint then
carries in its config, so that `infer`, `eval` and `export` use them without flags.

In: a runner, the checkpoint's task options, labelled samples, the test size. The network runs
once per image; each task the data labels then chooses its options through its `tune` hook
(the sweeps are in tasks/tuning.py: per-class blob thresholds by F1, the pose grouping options
by AP, and for any other task its HeadMeta's threshold-like operating points by its headline
number), decoding the cached outputs again for every trial.
Out: {task: {option: value}} for the tasks the data labels, and the tables of the sweeps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unified_net.core.progress import progress as progress_bar
from unified_net.core.sample import Sample
from unified_net.decode.parser import FrameParser
from unified_net.evaluation.run import evaluate_samples


def choose_operating_points(runner, task_options: dict[str, dict], samples: Sequence[Sample], test_short_side: int, where: str = "validation",
                            progress: bool = False) -> tuple[dict[str, dict], list[str]]:
    """-> ({task: chosen options}, report lines). Tasks the data does not label are left out.
    `progress`: a bar over the network pass, then one per task over its sweep's decodings of
    the cached maps (their number is the task's own: the bar counts them, without a total)."""
    cache: dict[int, dict[str, np.ndarray]] = {}
    baseline = evaluate_samples(runner, task_options, samples, test_short_side, where, cache=cache, progress=progress, desc="tune: network pass")
    chosen: dict[str, dict] = {}
    report: list[str] = []
    for task in FrameParser(task_options).tasks:
        if task.name not in baseline:
            continue

        with progress_bar(f"tune: {task.name} sweep", enabled=progress, unit="decoding") as bar:

            def evaluate(options: dict, name: str = task.name) -> dict:
                """This task's options -> its metrics alone (the other tasks not decoded)."""
                bar.update(1)
                return evaluate_samples(runner, {**task_options, name: options}, samples, test_short_side, where, cache=cache, only=[name])[name]

            chosen[task.name], lines = task.tune(evaluate, task_options[task.name])
        report += [*lines, ""]
    return chosen, report
