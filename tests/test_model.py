"""Network contracts: parameter counts, output shapes, gradients, masks, pretrained loading."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from unified_net.core.config import load_config, validate_tree
from unified_net.core.labels import Boxes
from unified_net.core.registry import task_types
from unified_net.model.backbone import PretrainedMismatch, ResNet, load_pretrained
from unified_net.model.network import build_model, count_parameters, split_outputs
from unified_net.training.trainer import compute_losses


def test_paper_posenet_has_12_78_million_parameters(repo_root):
    cfg = load_config(repo_root / "configs" / "paper_pose.yaml")
    n = count_parameters(build_model(cfg))
    assert abs(n - 12.78e6) / 12.78e6 < 0.005, n


def test_single_scale_ablation_is_12_43_million():
    cfg = validate_tree({"tasks": {"robot_pose": {"multi_scale": False}}})
    n = count_parameters(build_model(cfg))
    assert abs(n - 12.43e6) / 12.43e6 < 0.005, n


@pytest.mark.parametrize("encoding,limb_ch", [("heatmap", 5), ("paf", 10)])
def test_output_shapes(encoding, limb_ch):
    cfg = validate_tree({"model": {"planes": 32}, "tasks": {"robot_pose": {"limb_encoding": encoding}, "ball_goal": {}, "field_lines": {}}})
    out = build_model(cfg)(torch.zeros(2, 3, 96, 128))
    assert out["robot_pose.s4"].shape == (2, limb_ch + 7, 24, 32)
    assert out["robot_pose.s2"].shape == (2, 7, 48, 64)
    assert out["ball_goal.heatmap"].shape == (2, 3, 24, 32)
    assert out["ball_goal.size"].shape == (2, 2, 24, 32)
    assert out["field_lines.logits"].shape == (2, 3, 24, 32)


def _tiny(tasks):
    return validate_tree({"model": {"planes": 16}, "tasks": {t: {} for t in tasks}, "train": {"channels_last": False}})


def _batch(samples, cfg, hw=(128, 160)):
    from unified_net.core.preprocess import normalize
    from unified_net.data.dataset import collate
    from unified_net.model.network import build_tasks

    tasks = build_tasks(cfg)
    items = []
    for s in samples:
        items.append((normalize(s.image[: hw[0], : hw[1]])[0], {n: t.encode(s, hw) for n, t in tasks.items()}))
    return tasks, collate(items)


@pytest.mark.parametrize("task", sorted(task_types()))
def test_every_parameter_of_a_labelled_head_gets_gradient(task):
    from toy_data import make_toy_samples

    cfg = _tiny([task])
    # Seeded: the size head's L1 gradient on a bias is a sum of signs over a few anchor cells,
    # which some initialisations (the RNG state earlier tests leave) balance to exactly zero.
    torch.manual_seed(0)
    model = build_model(cfg)
    tasks, (images, targets) = _batch(make_toy_samples(2), cfg)
    total, _, _ = compute_losses(model(images), targets, tasks)
    total.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert not missing, missing


@pytest.mark.parametrize("unlabelled", sorted(task_types()))
def test_unlabelled_task_gets_zero_loss_and_gradient(unlabelled):
    from toy_data import make_toy_samples

    cfg = _tiny(sorted(task_types()))
    model = build_model(cfg)
    samples = make_toy_samples(2)
    for s in samples:
        s.labels.pop({"robot_pose": "keypoints", "ball_goal": "boxes", "field_lines": "segmentation"}[unlabelled])
    tasks, (images, targets) = _batch(samples, cfg)
    total, logged, per_task = compute_losses(model(images), targets, tasks)
    assert per_task[unlabelled].item() == 0.0
    assert torch.isfinite(total)
    total.backward()
    head = model.heads[unlabelled]
    grads = [p.grad for p in head.parameters() if p.grad is not None]
    assert all(torch.all(g == 0) for g in grads)
    for name in task_types():
        if name != unlabelled:
            assert any(torch.any(p.grad != 0) for p in model.heads[name].parameters() if p.grad is not None), name


def test_no_ball_is_a_real_negative_but_unlabelled_class_counts_zero():
    from toy_data import make_toy_samples

    cfg = _tiny(["ball_goal"])
    s = make_toy_samples(1)[0]
    s.labels["boxes"] = Boxes(np.zeros((0, 4)), [], {"ball"})
    tasks, (images, targets) = _batch([s], cfg)
    t = targets["ball_goal"]
    assert t["class_weight"].tolist() == [[1.0, 0.0, 0.0]]
    assert float(t["heatmap"].abs().sum()) == 0.0
    model = build_model(cfg)
    _, logged, per_task = compute_losses(model(images), targets, tasks)
    assert per_task["ball_goal"].item() > 0  # the head is pushed towards "no ball here"


def _torchvision_style_state(arch: str) -> dict:
    state = ResNet(arch).state_dict()
    state["fc.weight"] = torch.zeros(1000, ResNet(arch).channels["layer4"])
    state["fc.bias"] = torch.zeros(1000)
    return state


def test_pretrained_torchvision_file_loads(tmp_path):
    path = tmp_path / "resnet18.pth"
    src = _torchvision_style_state("resnet18")
    torch.save(src, path)
    cfg = validate_tree({"model": {"pretrained": str(path)}, "tasks": {"robot_pose": {}}})
    logs = []
    model = build_model(cfg, log=logs.append)
    assert torch.equal(model.backbone.layer3[1].conv2.weight, src["layer3.1.conv2.weight"])
    assert "0 missing" in logs[0]


def test_pretrained_safetensors_with_prefix_loads(tmp_path):
    from safetensors.torch import save_file

    src = {f"module.{k}": v for k, v in _torchvision_style_state("resnet34").items()}
    path = tmp_path / "r34.safetensors"
    save_file(src, str(path))
    net = ResNet("resnet34")
    report = load_pretrained(net, path)
    assert report["missing"] == [] and report["unexpected"] == []
    assert torch.equal(net.conv1.weight, src["module.conv1.weight"])


def test_pretrained_file_of_another_architecture_is_refused(tmp_path):
    path = tmp_path / "resnet50.pth"
    torch.save(_torchvision_style_state("resnet50"), path)
    with pytest.raises(PretrainedMismatch, match="does not match resnet18"):
        load_pretrained(ResNet("resnet18"), path)
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(PretrainedMismatch, match="junk.pth"):
        load_pretrained(ResNet("resnet18"), junk)


def test_split_outputs_strips_prefix():
    out = {"a.x": 1, "a.y": 2, "ab.z": 3}
    assert split_outputs(out, "a") == {"x": 1, "y": 2}


def test_the_fused_keypoint_term_is_off_by_default_and_trains_both_scales():
    """robot_pose.fused_weight > 0 adds keypoints_fused (its weight times the keypoint loss of
    the averaged maps); its gradient reaches the stride-4 and the stride-2 output convs."""
    from toy_data import make_toy_samples

    samples = make_toy_samples(2)
    plain = _tiny(["robot_pose"])
    tasks, (images, targets) = _batch(samples, plain)
    torch.manual_seed(0)
    _, logged, _ = compute_losses(build_model(plain)(images), targets, tasks)
    assert not any("fused" in k for k in logged)
    tree = plain.model_dump()
    tree["tasks"]["robot_pose"] = {**tree["tasks"]["robot_pose"], "fused_weight": 2.0, "keypoint_loss": "focal"}
    cfg = validate_tree(tree)
    tasks, (images, targets) = _batch(samples, cfg)
    torch.manual_seed(0)
    model = build_model(cfg)
    outputs = model(images)
    _, logged, _ = compute_losses(outputs, targets, tasks)
    assert logged["robot_pose.keypoints_fused"] > 0
    # only the fused term, backwards: both scales' output convs get gradient
    tasks["robot_pose"].loss(split_outputs(outputs, "robot_pose"), targets["robot_pose"])["keypoints_fused"].backward()
    head = model.heads["robot_pose"]
    assert torch.any(head.s4[-1].weight.grad != 0) and torch.any(head.s2[-1].weight.grad != 0)
