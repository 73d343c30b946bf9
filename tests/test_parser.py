"""FrameParser on outputs rendered by the real task codecs from known labels: the labels are
drawn on the letterboxed canvas and must come back in original-image pixels."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
from synthetic_outputs import codec_outputs, robot

from heads.common import cell_centres
from heads.decoding import cell_to_input, input_to_cell
from unified_net.core.labels import Boxes, Keypoints, Mask
from unified_net.core.preprocess import letterbox
from unified_net.core.registry import task_class
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES, SEGMENTATION_CLASSES
from unified_net.decode.parser import FrameParser, ParseError

OPTIONS = {name: task_class(name).Options().model_dump() for name in ("robot_pose", "ball_goal", "field_lines")}


def scene(orig_hw, net_hw):
    """Labels in original pixels, the letterbox, and the same labels on the canvas."""
    image = np.zeros(orig_hw + (3,), np.uint8)
    _, lb = letterbox(image, net_hw)
    robots = np.stack([robot((0.35 * orig_hw[1], 0.4 * orig_hw[0]), 0.8), robot((0.65 * orig_hw[1], 0.45 * orig_hw[0]), 0.8)])
    boxes = np.array([[40, 30, 60, 50], [200, 40, 210, 120], [120, 60, 150, 140]], np.float32)
    classes = ["ball", "goalpost", "robot"]
    seg = np.zeros(orig_hw, np.uint8)
    seg[int(0.3 * orig_hw[0]) :, :] = 1
    seg[int(0.6 * orig_hw[0]) : int(0.6 * orig_hw[0]) + 6, :] = 2
    seg[:, : orig_hw[1] // 5] = 0  # no field on the left
    canvas_kps = robots.copy()
    canvas_kps[..., :2] = lb.to_network(robots[..., :2])
    canvas_seg = np.zeros(net_hw, np.uint8)
    h, w = lb.content_hw
    canvas_seg[:h, :w] = cv2.resize(seg, (w, h), interpolation=cv2.INTER_NEAREST)
    canvas_seg[h:, :] = 2  # padding labelled "lines": must never leak into the result
    sample = Sample(
        image=np.zeros(net_hw + (3,), np.uint8),
        labels={
            "boxes": Boxes(lb.to_network(boxes.reshape(-1, 2)).reshape(-1, 4), classes, classes),
            "keypoints": Keypoints(canvas_kps, KEYPOINT_NAMES),
            "segmentation": Mask(canvas_seg, SEGMENTATION_CLASSES),
        },
    )
    return lb, robots, boxes, classes, seg, sample


def test_cell_convention_matches_the_codecs():
    # The target encoders place Gaussians at cell_centres; the parser maps peaks back with cell_to_input.
    np.testing.assert_allclose(cell_centres(5, 4), cell_to_input(np.arange(5.0), 4))
    np.testing.assert_allclose(input_to_cell(cell_centres(5, 2), 2), np.arange(5.0), atol=1e-6)


@pytest.mark.parametrize("orig_hw,net_hw", [((240, 320), (256, 320)), ((200, 300), (256, 256)), ((480, 640), (384, 512))])
def test_letterbox_round_trip_of_every_output(orig_hw, net_hw):
    lb, robots, boxes, classes, seg, sample = scene(orig_hw, net_hw)
    (frame,) = FrameParser(OPTIONS).parse(codec_outputs([sample], net_hw, OPTIONS), [lb], image_ids=["a"])
    assert (frame.width, frame.height, frame.image_id) == (orig_hw[1], orig_hw[0], "a")
    tol = 1.5 / lb.scale  # about a pixel of the canvas
    # Robots
    assert len(frame.robots) == 2
    for gt in robots:
        err = min(np.abs(r.keypoints[:, :2] - gt[:, :2]).max() for r in frame.robots)
        assert err < tol
    # Detections: one per class, anchor and box back in original pixels
    assert sorted(d.cls for d in frame.detections) == sorted(classes)
    for box, cls in zip(boxes, classes):
        (det,) = [d for d in frame.detections if d.cls == cls]
        anchor = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2 if cls == "ball" else box[3])
        np.testing.assert_allclose([det.x, det.y], anchor, atol=tol)
        np.testing.assert_allclose(det.box, box, atol=2 * tol)
        assert 0.9 < det.score <= 1.0
    # Segmentation at the original size, field boundary from it
    assert frame.segmentation.shape == orig_hw and frame.segmentation.dtype == np.uint8
    assert np.mean(frame.segmentation == seg) > 0.97
    assert np.all(frame.segmentation[-1, orig_hw[1] // 5 + 4 :] == 1)  # the bottom row is field, not padding
    xs = frame.field_boundary[:, 0]
    assert xs.min() >= orig_hw[1] // 5 - 4 and xs.max() >= orig_hw[1] - 8
    np.testing.assert_allclose(frame.field_boundary[:, 1], int(0.3 * orig_hw[0]), atol=tol)
    json.dumps(frame.to_dict())


def test_a_batch_keeps_images_apart():
    net_hw = (256, 320)
    lb1, _, _, _, _, s1 = scene((240, 320), net_hw)
    lb2, _, _, _, _, s2 = scene((200, 300), net_hw)
    kps, boxes = s2.labels["keypoints"], s2.labels["boxes"]
    s2 = s2.copy_with(labels={**s2.labels, "keypoints": replace(kps, xyv=kps.xyv[:1]), "boxes": boxes.keep(np.arange(len(boxes.classes)) < 1)})
    f1, f2 = FrameParser(OPTIONS).parse(codec_outputs([s1, s2], net_hw, OPTIONS), [lb1, lb2], topics=["/a", "/b"], stamps=[1, 2])
    assert (len(f1.robots), len(f2.robots)) == (2, 1)
    assert [d.cls for d in f2.detections] == ["ball"]
    assert (f2.topic, f2.stamp_ns, f2.width) == ("/b", 2, 300)


@pytest.mark.parametrize("fill", [0.0, np.nan, 0.7])
def test_empty_nan_and_constant_outputs_give_empty_frames(fill):
    net_hw = (128, 160)
    _, lb = letterbox(np.zeros((120, 160, 3), np.uint8), net_hw)
    outputs = {
        "robot_pose.s4": np.full((1, 12, 32, 40), fill, np.float32),
        "robot_pose.s2": np.full((1, 7, 64, 80), fill, np.float32),
        "ball_goal.heatmap": np.full((1, 3, 32, 40), fill, np.float32),
        "ball_goal.size": np.full((1, 2, 32, 40), fill, np.float32),
        "field_lines.logits": np.full((1, 3, 32, 40), fill, np.float32),
    }
    (frame,) = FrameParser(OPTIONS).parse(outputs, [lb])
    assert frame.detections == () and frame.robots == ()
    assert np.all(frame.segmentation == 0) and frame.field_boundary.shape == (0, 2)
    json.dumps(frame.to_dict())


def test_only_the_configured_tasks_are_decoded():
    _, lb = letterbox(np.zeros((120, 160, 3), np.uint8), (128, 160))
    (frame,) = FrameParser({"ball_goal": OPTIONS["ball_goal"]}).parse({"ball_goal.heatmap": np.zeros((1, 3, 32, 40), np.float32)}, [lb])
    assert frame.segmentation is None and frame.field_boundary is None and frame.robots == ()


def test_bad_outputs_are_clear_errors():
    _, lb = letterbox(np.zeros((120, 160, 3), np.uint8), (128, 160))
    parser = FrameParser(OPTIONS)
    with pytest.raises(ParseError, match="lack 'robot_pose.s4'"):
        parser.parse({}, [lb])
    good = {"robot_pose.s4": np.zeros((1, 12, 32, 40), np.float32), "ball_goal.heatmap": np.zeros((1, 3, 32, 40), np.float32), "field_lines.logits": np.zeros((1, 3, 32, 40), np.float32)}
    with pytest.raises(ParseError, match="shape"):
        parser.parse({**good, "ball_goal.heatmap": np.zeros((1, 3, 16, 20), np.float32)}, [lb])
    with pytest.raises(ParseError, match="shape"):
        parser.parse(good, [lb, lb])
    with pytest.raises(ParseError, match="channels"):
        FrameParser({"ball_goal": {**OPTIONS["ball_goal"], "classes": ["ball"]}}).parse(good, [lb])
    with pytest.raises(ParseError, match="image_ids"):
        parser.parse(good, [lb], image_ids=["a", "b"])


class _Marks:
    """A plugin's own result type: one JSON key of its own, and robots for the shared list."""

    def __init__(self, key):
        self.key = key

    def json_keys(self):
        return (self.key, "robots")

    def to_json(self):
        return {self.key: [[1.0, 2.0]], "robots": []}


