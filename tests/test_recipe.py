"""The training recipe's pieces: focal and weighted losses, sigmoid heads, per-class operating
points, crops at the inference scale, starting from another model's weights, HRP robot boxes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml
from toy_data import make_toy_samples

from heads.common import focal_loss, gaussian_peaks, heatmap_peaks, weighted_mse
from unified_net.core.config import AugmentConfig, SourceConfig, validate_tree
from unified_net.core.labels import Boxes
from unified_net.core.preprocess import Letterbox
from unified_net.core.sample import Sample
from unified_net.data.augment import Augmenter
from unified_net.decode.parser import FrameParser
from unified_net.model.checkpoint import load_init_weights, save_checkpoint
from unified_net.model.network import build_model
from unified_net.training.trainer import Trainer

FOCAL_TASKS = {
    "robot_pose": {"s2_planes": 16, "keypoint_loss": "focal", "limb_loss": "mse_per_mass"},
    "ball_goal": {"heatmap_loss": "focal"},
    "field_lines": {},
}


def tiny_tree(tasks=None, **train):
    tree = {
        "model": {"planes": 32, "input": {"height": 128, "width": 128, "test_short_side": 128}},
        "tasks": tasks or FOCAL_TASKS,
        "data": {"augment": {"enabled": False}},
        "train": {"batch_size": 4, "lr": 2e-3, "epochs": 1000, "threads": 1, "seed": 0, **train},
    }
    return yaml.safe_load(yaml.safe_dump(tree))


def one_blob(centre=(10.3, 7.6), hw=(16, 24)) -> torch.Tensor:
    return torch.from_numpy(gaussian_peaks(np.array([centre], np.float32), np.array([2.0], np.float32), hw))[None, None]


def test_heatmap_peaks_mark_the_cell_nearest_an_off_grid_centre():
    target = one_blob((10.3, 7.6))
    peaks = heatmap_peaks(target)
    assert peaks.sum() == 1 and peaks[0, 0, 8, 10] == 1  # row 8 = round(7.6), column 10 = round(10.3)
    assert target.max() < 1  # the Gaussian never reaches 1 between cells: why peaks are local maxima


def test_focal_loss_rewards_the_right_map_and_ignores_masked_cells():
    target = one_blob()
    mask = torch.ones_like(target[:, :1])
    good = torch.where(heatmap_peaks(target) > 0, 0.95, 0.01 * torch.ones_like(target))
    blank = torch.full_like(target, 0.5)
    assert focal_loss(good, target, mask).item() < 0.05 * focal_loss(blank, target, mask).item()
    # A false blob far from the object costs; masked away it costs nothing.
    false = good.clone()
    false[..., 2, 20] = 0.9
    assert focal_loss(false, target, mask).item() > focal_loss(good, target, mask).item() + 1.0
    mask[..., 2, 20] = 0
    assert focal_loss(false, target, mask).item() == pytest.approx(focal_loss(good, target, mask).item())
    # A map without objects still learns "nothing here" (normalised by at least one peak).
    empty = torch.zeros_like(target)
    assert focal_loss(blank, empty, torch.ones_like(mask)).item() > 1.0


def test_focal_loss_gradient_raises_the_peak_and_lowers_the_background():
    target = one_blob()
    pred = torch.full_like(target, 0.3).requires_grad_(True)
    focal_loss(pred, target, torch.ones_like(target)).sum().backward()
    peak = heatmap_peaks(target) > 0
    assert (pred.grad[peak] < 0).all()  # descent raises the peak
    far = target < 0.01
    assert (pred.grad[far] > 0).all()  # and lowers the background


def test_weighted_mse_weighs_the_foreground():
    target = one_blob()
    mask = torch.ones_like(target)
    zero = torch.zeros_like(target)
    plain, weighted = weighted_mse(zero, target, mask, 0.0), weighted_mse(zero, target, mask, 10.0)
    assert plain.item() == pytest.approx(((target) ** 2).mean().item(), rel=1e-6)
    assert weighted.item() > 5 * plain.item()


def test_focal_heads_output_probabilities_and_start_at_the_prior():
    cfg = validate_tree(tiny_tree())
    model = build_model(cfg).eval()
    with torch.no_grad():
        out = model(torch.randn(1, 3, 128, 128))
    heat = out["ball_goal.heatmap"]
    assert 0 < heat.min() and heat.max() < 1 and abs(heat.mean().item() - 0.1) < 0.05
    s4, s2 = out["robot_pose.s4"], out["robot_pose.s2"]
    keypoints = s4[:, 5:11]
    assert 0 < keypoints.min() and keypoints.max() < 1 and abs(keypoints.mean().item() - 0.1) < 0.05
    assert 0 < s2[:, :6].min() and s2[:, :6].max() < 1
    activated = model.heads["robot_pose"].activate_s4(torch.full((1, 12, 2, 2), 5.0))
    assert torch.all(activated[:, :5] == 5) and torch.all(activated[:, 11] == 5)  # limbs and background stay linear
    assert torch.all(activated[:, 5:11] < 1)


@pytest.mark.parametrize("keypoint_loss", ["focal", "weighted_mse"])
def test_training_with_the_new_losses_halves_every_task_loss(tmp_path, keypoint_loss):
    from test_train import overfit_halves_every_task_loss

    tasks = {**FOCAL_TASKS, "robot_pose": {**FOCAL_TASKS["robot_pose"], "keypoint_loss": keypoint_loss}}
    overfit_halves_every_task_loss(validate_tree(tiny_tree(tasks, max_steps=60)), tmp_path)


def test_limb_weight_scales_only_the_limb_term():
    from unified_net.core.registry import task_class

    cfg = validate_tree(tiny_tree())
    model = build_model(cfg).eval()
    sample = make_toy_samples(1)[0]
    assert "keypoints" in sample.labels and len(sample.labels["keypoints"].xyv)
    terms = {}
    for weight in (1.0, 3.0):
        task = task_class("robot_pose")("robot_pose", {**FOCAL_TASKS["robot_pose"], "limb_weight": weight})
        targets = {k: torch.as_tensor(v)[None] for k, v in task.encode(sample, (128, 128)).items()}
        with torch.no_grad():
            out = model(torch.randn(1, 3, 128, 128, generator=torch.Generator().manual_seed(0)))
        terms[weight] = task.loss({k.split(".", 1)[1]: v for k, v in out.items() if k.startswith("robot_pose.")}, targets)
    assert terms[1.0]["limbs"] > 0
    assert torch.isclose(terms[3.0]["limbs"], 3 * terms[1.0]["limbs"])
    assert torch.equal(terms[3.0]["keypoints_s4"], terms[1.0]["keypoints_s4"])


def test_paf_limb_loss_per_mass_does_not_depend_on_the_limbs_direction():
    """PAF targets are signed: a mirrored image (every limb pointing the other way) must cost the
    same, which a mass taken as the plain sum (negative, clamped to 1) did not."""
    from unified_net.core.registry import task_class

    task = task_class("robot_pose")("robot_pose", {"limb_encoding": "paf", "limb_loss": "mse_per_mass"})
    sample = make_toy_samples(1)[0]
    target = torch.as_tensor(task.encode(sample, (128, 128))["limbs"])[None]
    assert target.sum() > 1 and target.abs().sum() > 2, target.abs().sum()
    pred = torch.randn(target.shape, generator=torch.Generator().manual_seed(0)) * 0.1
    mask = torch.ones(1, 1, *target.shape[2:])
    forward, mirrored = task.limb_terms(pred, target, mask), task.limb_terms(-pred, -target, mask)
    assert torch.allclose(forward, mirrored), (forward, mirrored)
    assert forward.item() < 10.0, forward  # on the per-mass scale, not a sum over cells


def test_per_class_thresholds_are_operating_points_of_the_parser():
    heat = np.zeros((1, 3, 16, 16), np.float32)
    heat[0, 0, 4, 4] = 0.45  # ball
    heat[0, 2, 10, 10] = 0.45  # robot
    lb = Letterbox(scale=1.0, orig_h=64, orig_w=64, net_h=64, net_w=64)
    shared = FrameParser({"ball_goal": {"threshold": 0.4}}).parse({"ball_goal.heatmap": heat}, [lb])[0]
    assert sorted(d.cls for d in shared.detections) == ["ball", "robot"]
    per_class = FrameParser({"ball_goal": {"threshold": {"ball": 0.5, "goalpost": 0.3, "robot": 0.4}}}).parse({"ball_goal.heatmap": heat}, [lb])[0]
    assert [d.cls for d in per_class.detections] == ["robot"]
    cfg = validate_tree(tiny_tree({"ball_goal": {"threshold": {"ball": 0.5}}}))
    assert cfg.tasks["ball_goal"]["threshold"] == {"ball": 0.5}


def test_crops_at_the_inference_scale_keep_object_sizes():
    image = np.zeros((480, 640, 3), np.uint8)
    box = np.array([[300, 200, 320, 220]], np.float32)  # a 20 px ball near the centre
    sample = Sample(image=image, labels={"boxes": Boxes(box, ["ball"], {"ball"})})
    fixed = dict(flip=0.0, scale=(1.0, 1.0), rotation=0.0, translation=0.0, brightness=0, contrast=0, saturation=0, hue=0, blur=0, noise=0)
    canvas = Augmenter(AugmentConfig(**fixed), (192, 256), seed=0)(sample, np.random.default_rng(0))
    crop = Augmenter(AugmentConfig(**fixed, scale_reference="inference"), (192, 256), seed=0, test_short_side=288)(sample, np.random.default_rng(0))
    size = lambda s: float(s.labels["boxes"].xyxy[0, 2] - s.labels["boxes"].xyxy[0, 0])  # noqa: E731
    assert size(canvas) == pytest.approx(20 * 0.4, abs=0.1)  # letterbox fit: 640 -> 256
    assert size(crop) == pytest.approx(20 * 0.6, abs=0.1)  # inference size: 480 -> 288
    # The window roams over the whole 384x288 image: over many draws the ball lands all over the
    # canvas and sometimes outside it (cropped away).
    aug = Augmenter(AugmentConfig(**fixed, scale_reference="inference"), (192, 256), seed=0, test_short_side=288)
    xs = [aug(sample, np.random.default_rng(i)).labels["boxes"].xyxy for i in range(40)]
    centres = [float(b[0, 0] + b[0, 2]) / 2 for b in xs if len(b)]
    assert max(centres) - min(centres) > 80
    # whole_share: that share of the samples is letterboxed whole, as with "canvas".
    whole = Augmenter(AugmentConfig(**fixed, scale_reference="inference", whole_share=1.0), (192, 256), seed=0, test_short_side=288)
    assert size(whole(sample, np.random.default_rng(0))) == pytest.approx(20 * 0.4, abs=0.1)
    with pytest.raises(ValueError, match="test_short_side"):
        Augmenter(AugmentConfig(scale_reference="inference"), (192, 256), seed=0)


def test_init_loads_matching_weights_and_keeps_fresh_prefixes(tmp_path):
    cfg = validate_tree(tiny_tree())
    torch.manual_seed(0)
    source = build_model(cfg)
    save_checkpoint(tmp_path / "src.pt", source, cfg)
    torch.manual_seed(1)
    target = build_model(cfg)
    fresh_before = target.heads["ball_goal"].heatmap[2].weight.clone()
    report = load_init_weights(target, tmp_path / "src.pt", ["heads.ball_goal.heatmap.2"])
    assert report["fresh"] == ["heads.ball_goal.heatmap.2.weight", "heads.ball_goal.heatmap.2.bias"]
    assert not report["missing"] and not report["mismatched"]
    assert torch.equal(target.backbone.conv1.weight, source.backbone.conv1.weight)
    assert torch.equal(target.heads["ball_goal"].heatmap[2].weight, fresh_before)
    # Another architecture: the tensors of other shapes are reported, the rest still loads.
    other = validate_tree({**tiny_tree(), "model": {"planes": 48, "input": {"height": 128, "width": 128, "test_short_side": 128}}})
    report = load_init_weights(build_model(other), tmp_path / "src.pt")
    assert report["mismatched"] and any(k.startswith("backbone.") for k in report["loaded"])
    # Through the trainer: train.init names the file.
    trainer = Trainer(validate_tree(tiny_tree(max_steps=1, init=str(tmp_path / "src.pt"))), tmp_path / "run", train_sources=[make_toy_samples(4)], progress=False, log=lambda *a: None)
    assert torch.equal(trainer.model.decoder.lat1.weight, source.decoder.lat1.weight)


def test_hrp_poses_become_robot_boxes_where_the_whole_robot_is_labelled(shared_data):
    from unified_net.data.sources import load_source

    spec = SourceConfig(kind="coco_keypoints", path=str(shared_data / "hrp" / "robot_keypoints_train.json"), limit=60, options={"robot_boxes": True})
    samples = load_source(spec, max_bad_fraction=0.05)
    labelled = [s for s in samples if s.labels["boxes"].labelled]
    assert 0 < len(labelled) <= len(samples)
    for s in labelled:
        assert s.labels["boxes"].labelled == frozenset({"robot"}) and len(s.labels["boxes"].xyxy) == len(s.labels["keypoints"].xyv)
        feet = s.labels["keypoints"].xyv[:, 4:6]
        bottoms = s.labels["boxes"].xyxy[:, 3]
        lowest = np.where(feet[..., 2] > 0, feet[..., 1], -np.inf).max(1)
        assert np.all(bottoms >= lowest - 1e-3)  # the anchor (bottom centre) is at the feet or below
    plain = load_source(SourceConfig(kind="coco_keypoints", path=spec.path, limit=5), max_bad_fraction=0.05)
    assert all(not s.labels["boxes"].labelled for s in plain)
