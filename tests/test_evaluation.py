"""Metric oracles: COCO keypoint AP (both libraries, real HumanoidRobotPose labels), detection
precision/recall/F1 and box AP, segmentation IoU from a known confusion matrix."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch
from synthetic_outputs import codec_outputs, robot

from unified_net.cli.main import main
from unified_net.core.config import SourceConfig, load_config
from unified_net.core.labels import Mask
from unified_net.core.preprocess import letterbox
from unified_net.core.registry import task_class
from unified_net.core.results import Detection, RobotPose
from unified_net.evaluation.run import evaluate_samples, format_report, load_samples
from unified_net.metrics import EvaluationError
from unified_net.metrics.coco_pose import METRICS, PoseEvaluator, borrowed_keypoints, keypoint_ap, normalise_coco_ground_truth, robot_f1
from unified_net.metrics.detection import DetectionEvaluator, greedy_match, point_distances
from unified_net.metrics.segmentation import ConfusionMatrix
from unified_net.model.checkpoint import save_checkpoint
from unified_net.model.network import build_model


def noisy_detections(gt: dict, noise_px: float, seed: int = 0) -> list[dict]:
    """GT keypoints + i.i.d. Gaussian pixel noise, score = share of labelled keypoints."""
    rng = np.random.default_rng(seed)
    dets = []
    for ann in gt["annotations"]:
        if ann["iscrowd"] or ann["num_keypoints"] == 0:
            continue
        kps = np.array(ann["keypoints"], dtype=np.float64).reshape(6, 3)
        kps[:, :2] += rng.normal(0.0, noise_px, (6, 2))
        dets.append({"image_id": ann["image_id"], "category_id": 1, "keypoints": kps.ravel().tolist(), "score": float((kps[:, 2] > 0).mean())})
    return dets


@pytest.fixture(scope="module")
def hrp_gt(shared_data):
    data = json.loads((shared_data / "hrp" / "robot_keypoints_train.json").read_text())
    return normalise_coco_ground_truth(data, "hrp train")


def test_noise_lowers_ap_and_both_libraries_agree(hrp_gt):
    aps = []
    for noise in (0.0, 5.0, 10.0):
        dets = noisy_detections(hrp_gt, noise)
        fast = keypoint_ap(hrp_gt, dets, backend="faster")
        ref = keypoint_ap(hrp_gt, dets, backend="pycocotools")
        assert set(fast) == set(METRICS)
        for name in METRICS:
            assert fast[name] == pytest.approx(ref[name], abs=1e-6), name
        aps.append(fast["AP"])
    assert aps[0] == 1.0
    assert aps[0] > aps[1] > aps[2] > 0.5


def test_hrp_areas_come_from_the_keypoints_not_the_swapped_bbox(hrp_gt):
    ann = next(a for a in hrp_gt["annotations"] if not a["iscrowd"])
    kps = np.array(ann["keypoints"]).reshape(6, 3)
    span = kps[kps[:, 2] > 0, :2].max(0) - kps[kps[:, 2] > 0, :2].min(0)
    assert ann["bbox"][2:] == pytest.approx(span.tolist()) and ann["area"] == pytest.approx(span.prod())
    crowd = [a for a in hrp_gt["annotations"] if a["iscrowd"]]
    assert crowd and all(a["bbox"][2] > 0 and a["area"] > 0 for a in crowd)


@pytest.mark.parametrize("backend", ["faster", "pycocotools"])
def test_ground_truth_as_predictions_scores_one(backend):
    ev = PoseEvaluator()
    for i in range(4):
        gt = np.stack([robot((100 + 60 * j, 120 + 10 * i), 1 + 0.3 * j) for j in range(1 + i % 3)])
        gt[0, 2, 2] = 0  # an unlabelled hand
        preds = [RobotPose(np.where(g[:, 2:] > 0, g, 0).astype(np.float32), 1.0) for g in gt]
        ev.add(640, 480, gt, preds)
    result = ev.result(backend)
    assert result["AP"] == 1.0 and result["AR"] == 1.0 and result["AP50"] == 1.0


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # pycocotools on numpy 2
def test_coco_rle_reads_every_crowd_form_for_both_callers():
    # One decoder (coco_pose.coco_rle) for evaluation's crowd boxes and the loader's crowd masks.
    from pycocotools import mask as mask_utils

    from unified_net.data.sources import DataError
    from unified_net.data.sources.coco_keypoints import _crowd_mask
    from unified_net.metrics.coco_pose import coco_rle

    h, w = 12, 10
    mask = np.zeros((h, w), np.uint8)
    mask[3:7, 2:5] = 1
    compressed = mask_utils.encode(np.asfortranarray(mask))
    runs = [int(n) for n in np.diff(np.flatnonzero(np.diff(np.concatenate([[-1], mask.ravel(order="F"), [-1]])) != 0))]
    forms = {
        "compressed bytes": compressed,
        "compressed str": {"size": [h, w], "counts": compressed["counts"].decode()},
        "uncompressed": {"size": [h, w], "counts": [0] + runs if mask.ravel(order="F")[0] else runs},
        "polygon": [[2.0, 3.0, 5.0, 3.0, 5.0, 7.0, 2.0, 7.0]],
    }
    for name, seg in forms.items():
        got = mask_utils.decode(coco_rle(seg, h, w))
        assert _crowd_mask(seg, h, w, name).tolist() == got.tolist(), name
        if name != "polygon":  # a polygon's rasterisation is pycocotools' own
            assert got.tolist() == mask.tolist(), name
        gt = normalise_coco_ground_truth({"images": [{"id": 1, "height": h, "width": w}], "annotations": [{"id": 1, "image_id": 1, "iscrowd": 1, "segmentation": seg}]})
        crowd = gt["annotations"][0]
        assert crowd["area"] == float(got.sum()) and crowd["bbox"] == [float(v) for v in mask_utils.toBbox(coco_rle(seg, h, w))], name
    gt = {"images": [{"id": 1, "height": h, "width": w}], "annotations": [{"id": 1, "image_id": 1, "iscrowd": 1, "segmentation": compressed}]}
    assert normalise_coco_ground_truth(gt)["annotations"][0]["bbox"] == [2.0, 3.0, 3.0, 4.0]
    with pytest.raises(DataError, match="crowd RLE size"):
        _crowd_mask({"size": [h + 1, w], "counts": compressed["counts"]}, h, w, "x")


def test_predictions_on_crowd_regions_are_ignored():
    gt = robot((200, 200))[None]
    fake = robot((450, 200))
    preds = [RobotPose(gt[0], 0.8), RobotPose(fake, 0.9)]  # the fake one outranks the real one
    crowd = np.zeros((480, 640), np.uint8)
    crowd[140:280, 410:490] = 1
    with_crowd, without = PoseEvaluator(), PoseEvaluator()
    with_crowd.add(640, 480, gt, preds, crowd)
    without.add(640, 480, gt, preds)
    assert with_crowd.result()["AP"] == pytest.approx(1.0)
    assert without.result()["AP"] < 0.9


def test_bad_pose_input_gives_clear_errors():
    with pytest.raises(EvaluationError, match="no images"):
        normalise_coco_ground_truth({"images": [], "annotations": []}, "empty.json")
    ev = PoseEvaluator()
    ev.add(640, 480, robot((100, 100))[None], [])
    gt = ev.ground_truth()
    with pytest.raises(EvaluationError, match="not in the ground truth"):
        keypoint_ap(gt, [{"image_id": 99, "category_id": 1, "keypoints": [0] * 18, "score": 1.0}])
    assert keypoint_ap(gt, [])["AP"] == 0.0


def test_greedy_point_matching_is_one_to_one_by_score():
    gt = np.array([[0.0, 0.0], [20.0, 0.0]])
    pred = np.array([[1.0, 0.0], [2.0, 0.0], [19.0, 0.0], [100.0, 0.0]])
    match = greedy_match(point_distances(pred, gt), 5, np.array([0.5, 0.9, 0.8, 0.95]))
    assert match.tolist() == [-1, 0, 1, -1]
    assert greedy_match(point_distances(pred, gt), 5).tolist() == [0, -1, 1, -1]  # closest pairs first


# The three matchers greedy_match replaced, as they were: points by score (evaluation), boxes
# by score at IoU 0.5 (box AP), points closest pairs first (INT8 agreement).
def _old_points_by_score(pred_xy, scores, gt_xy, max_distance):
    pred_xy = np.asarray(pred_xy, dtype=np.float64).reshape(-1, 2)
    gt_xy = np.asarray(gt_xy, dtype=np.float64).reshape(-1, 2)
    match = np.full(len(pred_xy), -1, dtype=np.int64)
    if len(pred_xy) == 0 or len(gt_xy) == 0:
        return match
    dist = np.linalg.norm(pred_xy[:, None] - gt_xy[None], axis=-1)
    free = np.ones(len(gt_xy), dtype=bool)
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        d = np.where(free, dist[i], np.inf)
        j = int(np.argmin(d))
        if d[j] <= max_distance:
            match[i] = j
            free[j] = False
    return match


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4), (M, 4) xyxy -> (N, M) IoU."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=-1)
    area = lambda x: np.prod(np.clip(x[:, 2:] - x[:, :2], 0, None), axis=-1)  # noqa: E731
    union = area(a)[:, None] + area(b)[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def _old_boxes_by_score(boxes, scores, gt):
    iou = box_iou(np.asarray(boxes).reshape(-1, 4), gt)
    free, out = np.ones(len(gt), dtype=bool), []
    for i in np.argsort([-s for s in scores], kind="stable"):
        cand = np.where(free, iou[i], -1.0) if len(gt) else np.zeros(0)
        j = int(np.argmax(cand)) if len(cand) else -1
        hit = j >= 0 and cand[j] >= 0.5
        if hit:
            free[j] = False
        out.append((int(i), bool(hit)))
    return out


def _old_points_closest_first(ref, got, radius):
    if not ref or not got:
        return 0
    d = np.hypot(np.subtract.outer([p[0] for p in ref], [p[0] for p in got]), np.subtract.outer([p[1] for p in ref], [p[1] for p in got]))
    used_r, used_g, n = set(), set(), 0
    for i, j in zip(*np.unravel_index(np.argsort(d, axis=None), d.shape)):
        if d[i, j] > radius:
            break
        if i in used_r or j in used_g:
            continue
        used_r.add(i)
        used_g.add(j)
        n += 1
    return n


def test_greedy_match_gives_what_the_three_old_matchers_gave():
    rng = np.random.default_rng(0)
    for _ in range(400):
        n, m = rng.integers(0, 7, size=2)
        # Integer coordinates and repeated scores: many ties, where the visiting order decides.
        pred = rng.integers(0, 12, size=(n, 2)).astype(np.float64)
        gt = rng.integers(0, 12, size=(m, 2)).astype(np.float64)
        scores = rng.integers(0, 3, size=n) / 2.0
        radius = float(rng.choice([0.0, 1.0, 3.0, 5.5, np.inf]))
        want = _old_points_by_score(pred, scores, gt, radius)
        assert greedy_match(point_distances(pred, gt), radius, scores).tolist() == want.tolist()
        boxes = np.concatenate([pred, pred + rng.integers(1, 6, size=(n, 2))], axis=1)
        gt_boxes = np.concatenate([gt, gt + rng.integers(1, 6, size=(m, 2))], axis=1)
        match = greedy_match(-box_iou(boxes, gt_boxes), -0.5, scores)
        assert [(int(i), bool(match[i] >= 0)) for i in np.argsort(-scores, kind="stable")] == _old_boxes_by_score(boxes, list(scores), gt_boxes)
        ref = [tuple(p) for p in pred.astype(np.float32)]  # keypoints arrive as float32
        got = [tuple(p) for p in gt.astype(np.float32)]
        closest_first = int((greedy_match(point_distances(np.array(ref).reshape(-1, 2), np.array(got).reshape(-1, 2)), radius) >= 0).sum()) if ref and got else 0
        assert closest_first == _old_points_closest_first(ref, got, radius)


def test_detection_counts_and_unlabelled_classes():
    ev = DetectionEvaluator(["ball", "robot"], centre_anchored=["ball"])
    gt_boxes = np.array([[10, 10, 20, 20], [100, 50, 140, 150]], np.float32)  # ball centre (15, 15); robot foot (120, 150)
    dets = [
        Detection("ball", 0.9, 16, 15, (11, 10, 21, 20)),
        Detection("ball", 0.8, 300, 300, (295, 295, 305, 305)),  # false positive
        Detection("robot", 0.7, 121, 148, (100, 60, 142, 148)),
    ]
    ev.add(dets, gt_boxes, ["ball", "robot"], {"ball", "robot"}, match_distance=5)
    ev.add([Detection("robot", 0.9, 5, 5, (0, 0, 10, 10))], np.zeros((0, 4)), [], {"ball"}, match_distance=5)  # robot unlabelled here
    ev.add([], np.array([[0, 0, 8, 8]]), ["ball"], {"ball"}, match_distance=5)  # missed ball
    r = ev.result()
    ball, rob = r["per_class"]["ball"], r["per_class"]["robot"]
    assert (ball["tp"], ball["fp"], ball["fn"]) == (1, 1, 1)
    assert ball["precision"] == 0.5 and ball["recall"] == 0.5 and ball["F1"] == 0.5
    assert (rob["tp"], rob["fp"], rob["fn"]) == (1, 0, 0) and rob["F1"] == 1.0
    assert r["F1"] == pytest.approx(2 * 2 / (2 * 2 + 1 + 1))
    # Box AP: ball ranks TP (IoU 0.82), FP; 2 GT balls -> AP 0.5. Robot box IoU 0.84 -> AP 1.
    # COCO's 101 recall points: precision 1 up to recall 0.5 (51 points), then none.
    assert ball["box_AP50"] == pytest.approx(51 / 101) and rob["box_AP50"] == pytest.approx(1.0)
    assert r["box_AP50"] == pytest.approx((51 / 101 + 1) / 2)


def test_box_ap_needs_boxes_and_known_curve():
    # TP, FP, TP (scores 0.9, 0.8, 0.7) on 2 truth boxes: precision 1 to recall 0.5, then 2/3.
    ev = DetectionEvaluator(["robot"])
    truth = np.array([[0, 0, 10, 20], [50, 0, 60, 20]], np.float64)
    dets = [Detection("robot", 0.9, 5, 20, (0, 0, 10, 20)), Detection("robot", 0.8, 30, 20, (25, 0, 35, 20)), Detection("robot", 0.7, 55, 20, (50, 0, 60, 20))]
    ev.add(dets, truth, ["robot", "robot"], {"robot"}, match_distance=3)
    assert ev.result()["per_class"]["robot"]["box_AP50"] == pytest.approx((51 + 50 * 2 / 3) / 101)
    assert DetectionEvaluator(["robot"]).result()["box_AP50"] is None  # no truth: undefined
    ev = DetectionEvaluator(["ball"], centre_anchored=["ball"])
    ev.add([Detection("ball", 0.9, 15, 15)], np.array([[10, 10, 20, 20]]), ["ball"], {"ball"}, 5)
    assert ev.result()["box_AP50"] is None and ev.result()["F1"] == 1.0


def test_known_confusion_matrix_gives_known_ious():
    gt = np.array([[0, 0, 1, 1], [1, 1, 2, 255]], np.uint8)
    pred = np.array([[0, 1, 1, 1], [1, 2, 2, 0]], np.uint8)
    cm = ConfusionMatrix(3)
    cm.add(pred[:1], gt[:1])
    cm.add(pred[1:], gt[1:])  # accumulated over images, not averaged per image
    np.testing.assert_array_equal(cm.matrix, [[1, 1, 0], [0, 3, 1], [0, 0, 1]])
    np.testing.assert_allclose(cm.iou(), [1 / 2, 3 / 5, 1 / 2])
    r = cm.result(["background", "field", "lines"])
    assert r["pixel_accuracy"] == pytest.approx(5 / 7)
    assert r["mIoU"] == pytest.approx((0.5 + 0.6 + 0.5) / 3)
    empty = ConfusionMatrix(3)
    empty.add(np.zeros((2, 2), np.uint8), np.zeros((2, 2), np.uint8))
    assert empty.result(["background", "field", "lines"])["IoU"] == {"background": 1.0, "field": None, "lines": None}
    with pytest.raises(ValueError, match="differ in size"):
        cm.add(np.zeros((2, 2)), np.zeros((3, 2)))


# ---------------------------------------------------------------------------------------
# End to end: real images through prepare -> network maps -> parser -> metrics

OPTIONS = {name: task_class(name).Options().model_dump() for name in ("robot_pose", "ball_goal", "field_lines")}


def oracle_runner(samples):
    """A stand-in network that returns, for each image in turn, the maps the task codecs encode
    from its labels on the letterboxed canvas: a perfect network."""
    pending = iter(samples)

    def run(batch):
        s = next(pending)
        hw = tuple(batch.shape[2:])
        canvas, lb = letterbox(s.image, hw)
        ch, cw = lb.content_hw

        def on_canvas(mask, fill):
            out = np.full(hw, fill, np.uint8)
            out[:ch, :cw] = cv2.resize(mask, (cw, ch), interpolation=cv2.INTER_NEAREST)
            return out

        labels = {}
        for name, label in s.labels.items():
            if isinstance(label, Mask):
                labels[name] = replace(label, values=on_canvas(label.values, 255))
            else:
                labels[name] = label.warp(np.diag([lb.scale, lb.scale, 1.0]), hw, False)
        moved = s.copy_with(image=canvas, labels=labels, valid=None if s.valid is None else on_canvas(s.valid, 0))
        return codec_outputs([moved], hw, OPTIONS)

    return run


@pytest.fixture(scope="module")
def real_samples(shared_data):
    return load_samples(
        [
            SourceConfig(kind="coco_keypoints", path=str(shared_data / "hrp" / "robot_keypoints_train.json"), limit=16),
            SourceConfig(kind="yolo", path=str(shared_data / "yoeo_custom" / "train.txt")),
        ],
        progress=False,
    )


def test_perfect_maps_on_real_images_score_perfectly(real_samples):
    result = evaluate_samples(oracle_runner(real_samples), OPTIONS, real_samples, test_short_side=384)
    assert result["num_images"] == len(real_samples)
    assert result["robot_pose"]["AP"] == pytest.approx(1.0) and result["robot_pose"]["AR"] == pytest.approx(1.0)
    assert result["ball_goal"]["F1"] == 1.0 and result["ball_goal"]["box_AP50"] == pytest.approx(1.0)
    seg = result["field_lines"]
    assert seg["IoU"]["field"] > 0.95 and seg["IoU"]["lines"] > 0.5 and seg["pixel_accuracy"] > 0.95
    assert "100.0" in format_report(result)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory, repo_root):
    tiny = repo_root / "configs" / "tiny.yaml"
    if not tiny.is_file():
        pytest.skip("configs/tiny.yaml is missing")
    torch.manual_seed(0)
    cfg = load_config(tiny)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, build_model(cfg), cfg)
    pose_only = load_config(tiny)
    pose_only.tasks = {"ball_goal": pose_only.tasks["ball_goal"]}
    other = path.with_name("ball_only.pt")
    save_checkpoint(other, build_model(pose_only), pose_only)
    return path, other


def test_eval_cli_writes_every_metric_as_a_fraction(tiny_checkpoint, shared_data, tmp_path, capsys):
    out = tmp_path / "metrics.json"
    hrp = shared_data / "hrp" / "robot_keypoints_train.json"
    yoeo = shared_data / "yoeo_custom" / "train.txt"
    rc = main(["eval", "--checkpoint", str(tiny_checkpoint[0]), "--data", f"yolo:{yoeo}", "--data", f"coco_keypoints:{hrp}", "--limit", "4", "--json", str(out), "--no-progress"])
    assert rc == 0
    result = json.loads(out.read_text())
    assert result["num_images"] == 4
    assert set(result["robot_pose"]) == set(METRICS) | {"borrowed_keypoints", "borrowing_robots", "precision", "recall", "F1", "min_score"}
    assert {"precision", "recall", "F1", "box_AP50", "per_class"} <= set(result["ball_goal"])
    assert set(result["field_lines"]["IoU"]) == {"background", "field", "lines"}

    def fractions(node):
        if isinstance(node, dict):
            for v in node.values():
                yield from fractions(v)
        elif isinstance(node, float):
            yield node

    assert all(0.0 <= v <= 1.0 for v in fractions({k: v for k, v in result.items() if k != "num_images"}))
    assert "AP50" in capsys.readouterr().out


def test_eval_cli_bad_input_gives_one_clear_line(tiny_checkpoint, shared_data, tmp_path, capsys):
    hrp = shared_data / "hrp" / "robot_keypoints_train.json"
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"images": [], "annotations": [], "categories": []}))
    (tmp_path / "images").mkdir()
    cases = [
        (["--checkpoint", str(tiny_checkpoint[1]), "--data", f"coco_keypoints:{hrp}", "--limit", "2"], "the data labels keypoints, which none of the checkpoint's tasks learns from"),
        (["--checkpoint", str(tiny_checkpoint[0]), "--data", f"coco_keypoints:{empty}"], "no images"),
        (["--checkpoint", str(tiny_checkpoint[0])], "no validation sources"),
        (["--checkpoint", str(tmp_path / "missing.pt"), "--data", f"coco_keypoints:{hrp}"], "not found"),
    ]
    for args, message in cases:
        assert main(["eval", *args, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_eval_cli_picks_named_validation_sources_of_the_checkpoint(shared_data, tmp_path, repo_root, capsys):
    cfg = load_config(repo_root / "configs" / "tiny.yaml")
    cfg.data.val = [
        SourceConfig(kind="voc", path=str(shared_data / "bonn_ball" / "train"), name="bonn_ball", split="val", options={"missing_xml": "negative_ball", "labelled_classes": ["ball"]}),
        SourceConfig(kind="coco_keypoints", path=str(shared_data / "hrp" / "robot_keypoints_train.json"), name="hrp", split="val"),
    ]
    path = tmp_path / "named.pt"
    torch.manual_seed(0)
    save_checkpoint(path, build_model(cfg), cfg)
    out = tmp_path / "m.json"
    assert main(["eval", "--checkpoint", str(path), "--source", "bonn_ball", "--limit", "3", "--json", str(out), "--no-progress"]) == 0
    result = json.loads(out.read_text())
    assert "ball_goal" in result and "robot_pose" not in result  # only the named source, which labels balls
    assert set(result["ball_goal"]["per_class"]) >= {"ball"}
    assert main(["eval", "--checkpoint", str(path), "--source", "nope", "--no-progress"]) == 2
    assert "bonn_ball, hrp" in capsys.readouterr().err


def pose(x, y):
    """Head, trunk, hands, feet of a 40x80 robot at (x, y): (6, 3) x, y, v."""
    return np.array([[x, y, 2], [x, y + 20, 2], [x - 15, y + 30, 2], [x + 15, y + 30, 2], [x - 8, y + 80, 2], [x + 8, y + 80, 2]], np.float64)


def test_borrowed_keypoints_count_a_hand_taken_from_the_neighbour():
    a, b = pose(100, 50), pose(150, 50)
    evaluator = PoseEvaluator()
    evaluator.add(640, 480, np.stack([a, b]), [])
    gt = evaluator.ground_truth()
    thief = a.copy()
    thief[3, :2] = b[3, :2] + 1  # A's left hand on B's: grouping joined the wrong candidate
    dets = [{"image_id": 1, "category_id": 1, "keypoints": thief.ravel().tolist(), "score": 0.9},
            {"image_id": 1, "category_id": 1, "keypoints": b.ravel().tolist(), "score": 0.8}]
    assert borrowed_keypoints(gt, dets) == {"borrowed_keypoints": 1 / 12, "borrowing_robots": 0.5}
    assert borrowed_keypoints(gt, dets[1:]) == {"borrowed_keypoints": 0.0, "borrowing_robots": 0.0}
    assert borrowed_keypoints(gt, []) == {"borrowed_keypoints": None, "borrowing_robots": None}


def test_robot_f1_counts_matches_above_the_score_threshold_and_ignores_crowds():
    a, b, ghost, in_crowd = pose(100, 50), pose(300, 50), pose(500, 300), pose(100, 300)
    evaluator = PoseEvaluator()
    crowd = np.zeros((480, 640), np.uint8)
    crowd[280:400, 60:140] = 1  # an unlabelled robot around in_crowd
    evaluator.add(640, 480, np.stack([a, b]), [], crowd)
    gt = evaluator.ground_truth()

    def det(kps, score):
        return {"image_id": 1, "category_id": 1, "keypoints": kps.ravel().tolist(), "score": score}

    dets = [det(a, 0.9), det(b + [3, 2, 0], 0.6), det(ghost, 0.3), det(in_crowd, 0.2)]
    assert robot_f1(gt, dets, 0.0) == {"precision": 2 / 3, "recall": 1.0, "F1": 0.8, "min_score": 0.0}  # the crowd's robot counts neither way
    assert robot_f1(gt, dets, 0.5) == {"precision": 1.0, "recall": 1.0, "F1": 1.0, "min_score": 0.5}
    assert robot_f1(gt, dets, 0.7) == {"precision": 1.0, "recall": 0.5, "F1": 2 / 3, "min_score": 0.7}
    assert robot_f1(gt, [], 0.0)["recall"] == 0.0 and robot_f1(gt, [], 0.0)["precision"] is None
    far = b.copy()
    far[:, :2] += 60  # nowhere near B at OKS 0.5: a false robot and a missed one
    assert robot_f1(gt, [det(a, 0.9), det(far, 0.8)], 0.0)["F1"] == 0.5


def test_pose_evaluator_scores_a_task_with_its_own_keypoints():
    """Four keypoints of a team's own skeleton: a perfect prediction scores AP 1, one with two
    keypoints far off scores less; the category carries the task's names."""
    names, skeleton = ("nose", "tail", "left_ear", "right_ear"), ((0, 1), (0, 2), (0, 3))
    gt = np.array([[[100, 100, 2], [100, 200, 2], [80, 90, 2], [120, 90, 2]]], np.float32)

    def score(pred_xy):
        ev = PoseEvaluator(0.0, names, skeleton)
        ev.add(640, 480, gt, [RobotPose(np.concatenate([pred_xy, np.ones((4, 1))], 1).astype(np.float32), 0.9, names)])
        assert ev.ground_truth()["categories"][0]["keypoints"] == list(names)
        return ev.result()["AP"]

    assert score(gt[0, :, :2]) == pytest.approx(1.0)
    off = gt[0, :, :2].copy()
    off[2:] += 60
    assert score(off) < 0.5


