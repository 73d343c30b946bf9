"""Pose grouping on synthetic maps rendered from known robots (heatmap and PAF limbs)."""

import numpy as np
import pytest
from synthetic_outputs import pose_outputs, robot

from heads.common import limb_channels
from heads.pose_grouping import Connection, assemble, fuse_maps, group_robots, keypoint_candidates, score_limb, score_limbs
from tasks.robot_pose import RobotPoseOptions
from unified_net.core.vocab import SKELETON

INPUT_HW = (384, 512)


def decode(outputs, **options):
    opts = RobotPoseOptions(**options)
    s2 = outputs.get("robot_pose.s2")
    return group_robots(outputs["robot_pose.s4"][0], None if s2 is None else s2[0], opts, SKELETON, 6)


def assert_same_robots(found, truth, tol=2.0):
    assert len(found) == len(truth)
    for gt in truth:
        errors = [np.abs(r.keypoints[:, :2] - gt[:, :2]).max() for r in found]
        best = found[int(np.argmin(errors))]
        assert min(errors) < tol, f"no decoded robot matches {gt[:, :2].tolist()}"
        assert np.all(best.keypoints[:, 2] > 0)


@pytest.mark.parametrize("encoding", ["heatmap", "paf"])
@pytest.mark.parametrize("multi_scale", [True, False])
def test_two_overlapping_robots_come_out_as_two_correct_robots(encoding, multi_scale):
    truth = np.stack([robot((200, 150)), robot((235, 175))])  # boxes overlap, hands interleave
    found = decode(pose_outputs(truth, INPUT_HW, encoding, multi_scale), limb_encoding=encoding, multi_scale=multi_scale)
    assert_same_robots(found, truth)
    assert all(0 < r.score <= 1 for r in found)


def test_robot_score_is_the_mean_with_missing_keypoints_as_zero():
    truth = robot((250, 200))
    truth[0, 2] = 0  # no head
    (found,) = decode(pose_outputs(truth[None], INPUT_HW))
    assert found.keypoints[0, 2] == 0 and np.all(found.keypoints[1:, 2] > 0)
    assert found.score == pytest.approx(found.keypoints[:, 2].sum() / 6)
    assert found.score < 5.01 / 6


def test_max_robots_keeps_the_best():
    truth = np.stack([robot((80 + 90 * i, 150)) for i in range(5)])
    assert len(decode(pose_outputs(truth, INPUT_HW))) == 5
    assert len(decode(pose_outputs(truth, INPUT_HW), max_robots=3)) == 3


@pytest.mark.parametrize("fill", [0.0, np.nan, 0.5, -1.0])
def test_empty_nan_and_constant_maps_yield_no_robots(fill):
    outputs = {"robot_pose.s4": np.full((1, 12, 96, 128), fill, np.float32), "robot_pose.s2": np.full((1, 7, 192, 256), fill, np.float32)}
    assert decode(outputs) == []


def test_sub_threshold_peaks_never_become_candidates_at_the_origin():
    # A robot in the top-left corner whose head peak is below threshold while its head limb
    # is strong all the way to (0, 0): the reference kept the weak head as a candidate at
    # (0, 0) and attached it.
    truth = robot((24, 44))
    truth[0, :2] = (0.0, 0.0)
    outputs = pose_outputs(truth[None], INPUT_HW)
    outputs["robot_pose.s4"][0, 5] *= 0.05  # head channel at s4
    outputs["robot_pose.s2"][0, 0] *= 0.05
    opts = RobotPoseOptions()
    keypoints, stride, _ = fuse_maps(outputs["robot_pose.s4"][0], outputs["robot_pose.s2"][0], opts, 6, len(SKELETON))
    candidates = keypoint_candidates(keypoints, stride, opts)
    assert len(candidates[0]) == 0
    assert all(np.all(c[:, 2] > opts.peak_threshold) for c in candidates)
    (found,) = decode(outputs)
    assert found.keypoints[0, 2] == 0 and np.all(found.keypoints[1:, 2] > 0)


def _cands(n):
    return np.array([[10.0 * i, 10.0 * i, 0.9] for i in range(n)], dtype=np.float32)


