"""Test-time augmentation (runtime.tta): the mirror and scale geometry on the tasks' own encoded
maps, a network that is exactly mirror-equivariant, the shipped model on HRP val images and the
flags of the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from heads.meta import MapSpec
from heads.pose import PoseCodec, mirror_channels
from tasks.ball_goal import BallGoalTask
from tasks.field_lines import FieldLinesTask
from tasks.robot_pose import RobotPoseTask
from unified_net.cli.main import main
from unified_net.core.config import load_config
from unified_net.core.labels import flip_order
from unified_net.core.preprocess import prepare
from unified_net.decode.parser import FrameParser
from unified_net.runtime.runners import TorchRunner
from unified_net.runtime.tta import TtaOptions, TtaRunner, parse_tta, resample, scaled_input, unmirror

W, H = 128, 96  # a canvas: multiples of 32


def _keypoints(names, robots=2, seed=0):
    rng = np.random.default_rng(seed)
    kps = np.zeros((robots, len(names), 3), np.float32)
    kps[..., 0] = rng.uniform(8, W - 8, kps.shape[:2])
    kps[..., 1] = rng.uniform(8, H - 8, kps.shape[:2])
    kps[..., 2] = 2
    return kps


def _mirrored(kps, flips):
    """The keypoints of the mirror image: x -> W - x, and the keypoint seen at a mirrored left
    hand is a right hand."""
    out = kps[:, list(flips)].copy()
    out[..., 0] = W - out[..., 0]
    return out


@pytest.mark.parametrize("encoding", ["heatmap", "paf"])
def test_pose_maps_of_the_mirror_image_come_back_to_the_plain_ones(encoding):
    # a vocabulary of its own, with limbs listed against the mirror's direction ((2, 0) mirrors
    # to (2, 1), listed as (1, 2)), so the PAF signs of both cases are exercised
    names = ("left_eye", "right_eye", "nose", "left_foot", "right_foot")
    skeleton = ((2, 0), (1, 2), (2, 3), (4, 2))
    flips = flip_order(names)
    codec = PoseCodec(names, skeleton, sigma=1.5, limb_sigma=6.0, limb_encoding=encoding, multi_scale=True)
    source, sign = mirror_channels(len(names), skeleton, flips, encoding)
    nl = len(skeleton) * (2 if encoding == "paf" else 1)
    spec4 = MapSpec("s4", nl + len(names) + 1, mirror_source=source, mirror_sign=sign)
    s2_source, s2_sign = mirror_channels(len(names), skeleton, flips, None)
    spec2 = MapSpec("s2", len(names) + 1, stride=2, mirror_source=s2_source, mirror_sign=s2_sign)

    def s4(kps):
        return np.concatenate([codec.limb_maps(kps, (H, W)), codec.keypoint_maps(kps, (H, W), 4)])[None]

    kps = _keypoints(names)
    plain, mirror = s4(kps), s4(_mirrored(kps, flips))
    assert not np.allclose(mirror, plain)  # the test can fail: the two images' maps differ
    np.testing.assert_allclose(unmirror(mirror, spec4), plain, atol=1e-5)
    np.testing.assert_allclose(unmirror(codec.keypoint_maps(_mirrored(kps, flips), (H, W), 2)[None], spec2), codec.keypoint_maps(kps, (H, W), 2)[None], atol=1e-5)
    # and the identity (no permutation, no sign) gets it wrong
    assert not np.allclose(unmirror(mirror, MapSpec("s4", spec4.channels)), plain, atol=1e-3)


def test_the_shipped_pose_task_declares_its_flip():
    meta = RobotPoseTask("rp", {"limb_encoding": "paf"}).head_meta()
    s4 = meta.map("s4")
    # keypoints head, trunk, right_hand, left_hand, right_foot, left_foot behind 10 PAF channels
    assert s4.mirror_source[10:] == (10, 11, 13, 12, 15, 14, 16)
    # the star's limbs trunk -> right hand and trunk -> left hand swap; x components negated
    assert s4.mirror_source[2:6] == (4, 5, 2, 3) and s4.mirror_sign[:4] == (-1.0, 1.0, -1.0, 1.0)


def test_blob_maps_of_the_mirror_image_come_back_with_a_vocabulary_of_its_own():
    task = BallGoalTask("detect", {"classes": ["goalpost", "robot", "ball"], "centre_anchored": ["ball"]})
    meta = task.head_meta()
    boxes = np.array([[11, 20, 31, 60], [50, 10, 58, 18], [90, 30, 120, 90]], np.float32)  # anchors off half cells (rounding ties)
    classes = ["goalpost", "ball", "robot"]
    mirror_boxes = boxes.copy()
    mirror_boxes[:, [0, 2]] = W - boxes[:, [2, 0]]
    plain = task.codec.encode(boxes, classes, set(classes), None, (H, W))
    mirror = task.codec.encode(mirror_boxes, classes, set(classes), None, (H, W))
    for name in ("heatmap", "size"):
        assert not np.allclose(mirror[name], plain[name])
        np.testing.assert_allclose(unmirror(mirror[name][None], meta.map(name))[0], plain[name], atol=1e-6)


def test_segmentation_logits_and_any_map_round_trip_exactly():
    meta = FieldLinesTask("seg", {"classes": ["background", "field"]}).head_meta()
    logits = np.random.default_rng(1).standard_normal((2, 2, H // 4, W // 4)).astype(np.float32)
    spec = meta.map("logits")
    assert spec.mirror_source == () and spec.length_channels == ()
    np.testing.assert_array_equal(unmirror(logits[:, :, :, ::-1], spec), logits)
    # a permutation with signs that is its own inverse: twice is the identity, bit for bit
    paf = RobotPoseTask("rp", {"limb_encoding": "paf"}).head_meta().map("s4")
    maps = np.random.default_rng(2).standard_normal((1, paf.channels, H // 4, W // 4)).astype(np.float32)
    np.testing.assert_array_equal(unmirror(unmirror(maps, paf), paf), maps)


def test_map_spec_rejects_a_wrong_flip_description():
    with pytest.raises(ValueError, match="not a permutation"):
        MapSpec("m", 3, mirror_source=(0, 0, 1))
    with pytest.raises(ValueError, match="one \\+1 or -1 per channel"):
        MapSpec("m", 2, mirror_sign=(1.0,))
    with pytest.raises(ValueError, match="no mirror of the limb"):
        mirror_channels(3, ((0, 1),), (0, 2, 1), "heatmap")  # the mirror (0, 2) is not a limb


@pytest.mark.parametrize("scale", [0.8, 1.25])
def test_a_scaled_pass_lines_up_with_the_plain_grid(scale):
    # input: channel 0 holds each pixel's x centre; after scaled_input pixel x' holds x'/scale
    xs = (np.arange(W, dtype=np.float32) + 0.5)[None, None, None, :].repeat(H, 2).repeat(3, 1)
    x = scaled_input(xs, scale)
    assert x.shape[2] % 32 == 0 and x.shape[3] % 32 == 0
    inner = slice(4, int(W * scale) - 4)
    expect = (np.arange(x.shape[3], dtype=np.float32)[inner] + 0.5) / scale
    np.testing.assert_allclose(x[0, 0, H // 2, inner], expect, atol=0.05 if scale < 1 else 1e-4)  # antialias: not exact when shrinking
    # maps of that pass holding their plain x / y come back onto the plain cell centres
    hs, ws = x.shape[2] // 4, x.shape[3] // 4
    gx = (np.arange(ws, dtype=np.float32) + 0.5) * 4 / scale
    gy = (np.arange(hs, dtype=np.float32) + 0.5) * 4 / scale
    maps = np.stack([np.broadcast_to(gx, (hs, ws)), np.broadcast_to(gy[:, None], (hs, ws))])[None]
    back = resample(maps, scale, x.shape[2:], 4, (H // 4, W // 4))
    cx = (np.arange(W // 4) + 0.5) * 4
    cy = (np.arange(H // 4) + 0.5) * 4
    np.testing.assert_allclose(back[0, 0, 2:-2, 2:-2], np.broadcast_to(cx[2:-2], (H // 4 - 4, W // 4 - 4)), atol=1e-3)
    np.testing.assert_allclose(back[0, 1, 2:-2, 2:-2], np.broadcast_to(cy[2:-2, None], (H // 4 - 4, W // 4 - 4)), atol=1e-3)


class MirrorEquivariant(nn.Module):
    """A real network whose outputs are exactly mirror-equivariant: one conv per map with
    kernel = stride (cells tile the input, so a mirrored input gives mirrored cells), its
    kernels built from the map's flip description: K_c = sign_c * mirror(K_source_c)."""

    def __init__(self, metas, seed=0):
        super().__init__()
        gen = torch.Generator().manual_seed(seed)
        self.convs = nn.ModuleDict()
        for meta in metas:
            for spec in meta.maps:
                conv = nn.Conv2d(3, spec.channels, spec.stride, spec.stride)
                src = spec.mirror_source or tuple(range(spec.channels))
                sign = spec.mirror_sign or (1.0,) * spec.channels
                w = torch.randn(conv.weight.shape, generator=gen) * 0.05
                for c in range(spec.channels):
                    p = src[c]
                    if p == c:  # symmetric (sign +1) or antisymmetric (sign -1) kernel
                        w[c] = (w[c] + sign[c] * w[c].flip(-1)) / 2
                    elif c < p:
                        w[p] = sign[p] * w[c].flip(-1)
                with torch.no_grad():
                    conv.weight.copy_(w)
                    conv.bias.copy_(torch.tensor([0.2 if s > 0 else 0.0 for s in sign]))  # an antisymmetric map has no offset
                self.convs[f"{meta.task}:{spec.name}"] = conv  # ModuleDict keys take no dot

    def forward(self, x):
        return {k.replace(":", "."): conv(x) for k, conv in self.convs.items()}


