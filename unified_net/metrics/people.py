"""False robots on people: how often a person on the field is reported as a robot.

In: a people file (YAML: `sources: {source name: {image id: [[x1, y1, x2, y2], ...]}}`, boxes
in the image's pixels; an image listed with no boxes was checked and shows nobody on the field)
and, per labelled image, the sample (its truth robots: robot boxes of a Boxes label that labels
robots, the visible keypoints' bounds of a Keypoints label) and the frame as `infer` shows it
(the tasks' own operating points). Out: the people, the people with a false robot (a robot
detection or robot pose whose anchor (feet: bottom centre) lies on the person, within
PERSON_MARGIN of the box, and near no truth robot: ROBOT_MARGIN), their share (the false-robot
rate), per kind.
Images whose sample labels no robots cannot tell a false robot from a true one: counted apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from unified_net.core.labels import Boxes, Keypoints
from unified_net.core.results import Detections, Frame, RobotPoses
from unified_net.core.sample import Sample
from unified_net.core.yaml_io import load_yaml_file
from unified_net.metrics import EvaluationError

PERSON_MARGIN = 0.1  # of the box's width / height, each side: hand-drawn boxes are a few pixels off
# Around a truth robot, of its height on every side: its keypoints' bounds can be a few pixels
# wide (a robot seen from the side), and a predicted anchor lands a little below the last keypoint.
# A robot so near a person is not counted against the person (a robot in front of one included).
ROBOT_MARGIN = 0.25


def load_people(path: str | Path) -> dict[tuple[str, str], np.ndarray]:
    """A people file -> {(source name, image id): (N, 4) float xyxy}; EvaluationError naming the
    file and the entry for anything else."""
    path = Path(path)
    try:
        tree = load_yaml_file(path)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise EvaluationError(f"{path}: cannot read the people file ({type(err).__name__}: {err})") from None
    sources = tree.get("sources") if isinstance(tree, dict) else None
    if not isinstance(sources, dict) or not sources:
        raise EvaluationError(f"{path}: expected `sources: {{source name: {{image id: [[x1, y1, x2, y2], ...]}}}}`")
    out = {}
    for source, images in sources.items():
        if not isinstance(images, dict):
            raise EvaluationError(f"{path}: sources.{source}: expected a mapping of image ids to box lists")
        for image_id, boxes in images.items():
            where = f"{path}: sources.{source}.{image_id}"
            boxes = [] if boxes is None else boxes
            try:
                xyxy = np.asarray(boxes, np.float64).reshape(-1, 4)
            except (TypeError, ValueError):
                raise EvaluationError(f"{where}: expected a list of [x1, y1, x2, y2] boxes, got {boxes!r}") from None
            if len(xyxy) != len(boxes) or not np.isfinite(xyxy).all() or (xyxy[:, 2:] <= xyxy[:, :2]).any():
                raise EvaluationError(f"{where}: each box is [x1, y1, x2, y2] with x2 > x1 and y2 > y1, got {boxes!r}")
            out[(str(source), str(image_id))] = xyxy
    return out


def truth_robots(sample: Sample) -> np.ndarray | None:
    """The sample's robots as (N, 4) xyxy: robot boxes where a Boxes label labels robots, the
    bounds of each robot's visible keypoints; None when no label says where the robots are."""
    boxes, known = [], False
    for label in sample.labels.values():
        if isinstance(label, Boxes) and "robot" in label.labelled:
            known = True
            boxes += [b for b, c in zip(label.xyxy.tolist(), label.classes) if c == "robot"]
        elif isinstance(label, Keypoints):
            known = True
            for robot in np.asarray(label.xyv).reshape(-1, len(label.names), 3):
                seen = robot[robot[:, 2] > 0, :2]
                if len(seen):
                    boxes.append([*seen.min(0), *seen.max(0)])
    return np.asarray(boxes, np.float64).reshape(-1, 4) if known else None


def robot_anchors(frame: Frame) -> list[tuple[str, float, float]]:
    """The robots a frame reports as (kind, x, y) at their feet: a robot detection's blob
    anchor (its bottom centre), a pose's keypoints' mean x and lowest y."""
    out = []
    for result in frame.results.values():
        if isinstance(result, Detections):
            out += [("boxes", d.x, d.y) for d in result.items if d.cls == "robot"]
        elif isinstance(result, RobotPoses):
            for robot in result.robots:
                k = np.asarray(robot.keypoints)[robot.present()]
                if len(k):
                    out.append(("poses", float(k[:, 0].mean()), float(k[:, 1].max())))
    return out


def _inside(x: float, y: float, boxes: np.ndarray, margin: float, of_height: bool = False) -> np.ndarray:
    """(N,) whether (x, y) lies in each xyxy box grown by `margin` of its width and height (of
    its height on every side with `of_height`)."""
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
    if of_height:
        w = h
    return (x >= boxes[:, 0] - margin * w) & (x <= boxes[:, 2] + margin * w) & (y >= boxes[:, 1] - margin * h) & (y <= boxes[:, 3] + margin * h)


class PeopleEvaluator:
    """Counts people and the false robots on them over the labelled images (see the module docstring)."""

    def __init__(self, people: dict[tuple[str, str], np.ndarray]):
        self.people = people
        self.images = self.unjudged = self.persons = 0
        self.on_person = {"boxes": 0, "poses": 0, "either": 0}

    def wants(self, sample: Sample) -> bool:
        return (sample.source, sample.image_id) in self.people

    def add(self, sample: Sample, frame: Frame) -> None:
        persons = self.people[(sample.source, sample.image_id)]
        truth = truth_robots(sample)
        if truth is None:
            self.unjudged += 1
            return
        self.images += 1
        self.persons += len(persons)
        hit = {"boxes": np.zeros(len(persons), bool), "poses": np.zeros(len(persons), bool)}
        for kind, x, y in robot_anchors(frame) if len(persons) else []:
            if len(truth) and _inside(x, y, truth, ROBOT_MARGIN, of_height=True).any():
                continue  # on a true robot (one in front of a person included)
            hit[kind] |= _inside(x, y, persons, PERSON_MARGIN)
        self.on_person["boxes"] += int(hit["boxes"].sum())
        self.on_person["poses"] += int(hit["poses"].sum())
        self.on_person["either"] += int((hit["boxes"] | hit["poses"]).sum())

    def result(self) -> dict:
        rate = None if not self.persons else self.on_person["either"] / self.persons
        return {"images": self.images, "people": self.persons, "people_with_false_robot": self.on_person["either"],
                "false_robot_rate": rate, "by_kind": dict(boxes=self.on_person["boxes"], poses=self.on_person["poses"]),
                "images_without_robot_labels": self.unjudged}


def people_report(result: dict) -> list[str]:
    """PeopleEvaluator's result -> report lines (percent)."""
    rate = result["false_robot_rate"]
    line = (f"people on the field: {result['people']} on {result['images']} images, {result['people_with_false_robot']} reported as robots"
            f" ({'n/a' if rate is None else f'{100 * rate:.1f} %'}; robot boxes {result['by_kind']['boxes']}, robot poses {result['by_kind']['poses']})")
    extra = [f"  {result['images_without_robot_labels']} labelled images skipped: their data labels no robots"] if result["images_without_robot_labels"] else []
    return [line, *extra]
