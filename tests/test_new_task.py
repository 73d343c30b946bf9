"""Pluggable heads: a task defined here, outside the package (penalty-mark blobs, reusing the
blob head and codec), registered through an entry point as a plugin package does, goes through training, the parser,
eval, `infer` with JSON lines and a rerun recording. No file of the package is edited."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
import yaml
from pydantic import Field
from test_rerun_log import read_rrd
from toy_data import make_toy_samples

from heads.blob import BlobCodec, BlobHead
from heads.common import focal_loss, masked_mean
from heads.meta import HeadMeta, MapSpec
from tasks.ball_goal import BlobEvaluator, detection_report
from tasks.base import Task, TaskOptions
from tasks.tuning import GENERIC_GRID
from unified_net.cli.main import main
from unified_net.core.config import validate_tree
from unified_net.core.preprocess import prepare
from unified_net.core.results import Detections
from unified_net.decode.parser import FrameParser
from unified_net.evaluation.operating_points import choose_operating_points
from unified_net.evaluation.run import evaluate_samples, format_report, headline_numbers
from unified_net.model.checkpoint import load_model
from unified_net.runtime.runners import TorchRunner
from unified_net.training.trainer import Trainer

MARK = "penalty_mark"


class PenaltyMarkOptions(TaskOptions):
    threshold: float = Field(0.3, ge=0, le=1)
    sigma: float = Field(2.0, gt=0)


class PenaltyMarkTask(Task):
    """One class of centre-anchored blobs on the field."""

    Options = PenaltyMarkOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        self.codec = BlobCodec([MARK], {MARK: self.opts.sigma}, box_size=False, thresholds=(self.opts.threshold,))

    def build_head(self, in_channels, feature_channels, planes):
        return BlobHead(in_channels, 1, box_size=False, sigmoid=True)

    def encode(self, sample, hw):
        return self.codec.encode(sample.boxes, sample.box_classes or [], sample.det_labelled, sample.valid, hw)

    def loss(self, outputs, targets):
        per_map = focal_loss(outputs["heatmap"], targets["heatmap"], targets["mask"])
        return {"heatmap": masked_mean(per_map.flatten(), targets["class_weight"].flatten())}

    def head_meta(self):
        return HeadMeta(self.name, (MapSpec("heatmap", 1),), classes=(MARK,), operating_points=(("threshold", self.opts.threshold),))

    def decode(self, maps, lb):
        return Detections(self.codec.decode(maps, lb)["detections"])

    def is_labelled(self, sample):
        return bool(sample.det_labelled) and MARK in sample.det_labelled

    def evaluator(self):
        return BlobEvaluator(self.name, [MARK], match_distance=10.0)

    def report_lines(self, result):
        return ["penalty marks:", *detection_report(result)]

    def headline(self, result):
        return {"penalty mark F1": result["F1"]} if result["F1"] is not None else {}


def with_marks(samples):
    """Toy scenes with a white penalty mark drawn on the field and labelled as a box."""
    for i, s in enumerate(samples):
        x, y = 40.0 + 20 * i, 110.0
        cv2.circle(s.image, (int(x), int(y)), 3, (255, 255, 255), -1)
        s.boxes = np.concatenate([s.boxes, [[x - 3, y - 3, x + 3, y + 3]]]).astype(np.float32)
        s.box_classes = [*s.box_classes, MARK]
        s.det_labelled = s.det_labelled | {MARK}
    return samples


@pytest.fixture
def with_task(task_plugin):
    task_plugin({"penalty_marks": f"{__name__}:PenaltyMarkTask"})


def test_a_task_defined_outside_the_package_runs_end_to_end(with_task, tmp_path):
    tree = {
        "model": {"planes": 32, "input": {"height": 128, "width": 160, "test_short_side": 128}},
        "tasks": {"ball_goal": {}, "penalty_marks": {"threshold": 0.05}},
        "data": {"augment": {"enabled": False}},
        "train": {"batch_size": 2, "epochs": 1, "max_steps": 2, "threads": 1, "seed": 0},
    }
    cfg = validate_tree(yaml.safe_load(yaml.safe_dump(tree)))
    samples = with_marks(make_toy_samples(4, seed=5))
    run = tmp_path / "run"
    result = Trainer(cfg, run, train_sources=[samples], progress=False, log=lambda *a: None).run()
    assert result["steps"] == 2
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(np.isfinite(r["penalty_marks.heatmap"]) for r in rows if "penalty_marks.heatmap" in r)
    assert any("penalty_marks.heatmap" in r for r in rows)

    # The checkpoint knows the task: its head, its maps, its metadata.
    model, loaded = load_model(run / "last.pt")
    assert "penalty_marks" in model.heads and loaded.tasks["penalty_marks"]["threshold"] == 0.05
    batch, lb = prepare(samples[0].image, short_side=128)
    outputs = TorchRunner(model)(batch)
    assert outputs["penalty_marks.heatmap"].shape == (1, 1, lb.net_h // 4, lb.net_w // 4)

    # The parser loops over tasks: the new class comes out beside the ball-goal classes.
    (frame,) = FrameParser(loaded.tasks).parse(outputs, [lb])
    assert any(d.cls == MARK for d in frame.detections)
    assert [d.score for d in frame.detections] == sorted((d.score for d in frame.detections), reverse=True)

    # Evaluation asks each task whether a sample is labelled and for its evaluator.
    metrics = evaluate_samples(TorchRunner(model), loaded.tasks, samples, 128)
    marks = metrics["penalty_marks"]["per_class"][MARK]
    assert marks["tp"] + marks["fn"] == len(samples)  # one labelled mark per image
    assert list(metrics["penalty_marks"]["per_class"]) == [MARK]
    assert MARK not in metrics["ball_goal"]["per_class"]
    assert "penalty marks:" in format_report(metrics, loaded.tasks)
    if metrics["penalty_marks"]["F1"] is not None:
        assert "penalty mark F1" in headline_numbers(metrics, loaded.tasks)

    # tune asks every task: this one has no sweep of its own, so its HeadMeta's threshold is
    # swept by its headline number (the default hook), beside the built-in task's own sweep.
    chosen, report = choose_operating_points(TorchRunner(model), loaded.tasks, samples, 128)
    assert chosen["penalty_marks"]["threshold"] in GENERIC_GRID and "threshold" in chosen["ball_goal"]
    assert any(line.startswith("penalty_marks: operating points threshold") for line in report)

    # infer on a folder of images writes the new task's detections to JSON lines and rerun.
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, s in enumerate(samples):
        cv2.imwrite(str(folder / f"{i:03d}.png"), s.image)
    jsonl, rrd = tmp_path / "out.jsonl", tmp_path / "out.rrd"
    assert main(["infer", str(folder), "--model", str(run / "last.pt"), "--jsonl", str(jsonl), "--rrd", str(rrd), "--threads", "1", "--no-progress"]) == 0
    records = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert len(records) == len(samples)
    assert any(d["class"] == MARK for r in records for d in r["detections"])
    temporal, static = read_rrd(rrd)
    legend = json.dumps([row for rows in static.values() for row in rows], default=str)
    assert MARK in legend  # the viewer's class legend names the new class
    with torch.no_grad():
        assert torch.isfinite(model(torch.zeros(1, 3, 128, 160))["penalty_marks.heatmap"]).all()