def test_a_mirror_equivariant_network_decodes_the_same_with_and_without_tta(repo_root):
    tasks = load_config(repo_root / "configs" / "tiny.yaml").tasks
    parser = FrameParser(tasks)
    runner = TorchRunner(MirrorEquivariant(parser.metas), channels_last=False)
    image = np.random.default_rng(3).integers(0, 256, (96, 128, 3), np.uint8)
    batch, lb = prepare(image, net_hw=(96, 128))
    plain = runner(batch)
    tta = TtaRunner(runner, parser.metas, TtaOptions(flip=True))(batch)
    assert set(tta) == set(plain)
    for key in plain:
        np.testing.assert_allclose(tta[key], plain[key], atol=1e-5)
    (a,), (b,) = parser.parse(plain, [lb]), parser.parse(tta, [lb])
    np.testing.assert_array_equal(a.segmentation, b.segmentation)
    assert a.to_dict() == b.to_dict()
    assert a.detections and a.robots  # something to compare
    # the check can fail: a network that is not equivariant changes under TTA
    runner.model.convs["ball_goal:heatmap"].weight.data[0, :, :, 0] += 1.0
    assert not np.allclose(TtaRunner(runner, parser.metas, TtaOptions(flip=True))(batch)["ball_goal.heatmap"], runner(batch)["ball_goal.heatmap"], atol=1e-3)