def test_assembly_never_overwrites_a_keypoint_a_robot_already_has():
    candidates = [_cands(2), _cands(1)] + [_cands(0)] * 4
    # Two head connections from the same trunk (greedy matching prevents it, assembly must
    # still be safe): the second must not replace the first head.
    conns = [[Connection(0, 0, 0.9, 0.9), Connection(0, 1, 0.8, 0.8)], [], [], [], []]
    ((idx, scores),) = assemble(candidates, conns, SKELETON)
    assert idx[0] == 0 and scores[0] == pytest.approx(0.9)


def test_assembly_skips_a_connection_whose_source_slot_is_taken():
    # Chain head -> trunk -> right_hand: the second limb reaches a hand already owned by a
    # robot with another trunk; that robot keeps its trunk.
    skeleton = ((0, 1), (1, 2))
    candidates = [_cands(1), _cands(2), _cands(1)] + [_cands(0)] * 3
    conns = [[Connection(0, 0, 0.9, 0.9)], [Connection(0, 0, 0.7, 0.7), Connection(1, 0, 0.6, 0.6)]]
    robots = assemble(candidates, conns, skeleton)
    assert len(robots) == 1
    idx, _ = robots[0]
    assert list(idx[:3]) == [0, 0, 0]


def test_assembly_merges_two_robots_that_share_no_keypoint_type():
    skeleton = ((0, 1), (2, 3), (1, 2))
    candidates = [_cands(1)] * 4 + [_cands(0)] * 2
    conns = [[Connection(0, 0, 0.9, 0.9)], [Connection(0, 0, 0.9, 0.9)], [Connection(0, 0, 0.8, 0.8)]]
    robots = assemble(candidates, conns, skeleton)
    assert len(robots) == 1 and list(robots[0][0][:4]) == [0, 0, 0, 0]


def test_long_limb_penalty_and_the_80_percent_rule():
    opts = RobotPoseOptions()
    limb = np.zeros((1, 32, 100), np.float32)  # stride 4: a 128 x 400 input
    src = np.array([[100.0, 64.0, 1.0]], np.float32)
    dst = np.array([[200.0, 64.0, 1.0]], np.float32)
    limb[0, 15:17, 24:51] = 1.0  # the cells whose bilinear surface covers y = 64, x = 100..200
    (c,) = score_limb(limb, src, dst, opts)
    assert c.conn == pytest.approx(1.0 + (0.5 * 128 / 100 - 1))  # penalty for d > H / 2
    assert c.match == pytest.approx(0.5 * c.conn + 0.5)
    limb[0, :, 44:] = 0.0  # only 15 of 20 samples (75 %) on the limb
    assert score_limb(limb, src, dst, opts) == []
    limb[0, 15:17, 44:48] = 1.0  # 18 of 20 (90 %)
    assert len(score_limb(limb, src, dst, opts)) == 1


def test_paf_scores_the_direction():
    opts = RobotPoseOptions(limb_encoding="paf")
    paf = np.zeros((2, 16, 16), np.float32)  # stride 4: a 64 x 64 input
    paf[0] = 1.0  # field points to +x
    a = np.array([[10.0, 30.0, 1.0]], np.float32)
    b = np.array([[30.0, 30.0, 1.0]], np.float32)
    (c,) = score_limb(paf, a, b, opts)
    assert c.conn == pytest.approx(1.0)
    assert score_limb(paf, b, a, opts) == []  # against the field


def test_wrong_channel_count_is_a_clear_error():
    with pytest.raises(ValueError, match="robot_pose.s4"):
        decode({"robot_pose.s4": np.zeros((1, 12, 8, 8), np.float32)}, limb_encoding="paf")


