"""False robots on people (issue 31): the people file read strictly, a person counted once
whichever kinds of robot land on it, a robot in front of a person not counted against the
person, and `eval --people` on the hand-labelled real frames with the shipped model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from unified_net.core.labels import Boxes, Keypoints
from unified_net.core.results import Detection, Detections, Frame, RobotPose, RobotPoses
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES
from unified_net.metrics import EvaluationError
from unified_net.metrics.people import PeopleEvaluator, load_people


def _sample(robot_boxes, labelled=("ball", "goalpost", "robot")) -> Sample:
    boxes = Boxes(np.asarray(robot_boxes, np.float32).reshape(-1, 4), ("robot",) * len(robot_boxes), frozenset(labelled))
    return Sample(np.zeros((480, 640, 3), np.uint8), source="s", image_id="a.jpg", labels={"boxes": boxes})


def _pose(x: float, y_top: float, y_feet: float) -> RobotPose:
    kps = np.zeros((len(KEYPOINT_NAMES), 3), np.float32)
    kps[:, 0], kps[:, 1], kps[:, 2] = x, np.linspace(y_top, y_feet, len(KEYPOINT_NAMES)), 1.0
    return RobotPose(kps, 0.9)


def _frame(*items) -> Frame:
    dets = tuple(i for i in items if isinstance(i, Detection))
    poses = tuple(i for i in items if isinstance(i, RobotPose))
    return Frame(640, 480, {"ball_goal": Detections(dets), "robot_pose": RobotPoses(poses)})


def test_a_person_counts_once_and_a_robot_in_front_of_a_person_not_at_all():
    people = {("s", "a.jpg"): np.array([[100.0, 50.0, 160.0, 300.0], [400.0, 60.0, 460.0, 310.0]])}
    ev = PeopleEvaluator(people)
    # A true robot standing in front of the second person: its detection is no false robot.
    sample = _sample([[410.0, 200.0, 450.0, 305.0]])
    ev.add(sample, _frame(Detection("robot", 0.9, 130.0, 298.0), _pose(128.0, 80.0, 295.0), Detection("robot", 0.8, 430.0, 304.0),
                          Detection("ball", 0.9, 140.0, 290.0)))
    r = ev.result()
    assert r["people"] == 2 and r["people_with_false_robot"] == 1 and r["by_kind"] == {"boxes": 1, "poses": 1}
    assert r["false_robot_rate"] == pytest.approx(0.5)
    # Nobody reported as a robot on the next image; a robot far from the people does not count.
    ev.add(sample, _frame(Detection("robot", 0.9, 600.0, 400.0)))
    assert ev.result()["people"] == 4 and ev.result()["people_with_false_robot"] == 1
    # Data that labels no robots cannot tell a false robot from a true one: set apart.
    ev.add(_sample([], labelled=("ball",)), _frame(Detection("robot", 0.9, 130.0, 298.0)))
    assert ev.result()["images_without_robot_labels"] == 1 and ev.result()["people"] == 4


def test_keypoint_truth_excuses_a_pose_on_its_robot_beside_a_person():
    people = {("s", "a.jpg"): np.array([[100.0, 50.0, 160.0, 300.0]])}
    kps = np.zeros((1, len(KEYPOINT_NAMES), 3), np.float32)
    kps[0, :, 0], kps[0, :, 1], kps[0, :, 2] = 158.0, np.linspace(120, 290, len(KEYPOINT_NAMES)), 2.0  # a thin column of keypoints
    sample = Sample(np.zeros((480, 640, 3), np.uint8), source="s", image_id="a.jpg", labels={"keypoints": Keypoints(kps, KEYPOINT_NAMES)})
    ev = PeopleEvaluator(people)
    ev.add(sample, _frame(_pose(150.0, 125.0, 296.0)))  # the robot's own pose, a few pixels off its keypoints
    assert ev.result()["people_with_false_robot"] == 0
    ev.add(sample, _frame(_pose(110.0, 60.0, 250.0)))  # on the person, well away from the robot
    assert ev.result()["people_with_false_robot"] == 1


@pytest.mark.parametrize("body, says", [
    ("sources: {hrp: {a.jpg: [[1, 2, 3]]}}", "expected a list of"),
    ("sources: {hrp: {a.jpg: [[10, 20, 5, 30]]}}", "x2 > x1"),
    ("sources: {hrp: [a.jpg]}", "mapping of image ids"),
    ("people: {}", "expected `sources:"),
    ("sources: {hrp: {a.jpg: [[1, 2, 3, x]]}}", "expected a list of"),
])
def test_a_bad_people_file_names_the_file_and_the_entry(tmp_path, body, says):
    path = tmp_path / "people.yaml"
    path.write_text(body)
    with pytest.raises(EvaluationError, match=says) as err:
        load_people(path)
    assert str(path) in str(err.value)


def test_an_image_checked_without_people_counts_as_an_image_with_nobody(tmp_path):
    path = tmp_path / "people.yaml"
    path.write_text("sources: {s: {a.jpg: [], b.jpg: [[1, 2, 30, 40]]}}\n")
    people = load_people(path)
    assert people[("s", "a.jpg")].shape == (0, 4) and people[("s", "b.jpg")].tolist() == [[1, 2, 30, 40]]
    ev = PeopleEvaluator(people)
    ev.add(_sample([]), _frame(Detection("robot", 0.9, 20.0, 30.0)))
    assert ev.result()["images"] == 1 and ev.result()["people"] == 0 and ev.result()["false_robot_rate"] is None


def test_eval_people_on_the_labelled_kidsize_frames(shared_data, repo_root, tmp_path, capsys):
    from unified_net.cli.main import main

    people_file = repo_root / "configs" / "labels" / "people_val.yaml"
    labelled = load_people(people_file)
    expected = sum(len(b) for (source, _), b in labelled.items() if source == "frames_boxes")
    out = tmp_path / "m.json"
    assert main(["eval", "--source", "frames_boxes", "--people", str(people_file), "--threads", "1", "--no-progress", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())["people"]
    assert result["people"] == expected > 0 and result["images"] == sum(1 for (s, _) in labelled if s == "frames_boxes")
    assert 0 <= result["people_with_false_robot"] <= result["people"]
    assert set(result["by_kind"]) == {"boxes", "poses"}
    assert f"people on the field: {expected} on {result['images']} images" in printed
    # A people file none of whose images is evaluated is an error, not a silent zero.
    other = tmp_path / "other.yaml"
    other.write_text("sources: {hrp: {0466.jpg: [[1, 2, 30, 40]]}}\n")
    assert main(["eval", "--source", "frames_boxes", "--people", str(other), "--threads", "1", "--no-progress"]) == 2
    assert "none of its images is among the evaluated ones" in capsys.readouterr().err
