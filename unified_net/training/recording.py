"""A training run as a rerun recording: `runs/<name>/train.rrd`, beside metrics.jsonl.

In: the rows that training writes to metrics.jsonl ({"epoch", "step", loss terms, "lr"} per
step; {"epoch", "step", "val.*"} per validation) and, at each validation, a few validation
images with the Frames the model gives them. Out: one .rrd (timeline "step") with
  /train/<term>            Scalars: each loss term and the total, per step
  /lr                      Scalars: the learning rate
  /val/<task>/<metric>     Scalars: the validation losses and metrics (pose AP, F1, IoU, ...)
  /val_images/<i>/...      the i-th validation image with its predictions drawn by kind
                           (points and boxes, skeletons, the segmentation), at each validation
and a default blueprint: the loss and learning-rate plots, the metric plots, the images.
On --resume the recording is written again from metrics.jsonl's rows, then continued, so the
file always shows the whole run. It is written beside train.rrd under a temporary name and
renamed over it when the run ends or is interrupted; a run that fails (a full disk, a NaN)
leaves the previous train.rrd as it was.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

import unified_net.io.rerun_quiet  # noqa: F401  (before rerun: see the module)

# isort: split
import rerun as rr
import rerun.blueprint as rrb

from unified_net.core.outputs import temp_beside
from unified_net.core.results import Detections, Frame, RobotPoses, Segmentation
from unified_net.io.colors import POSE_COLOR, SEGMENTATION_COLORS, detection_color

RECORDING = "train.rrd"
IMAGES_SHOWN = 4  # validation images drawn at each validation


def _blueprint() -> rrb.Blueprint:
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="/train", name="training losses"),
        rrb.TimeSeriesView(origin="/lr", name="learning rate"),
        rrb.TimeSeriesView(origin="/val", name="validation"),
    )
    images = rrb.Grid(*[rrb.Spatial2DView(origin=f"/val_images/{i}", name=f"validation image {i}") for i in range(IMAGES_SHOWN)])
    return rrb.Blueprint(rrb.Horizontal(plots, images, column_shares=[1, 1]), rrb.TimePanel(timeline="step"), collapse_panels=False)


class TrainRecording:
    """Context manager around one .rrd of a run (rank 0 only)."""

    def __init__(self, path: str | Path, rows: list[dict] = ()):
        self.path = Path(path)
        self.partial = temp_beside(self.path)
        self.rec = rr.RecordingStream("unified-net-train", recording_id=str(uuid.uuid4()))
        self.rec.save(self.partial, default_blueprint=_blueprint())
        for row in rows:  # a resumed run: what came before, from metrics.jsonl
            self.log_row(row)

    def __enter__(self) -> TrainRecording:
        return self

    def __exit__(self, kind, *exc: object) -> None:
        self.close(keep=kind is None or issubclass(kind, KeyboardInterrupt))

    def close(self, keep: bool = True) -> None:
        """Finish the file: renamed over train.rrd (`keep`), or removed (a failed run, or a file
        rerun could not finish: its writer stops on a full disk)."""
        try:
            self.rec.flush()
            self.rec.disconnect()
        except RuntimeError:  # "File-writer thread shut down prematurely": not a whole recording
            keep = False
        if keep:
            os.replace(self.partial, self.path)
        else:
            self.partial.unlink(missing_ok=True)

    def log_row(self, row: dict) -> None:
        """One metrics.jsonl row: its numbers as scalars at its step."""
        self.rec.set_time("step", sequence=int(row.get("step", 0)))
        for key, value in row.items():
            if key in ("epoch", "step") or isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                continue
            if key == "lr":
                path = "/lr"
            elif key.startswith("val."):
                path = "/val/" + "/".join(rr.escape_entity_path_part(p) for p in key[4:].split("."))
            else:
                path = "/train/" + "/".join(rr.escape_entity_path_part(p) for p in key.split("."))
            self.rec.log(path, rr.Scalars(float(value)))

    def log_images(self, step: int, images: list[np.ndarray], frames: list[Frame]) -> None:
        """Validation images (H, W, 3) uint8 BGR and the model's Frames for them, drawn at `step`."""
        self.rec.set_time("step", sequence=int(step))
        for i, (image, frame) in enumerate(zip(images[:IMAGES_SHOWN], frames)):
            root = f"/val_images/{i}"
            self.rec.log(f"{root}/image", rr.Image(image, color_model="BGR"))
            for name, result in frame.results.items():
                path = f"{root}/{rr.escape_entity_path_part(name)}"
                if isinstance(result, Detections):
                    dets = result.items
                    points = np.array([[d.x, d.y] for d in dets], np.float32).reshape(-1, 2)
                    self.rec.log(path, rr.Points2D(points, colors=[detection_color(d.cls) for d in dets], labels=[f"{d.cls} {d.score:.2f}" for d in dets], radii=4.0))
                elif isinstance(result, RobotPoses):
                    strips = [[r.keypoints[a, :2], r.keypoints[b, :2]] for r in result.robots for a, b in result.skeleton if r.keypoints[a, 2] > 0 and r.keypoints[b, 2] > 0]
                    self.rec.log(path, rr.LineStrips2D(strips, colors=POSE_COLOR, radii=1.5))
                elif isinstance(result, Segmentation):
                    colors = np.array([SEGMENTATION_COLORS.get(c, (128, 128, 128, 255)) for c in result.classes], np.uint8)
                    self.rec.log(path, rr.Image(colors[np.minimum(result.labels, len(colors) - 1)], color_model="RGBA"))
