"""Field marks as a unified-net task: L corners, T junctions and X crossings of the field lines
found as centre-anchored blobs, reusing the project's blob head and codec.

Labels: the points of the classes L, T, X in the sample label named by the `labels` option,
default "marks" (the synthetic source with `marks: true` labels every visible mark there, and
the TORSO-21 loader its L/T/X intersections). Output: <name>.heatmap (3, H/4, W/4) sigmoid maps. Result: `LineMarks`, one
per image, written to JSON lines under the instance's name and drawn in rerun as points.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import Field

from heads.blob import BlobCodec, BlobHead
from heads.common import focal_loss, masked_mean
from heads.meta import HeadMeta, MapSpec
from tasks.ball_goal import BlobEvaluator, boxes_label, detection_report
from tasks.base import Task, TaskOptions
from unified_net.core.results import Detection

KINDS = ("L", "T", "X")
COLORS = {"L": (255, 160, 0), "T": (0, 200, 255), "X": (255, 0, 200)}


@dataclass(frozen=True)
class LineMarks:
    """The marks of one image, best first, in original pixels (a Detection each: kind as cls)."""

    items: tuple[Detection, ...] = ()
    name: str = "line_marks"

    def json_keys(self) -> tuple[str, ...]:
        return (self.name,)

    def to_json(self) -> dict:
        return {self.name: [{"kind": d.cls, "score": round(float(d.score), 4), "x": round(float(d.x), 2), "y": round(float(d.y), 2)} for d in self.items]}

    def to_rerun(self) -> list:
        import rerun as rr

        points = [[d.x, d.y] for d in self.items]
        return [("", rr.Points2D(points or [[0.0, 0.0]][:0], labels=[d.cls for d in self.items], colors=[COLORS[d.cls] for d in self.items], radii=3.0))]


class LineMarksOptions(TaskOptions):
    labels: str = "marks"  # the Sample label (points) the marks are read from
    threshold: float = Field(0.3, ge=0, le=1)  # blob threshold, one for the three kinds
    sigma: float = Field(1.5, gt=0)  # output cells
    nms_distance: float = Field(8.0, ge=0)  # input pixels
    match_distance: float = Field(6.0, gt=0)  # input pixels, evaluation


class LineMarksTask(Task):
    Options = LineMarksOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        o = self.opts
        self.codec = BlobCodec(list(KINDS), dict.fromkeys(KINDS, o.sigma), box_size=False, thresholds=(o.threshold,) * len(KINDS), nms_distance=o.nms_distance, centre_anchored=frozenset(KINDS))

    def build_head(self, in_channels, feature_channels, planes):
        return BlobHead(in_channels, len(KINDS), box_size=False, sigmoid=True)

    def encode(self, sample, hw):
        marks = boxes_label(sample, self.opts.labels)  # points, as zero-area boxes
        if marks is None:
            return self.codec.encode(None, [], None, sample.valid, hw)
        return self.codec.encode(marks.xyxy, marks.classes, marks.labelled, sample.valid, hw)

    def reads(self):
        return {self.opts.labels: frozenset(KINDS)}

    def loss(self, outputs, targets):
        per_map = focal_loss(outputs["heatmap"], targets["heatmap"], targets["mask"])
        return {"heatmap": masked_mean(per_map.flatten(), targets["class_weight"].flatten())}

    def head_meta(self):
        return HeadMeta(self.name, (MapSpec("heatmap", len(KINDS)),), classes=KINDS, centre_anchored=KINDS, operating_points=(("threshold", self.opts.threshold),))

    def decode(self, maps, lb):
        return LineMarks(self.codec.decode(maps, lb)["detections"], self.name)

    def is_labelled(self, sample):
        marks = boxes_label(sample, self.opts.labels)
        return marks is not None and any(k in marks.labelled for k in KINDS)

    def evaluator(self):
        return BlobEvaluator(self.name, KINDS, self.opts.match_distance, centre_anchored=KINDS, labels=self.opts.labels)

    def report_lines(self, result):
        return [f"{self.name} (field marks):", *detection_report(result)]

    def headline(self, result):
        return {} if result.get("F1") is None else {"line marks F1": result["F1"]}