def test_tta_flags_are_checked():
    assert parse_tta("none") == TtaOptions()
    assert parse_tta("flip", "0.8,1,1.2,0.8") == TtaOptions(True, (0.8, 1.2))
    assert parse_tta("flip", "0.8,1.2").passes == 6
    for mode, scales, message in (("mirror", None, "--tta 'mirror': expected one of none, flip"), ("flip", "0.8,x", "--tta-scales '0.8,x'"), ("none", "0", "not a scale in")):
        with pytest.raises(ValueError, match=message):
            parse_tta(mode, scales)


@pytest.mark.parametrize("flags", [["--tta", "mirror"], ["--tta", "flip", "--tta-scales", "-1"]])
def test_a_bad_tta_flag_is_one_line_from_eval(flags, tiny_ckpt, tmp_path, capsys):
    assert main(["eval", "--checkpoint", str(tiny_ckpt), "--data", f"images:{tmp_path}", "--no-progress", *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: --tta"), err


def test_a_bad_tta_flag_is_one_line_from_infer(tiny_ckpt, tmp_path, capsys):
    import cv2

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((96, 128, 3), np.uint8))
    assert main(["infer", str(tmp_path), "--model", str(tiny_ckpt), "--no-progress", "--tta", "both"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: --tta 'both'"), err


def test_shipped_model_eval_with_tta_on_hrp_val_images(shared_data, repo_root, tmp_path, capsys):
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    if not (shared_data / "hrp").is_dir() or not model.is_file():
        pytest.skip("no HRP data or no shipped model")
    out = tmp_path / "metrics.json"
    argv = ["eval", "--checkpoint", str(model), "--source", "hrp", "--limit", "3", "--threads", "1", "--no-progress", "--json", str(out), "--overwrite"]
    assert main([*argv, "--tta", "flip", "--tta-scales", "1.2"]) == 0
    text = capsys.readouterr().out
    assert "test-time augmentation: flip + scales 1,1.2 (4 network passes per image)" in text
    result = json.loads(out.read_text())
    assert result["num_images"] == 3 and 0.0 <= result["robot_pose"]["AP"] <= 1.0


def test_infer_with_tta_writes_the_same_kind_of_results(tiny_ckpt, tmp_path):
    import cv2

    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(4)
    for i in range(2):
        cv2.imwrite(str(frames / f"{i}.png"), rng.integers(0, 256, (96, 128, 3), np.uint8))
    lines = {}
    for mode, flags in (("none", []), ("flip", ["--tta", "flip", "--tta-scales", "1.5"])):
        out = tmp_path / f"{mode}.jsonl"
        assert main(["infer", str(frames), "--model", str(tiny_ckpt), "--jsonl", str(out), "--threads", "1", "--no-progress", *flags]) == 0
        lines[mode] = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines["none"]) == len(lines["flip"]) == 2
    assert [sorted(r) for r in lines["none"]] == [sorted(r) for r in lines["flip"]]
    assert lines["none"] != lines["flip"]  # a random-weight network is no mirror image of itself