def test_results_are_kept_per_task_and_a_json_key_belongs_to_one_task(monkeypatch):
    """Frame.results holds each instance's own result; a plugin's type adds its keys to the
    JSON line beside the built-in ones; two results naming one key is a ParseError."""
    lb, robots, boxes, classes, seg, sample = scene((240, 320), (256, 320))
    options = {"ball": {"type": "ball_goal", "classes": ["ball"]}, "others": {"type": "ball_goal", "classes": ["goalpost", "robot"]}, **{k: OPTIONS[k] for k in ("robot_pose", "field_lines")}}
    outputs = codec_outputs([sample], (256, 320), {"ball_goal": OPTIONS["ball_goal"], "robot_pose": OPTIONS["robot_pose"], "field_lines": OPTIONS["field_lines"]})
    heat, size = outputs.pop("ball_goal.heatmap"), outputs.pop("ball_goal.size")
    outputs |= {"ball.heatmap": heat[:, :1], "ball.size": size, "others.heatmap": heat[:, 1:], "others.size": size}
    parser = FrameParser(options)
    (frame,) = parser.parse(outputs, [lb])
    assert [d.cls for d in frame.results["ball"].items] == ["ball"] and {d.cls for d in frame.results["others"].items} == {"goalpost", "robot"}
    assert sorted(d.cls for d in frame.detections) == ["ball", "goalpost", "robot"]  # the merged view
    assert frame.detections == tuple(sorted(frame.detections, key=lambda d: -d.score))
    assert len(frame.results["robot_pose"].robots) == 2 and frame.results["field_lines"].labels.shape == (240, 320)

    line = json.loads(json.dumps(frame.to_dict()))
    assert len(line["detections"]) == 3 and len(line["robots"]) == 2
    shares = line["segmentation_share"]  # by class name, every class (one absent from the image at 0)
    assert list(shares) == list(frame.results["field_lines"].classes) and sum(shares.values()) == pytest.approx(1, abs=1e-3)
    for task in parser.tasks[:2]:
        monkeypatch.setattr(task, "decode", lambda maps, lb, key=f"marks_{task.name}": _Marks(key))
    line = parser.parse(outputs, [lb])[0].to_dict()
    assert line["marks_ball"] == line["marks_others"] == [[1.0, 2.0]] and len(line["robots"]) == 2
    monkeypatch.setattr(parser.tasks[1], "decode", lambda maps, lb: _Marks("marks_ball"))
    with pytest.raises(ParseError, match="tasks ball and others both write 'marks_ball'"):
        parser.parse(outputs, [lb])