def test_eval_plots_draws_curves_per_class_and_the_confusion_matrix(tiny_ckpt, tmp_path, capsys):
    """eval --plots DIR: a PR curve and an F1-against-threshold curve per detection class that
    has objects or predictions, and the segmentation confusion matrix, as real PNGs; the report
    is the same as without --plots; a folder with other files is refused."""
    plots = tmp_path / "plots"
    data = ["--data", "synthetic:generate", "--limit", "6", "--threads", "1", "--no-progress"]
    assert main(["eval", "--checkpoint", str(tiny_ckpt), *data]) == 0
    plain = capsys.readouterr().out
    assert main(["eval", "--checkpoint", str(tiny_ckpt), *data, "--plots", str(plots)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(plain.rstrip("\n")) and "PNG files" in out
    names = sorted(p.name for p in plots.iterdir())
    assert "confusion_field_lines.png" in names and "pr_ball_goal_robot.png" in names and "f1_ball_goal_robot.png" in names
    for name in names:
        image = cv2.imread(str(plots / name))
        assert image is not None and image.shape[0] > 200 and image.std() > 5  # drawn, not blank
    assert main(["eval", "--checkpoint", str(tiny_ckpt), *data, "--plots", str(plots), "--overwrite"]) == 0  # plots only: replaced
    (plots / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["eval", "--checkpoint", str(tiny_ckpt), *data, "--plots", str(plots), "--overwrite"]) == 2
    assert "other than plots" in capsys.readouterr().err and (plots / "notes.txt").read_text() == "mine"


def test_people_count_poses_on_data_that_labels_only_boxes():
    """eval --people decodes every task of the model, not only those the data labels: on a
    detection-only frame a robot pose on a person is a false robot (the oracle network sees one
    there), and the person beside it with nothing on them is not."""
    from unified_net.core.labels import Boxes, Keypoints
    from unified_net.core.sample import Sample
    from unified_net.core.vocab import KEYPOINT_NAMES
    from unified_net.metrics.people import PeopleEvaluator

    image = np.zeros((480, 640, 3), np.uint8)
    seen = Sample(image, source="s", image_id="a.jpg", labels={"keypoints": Keypoints(robot((200.0, 240.0))[None], KEYPOINT_NAMES)})
    truth = Sample(image, source="s", image_id="a.jpg",
                   labels={"boxes": Boxes(np.zeros((0, 4), np.float32), (), frozenset({"ball", "goalpost", "robot"}))})
    people = PeopleEvaluator({("s", "a.jpg"): np.array([[160.0, 150.0, 240.0, 310.0], [400.0, 150.0, 480.0, 310.0]])})
    result = evaluate_samples(oracle_runner([seen]), OPTIONS, [truth], test_short_side=480, people=people)
    assert "robot_pose" not in result  # the data labels no poses
    assert result["people"]["people"] == 2 and result["people"]["by_kind"] == {"boxes": 0, "poses": 1}
    assert result["people"]["people_with_false_robot"] == 1