@pytest.mark.parametrize("encoding", ["heatmap", "paf"])
def test_all_limbs_at_once_score_as_each_limb_alone(encoding):
    """Batched scoring pads the candidate lists of the limbs to one size: the padding must
    never be matched, and every limb must see only its own map."""
    rng = np.random.default_rng(3)
    opts = RobotPoseOptions(limb_encoding=encoding, limb_min_share=0.3)
    per_limb = 2 if encoding == "paf" else 1
    found = 0
    for _ in range(30):
        maps = rng.random((limb_channels(opts.limb_encoding, len(SKELETON)), 24, 32)).astype(np.float32)
        if encoding == "paf":
            maps = maps * 2 - 1
        candidates = [np.concatenate([rng.random((k, 2)) * [128, 96], rng.random((k, 1))], 1).astype(np.float32) for k in rng.integers(0, 6, 6)]
        together = score_limbs(maps, candidates, opts, SKELETON)
        alone = [score_limb(maps[i * per_limb : (i + 1) * per_limb], candidates[s], candidates[d], opts) for i, (s, d) in enumerate(SKELETON)]
        assert together == alone
        found += sum(map(len, together))
    assert found > 20  # the comparison covered real matches, not only empty lists


def test_a_wider_peak_nms_window_joins_the_maxima_of_one_blurred_robot():
    # Two copies of one robot 6 px apart: the blurred blobs of a weakly seen robot have two
    # 3x3 maxima each, and every pair starts a skeleton of its own.
    truth = np.stack([robot((250, 200)), robot((256, 203))])
    outputs = pose_outputs(truth, INPUT_HW)
    assert len(decode(outputs, peak_nms_kernel=3)) == 2
    assert len(decode(outputs, peak_nms_kernel=5)) == 1
    # Robots that overlap but stand apart stay two robots with the wider window.
    truth = np.stack([robot((200, 150)), robot((235, 175))])
    assert_same_robots(decode(pose_outputs(truth, INPUT_HW), peak_nms_kernel=7), truth)


def test_the_peak_nms_window_must_be_odd():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="must be odd"):
        RobotPoseOptions(peak_nms_kernel=4)


def test_limb_quantile_rejects_a_line_across_a_gap():
    """Two robots' forearm-like blobs side by side: the line from one robot's keypoint to the
    other's runs over two stretches of limb map with a gap between them. Its mean stays high
    enough to pass, a low quantile of the samples does not; the true limb passes both."""
    from heads.pose_grouping import score_limb

    limb = np.zeros((1, 30, 40), np.float32)
    limb[0, 10, 5:15] = 1.0  # robot A's limb, x 20..60 px at y ~42 (stride 4)
    limb[0, 10, 22:32] = 1.0  # robot B's limb, x 88..128 px
    src = np.array([[22.0, 42.0, 0.9]], np.float32)  # A's end
    dst_a, dst_b = np.array([[58.0, 42.0, 0.9]], np.float32), np.array([[126.0, 42.0, 0.9]], np.float32)  # A's other end, B's far end
    mean_opts = RobotPoseOptions(limb_min_share=0.0, limb_min_value=0.0)
    q_opts = RobotPoseOptions(limb_min_share=0.0, limb_min_value=0.0, limb_quantile=0.25)
    across_mean = score_limb(limb, src, dst_b, mean_opts)
    across_q = score_limb(limb, src, dst_b, q_opts)
    assert across_mean and across_mean[0].conn > 0.3  # the mean lets the long line through
    assert not across_q  # the 25th percentile sits in the gap: score 0, rejected
    assert score_limb(limb, src, dst_a, q_opts)[0].conn > 0.8  # the true limb keeps its score


def test_the_fused_training_maps_are_the_maps_decoding_reads():
    """tasks.robot_pose.fuse_keypoint_maps (the fused_weight loss term) averages the scales on
    the same grid and with the same border as heads.pose_grouping.fuse_maps."""
    import torch

    from tasks.robot_pose import fuse_keypoint_maps

    rng = np.random.default_rng(3)
    opts = RobotPoseOptions()
    nl, k = limb_channels(opts.limb_encoding, len(SKELETON)), 6
    s4 = rng.random((nl + k + 1, 12, 16), dtype=np.float32)
    s2 = rng.random((k + 1, 24, 32), dtype=np.float32)
    want, stride, _ = fuse_maps(s4, s2, opts, k, len(SKELETON))
    got = fuse_keypoint_maps(torch.from_numpy(s4[None, nl:]), torch.from_numpy(s2[None]))[0, :k].numpy()
    assert stride == 2
    np.testing.assert_allclose(got, want, atol=1e-5)
