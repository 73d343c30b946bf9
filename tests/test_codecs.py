"""Codec round trips: encoding a label and decoding the target recovers it."""

from __future__ import annotations

import numpy as np
import pytest

from heads.blob import BlobCodec, anchor_points
from heads.common import pixel_to_cell, pool_mask
from heads.decoding import cell_to_input, find_peaks
from heads.pose import PoseCodec
from heads.segmentation import SegmentationCodec
from unified_net.core.preprocess import Letterbox
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SKELETON
from unified_net.decode.parser import FrameParser


def test_blob_round_trip_recovers_anchor_and_box():
    codec = BlobCodec(list(DETECTION_CLASSES), {"ball": 2.0, "goalpost": 2.0, "robot": 3.0}, box_size=True, centre_anchored=frozenset({"ball"}))
    boxes = np.array([[50.3, 40.7, 70.1, 61.2], [120.0, 30.0, 140.0, 100.0], [200.5, 20.0, 230.0, 110.5]], np.float32)
    classes = ["ball", "goalpost", "robot"]
    t = codec.encode(boxes, classes, frozenset(classes), None, (128, 256))
    # Decode the targets through the one decoding path: the parser.
    parser = FrameParser({"ball_goal": {"classes": classes, "threshold": 0.5}})
    (frame,) = parser.parse({"ball_goal.heatmap": t["heatmap"][None], "ball_goal.size": t["size"][None]}, [Letterbox(128, 256, 128, 256, 1.0)])
    dets = frame.detections
    assert len(dets) == 3
    anchors = anchor_points(boxes, classes, {"ball"})
    for cls, anchor, box in zip(classes, anchors, boxes):
        (d,) = [d for d in dets if d.cls == cls]
        assert np.hypot(d.x - anchor[0], d.y - anchor[1]) < 1.0, (cls, d, anchor)
        # Box sizes are stored at the nearest cell: exact in size, the position follows the anchor.
        assert abs((d.box[2] - d.box[0]) - (box[2] - box[0])) < 1e-3
        assert abs((d.box[3] - d.box[1]) - (box[3] - box[1])) < 1e-3


def test_blob_unlabelled_classes_get_zero_weight():
    codec = BlobCodec(list(DETECTION_CLASSES), {}, box_size=False, centre_anchored=frozenset({"ball"}))
    t = codec.encode(np.zeros((0, 4)), [], frozenset({"ball"}), None, (64, 64))
    assert t["class_weight"].tolist() == [1.0, 0.0, 0.0]
    t = codec.encode(None, [], None, None, (64, 64))
    assert t["class_weight"].tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("stride", [4, 2])
def test_pose_keypoint_round_trip_within_one_pixel(stride):
    codec = PoseCodec(KEYPOINT_NAMES, SKELETON, 2.0, 8.0, "heatmap", True)
    rng = np.random.default_rng(1)
    kps = np.concatenate([rng.uniform(20, 180, (1, 6, 2)), np.ones((1, 6, 1))], 2).astype(np.float32)
    maps = codec.keypoint_maps(kps, (192, 224), stride)
    for j in range(6):
        u, v, score = find_peaks(maps[j], 0.5)[0]
        x, y = cell_to_input(np.array([u, v]), stride)
        assert np.hypot(x - kps[0, j, 0], y - kps[0, j, 1]) < 1.0
    assert np.allclose(maps[6], 1 - maps[:6].max(0))


def test_invisible_keypoints_leave_no_peak():
    codec = PoseCodec(KEYPOINT_NAMES, SKELETON, 2.0, 8.0, "heatmap", False)
    kps = np.full((1, 6, 3), 50, np.float32)
    kps[0, :, 2] = 0
    assert codec.keypoint_maps(kps, (128, 128), 4)[:6].max() == 0


def test_limb_heatmap_follows_the_segment_and_averages_robots():
    codec = PoseCodec(KEYPOINT_NAMES, SKELETON, 2.0, 8.0, "heatmap", False)
    kps = np.zeros((2, 6, 3), np.float32)
    kps[0, 1] = [40, 40, 1]
    kps[0, 0] = [40, 100, 1]  # vertical head-trunk limb: the reference's bbox quirk would thin it
    kps[1, 1] = [150, 40, 1]
    kps[1, 0] = [150, 100, 1]
    limbs = codec.limb_maps(kps, (128, 192))
    limb = limbs[SKELETON.index((1, 0))]
    u, v = pixel_to_cell(np.array([40.0, 70.0]), 4).round().astype(int)
    assert limb[v, u] > 0.95
    u_off = int(round(float(pixel_to_cell(np.array(56.0), 4))))
    assert 0.05 < limb[v, u_off] < 0.3  # 16 px = 2 sigma away: exp(-2) ~ 0.135
    u2 = int(round(float(pixel_to_cell(np.array(150.0), 4))))
    assert limb[v, u2] > 0.95  # the second robot is not halved by the average
    assert limbs[SKELETON.index((1, 2))].max() == 0


def test_paf_holds_unit_vectors_in_the_band():
    codec = PoseCodec(KEYPOINT_NAMES, SKELETON, 2.0, 8.0, "paf", False)
    kps = np.zeros((1, 6, 3), np.float32)
    kps[0, 1] = [20, 20, 1]
    kps[0, 2] = [100, 20, 1]
    paf = codec.limb_maps(kps, (64, 128))
    li = SKELETON.index((1, 2))
    u, v = pixel_to_cell(np.array([60.0, 20.0]), 4).round().astype(int)
    assert np.allclose(paf[2 * li : 2 * li + 2, v, u], [1.0, 0.0])
    assert paf[2 * li, v + 5, u] == 0


def test_segmentation_encoding_maps_names_and_ignores():
    codec = SegmentationCodec(["background", "lines"])
    seg = np.array([[0, 1, 2, 255]], np.uint8)
    labels = codec.encode(seg, np.array([[1, 1, 1, 1]], np.uint8), (1, 4))["labels"]
    assert labels.tolist() == [[0, 255, 1, 255]]  # field is not a class of this task: ignored


def test_pool_mask_masks_cells_touching_invalid_pixels():
    valid = np.ones((8, 8), np.uint8)
    valid[0, 0] = 0
    m = pool_mask(valid, (8, 8), 4)
    assert m.tolist() == [[[0.0, 1.0], [1.0, 1.0]]]


def test_blob_codec_from_a_contract_with_another_vocabulary_round_trips():
    """Line intersections, all anchored at their centre, from a HeadMeta (not the module's
    vocabulary): encode then decode gives the points back within a pixel."""
    from heads.meta import HeadMeta, MapSpec

    meta = HeadMeta("marks", (MapSpec("heatmap", 3),), classes=("L", "T", "X"), centre_anchored=("L", "T", "X"), operating_points=(("threshold", (0.5, 0.5, 0.5)),))
    codec = BlobCodec.from_meta(meta, {}, box_size=False)
    points = np.array([[40, 50], [120, 60], [200, 150]], np.float32)
    boxes = np.concatenate([points - 10, points + 10], 1)
    t = codec.encode(boxes, ["L", "T", "X"], frozenset("LTX"), None, (192, 256))
    lb = Letterbox(orig_h=192, orig_w=256, net_h=192, net_w=256, scale=1.0)
    found = {d.cls: (d.x, d.y) for d in codec.decode({"heatmap": t["heatmap"]}, lb)["detections"]}
    assert set(found) == {"L", "T", "X"}
    for cls, (x, y) in zip("LTX", points):
        assert np.hypot(found[cls][0] - x, found[cls][1] - y) < 1.0, cls  # the centre, not the bottom
    bottom = BlobCodec(["L"], {}, box_size=False).encode(boxes[:1], ["L"], frozenset("L"), None, (192, 256))["heatmap"]
    assert np.unravel_index(bottom[0].argmax(), bottom[0].shape)[0] > np.unravel_index(t["heatmap"][0].argmax(), t["heatmap"][0].shape)[0]


def test_pose_codec_from_a_contract_with_another_skeleton_round_trips():
    """A 4-keypoint chain (not the 6-keypoint star): encoded maps grouped back into the robot."""
    from heads.meta import HeadMeta, MapSpec
    from tasks.robot_pose import RobotPoseOptions

    names, chain = ("a", "b", "c", "d"), ((0, 1), (1, 2), (2, 3))
    meta = HeadMeta("chain", (MapSpec("s4", 3 + 4 + 1),), keypoints=names, skeleton=chain)
    opts = RobotPoseOptions(multi_scale=False, peak_threshold=0.3)
    codec = PoseCodec.from_meta(meta, 2.0, 8.0, "heatmap", False, grouping=opts)
    robot = np.array([[[60, 40, 1], [70, 80, 1], [90, 120, 1], [100, 160, 1]]], np.float32)
    s4 = np.concatenate([codec.limb_maps(robot, (192, 160)), codec.keypoint_maps(robot, (192, 160), 4)])
    lb = Letterbox(orig_h=192, orig_w=160, net_h=192, net_w=160, scale=1.0)
    (found,) = codec.decode({"s4": s4}, lb)["robots"]
    assert found.names == names and found.keypoints.shape == (4, 3)
    assert np.abs(found.keypoints[:, :2] - robot[0, :, :2]).max() < 1.5
    assert list(found.to_dict()["keypoints"]) == list(names)
