"""Export: CPU-friendly rewrite (torch), ONNX Runtime parity through the parser, metadata,
INT8 quantization and the export CLI, on the tiny config with lively random weights."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import pytest
import torch
from torch import nn
from toy_data import make_toy_samples

from heads.folding import RewriteError, convt_as_conv
from unified_net.cli import export as export_cli
from unified_net.core.config import load_config, validate_tree
from unified_net.core.preprocess import prepare
from unified_net.core.vocab import KEYPOINT_NAMES, SKELETON
from unified_net.decode.parser import FrameParser
from unified_net.export.onnx_export import check_cpu_friendly, compare_outputs, cpu_friendly, export_onnx, read_metadata, torch_outputs
from unified_net.model.checkpoint import CheckpointError, save_checkpoint
from unified_net.model.network import build_model
from unified_net.runtime.onnx_runner import OnnxRunner
from unified_net.runtime.runners import load_runner

HW = (128, 160)


def lively(model: nn.Module, seed: int = 0) -> nn.Module:
    """Random weights with real structure: He-init convs (the paper's N(0, 0.001) decoder
    init gives near-constant maps), random BN statistics (so folding is tested), and output
    convs rescaled so every map varies around 0.3 with std 0.3: peaks above the parsers'
    thresholds exist, and the grouping finds robots."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                fan_in = m.weight[0].numel() if isinstance(m, nn.Conv2d) else m.weight[:, 0].numel()
                m.weight.normal_(0, (2 / fan_in) ** 0.5, generator=g)
                if m.bias is not None:
                    m.bias.uniform_(-0.1, 0.1, generator=g)
            elif isinstance(m, nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5, generator=g)
                m.running_var.uniform_(0.5, 2.0, generator=g)
                m.weight.uniform_(0.5, 1.5, generator=g)
                m.bias.uniform_(-0.2, 0.2, generator=g)
        model.eval()
        x = torch.from_numpy(np.concatenate([prepare(s.image, net_hw=HW)[0] for s in make_toy_samples(4, seed=seed)]))
        finals = {name: seq[-1] for name, seq in model.named_modules() if isinstance(seq, nn.Sequential) and name.startswith("heads.") and isinstance(seq[-1], nn.Conv2d)}
        for conv in finals.values():
            seen = []
            hook = conv.register_forward_hook(lambda mod, inp, out: seen.append(out))  # noqa: B023  (removed before the next turn)
            model(x)
            hook.remove()
            out = seen[0]
            std = out.std((0, 2, 3)).clamp(min=1e-6)
            conv.weight.mul_((0.3 / std).view(-1, 1, 1, 1))
            conv.bias.copy_(conv.bias * 0.3 / std - out.mean((0, 2, 3)) * 0.3 / std + 0.3)
    return model


@pytest.fixture(scope="module")
def tiny():
    cfg = load_config("configs/tiny.yaml")
    torch.manual_seed(0)
    return lively(build_model(cfg)), cfg


@pytest.fixture(scope="module")
def exported(tiny, tmp_path_factory):
    model, cfg = tiny
    path = tmp_path_factory.mktemp("onnx") / "tiny.onnx"
    export_onnx(model, cfg, path, HW)  # checks ORT against torch at batch 1 and 2 itself
    return path


def toy_batch(n: int, seed: int = 3):
    samples = make_toy_samples(n, seed=seed)
    prepared = [prepare(s.image, net_hw=HW) for s in samples]
    return np.concatenate([p[0] for p in prepared]), [p[1] for p in prepared]


def test_convt_as_conv_is_exact():
    ct = nn.ConvTranspose2d(5, 7, 3, 1, 1)
    x = torch.randn(2, 5, 9, 11)
    with torch.no_grad():
        assert torch.allclose(convt_as_conv(ct)(x), ct(x), atol=1e-6)
    with pytest.raises(RewriteError, match="stride-1"):
        convt_as_conv(nn.ConvTranspose2d(5, 7, 2, 2))


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"robot_pose": {"multi_scale": True, "limb_encoding": "paf", "s2_planes": 24}, "field_lines": {}},
        {"robot_pose": {"multi_scale": False}},
        {"robot_pose": {"s2_planes": 16, "keypoint_loss": "focal"}, "ball_goal": {"heatmap_loss": "focal"}},
    ],
    ids=["tiny", "paf", "single-scale", "focal"],
)
def test_cpu_friendly_matches_model(overrides):
    tree = load_config("configs/tiny.yaml").model_dump(mode="json")
    if overrides:
        tree["tasks"] = overrides
    cfg = validate_tree(tree)
    torch.manual_seed(1)
    model = lively(build_model(cfg), seed=1)
    fast = cpu_friendly(model, cfg)
    errors = check_cpu_friendly(model, fast, HW)
    assert set(errors) == set(torch_outputs(model, np.zeros((1, 3, *HW), np.float32)))
    assert max(errors.values()) < 1e-5
    names = [type(m).__name__ for m in fast.modules()]
    assert "ConvTranspose2d" not in names
    assert "BatchNorm2d" not in names  # folded, or a depthwise conv where it cannot be
    if cfg.tasks["robot_pose"]["multi_scale"]:
        assert fast.heads["robot_pose"].s2_step.in_channels % 16 == 0


def test_cpu_friendly_rewrite_changes_nothing_in_the_original(tiny):
    model, cfg = tiny
    before = {k: v.clone() for k, v in model.state_dict().items()}
    cpu_friendly(model, cfg)
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())


@pytest.mark.parametrize("batch", [1, 4])
def test_onnx_matches_torch_through_the_parser(tiny, exported, batch):
    model, cfg = tiny
    x, lbs = toy_batch(batch)
    ref = torch_outputs(model, x)
    got = OnnxRunner(exported, threads=2)(x)
    assert list(got) == list(ref)  # output names are the model's keys, in order
    errors = compare_outputs(got, ref)
    assert max(errors.values()) < 1e-4, errors
    parser = FrameParser(cfg.tasks)
    want, have = parser.parse(ref, lbs), parser.parse(got, lbs)
    assert sum(len(f.detections) for f in want) > 0 and sum(len(f.robots) for f in want) > 0, "maps too flat to test the parser"
    for a, b in zip(want, have):
        assert [d.cls for d in a.detections] == [d.cls for d in b.detections]
        for da, db in zip(a.detections, b.detections):
            assert abs(da.x - db.x) < 0.5 and abs(da.y - db.y) < 0.5
        assert len(a.robots) == len(b.robots)
        for ra, rb in zip(a.robots, b.robots):
            assert np.array_equal(ra.present(), rb.present())
            assert np.abs(ra.keypoints[:, :2] - rb.keypoints[:, :2]).max() < 0.5
        assert np.mean(a.segmentation == b.segmentation) > 0.999


def test_export_leaves_out_the_stride2_branch_the_decoding_does_not_read(tiny, tmp_path):
    """robot_pose.fuse_s2 False: the ONNX graph has no robot_pose.s2 (and fewer nodes), every
    other map as torch computes it, and the parser gives the full torch model's robots."""
    model, cfg = tiny
    tree = cfg.model_dump(mode="json")
    tree["tasks"]["robot_pose"] = {**tree["tasks"]["robot_pose"], "fuse_s2": False}
    lean_cfg = validate_tree(tree)
    path = export_onnx(model, lean_cfg, tmp_path / "lean.onnx", HW)
    x, lbs = toy_batch(2)
    ref = torch_outputs(model, x)
    got = OnnxRunner(path, threads=2)(x)
    assert "robot_pose.s2" in ref and list(got) == [k for k in ref if k != "robot_pose.s2"]
    assert max(compare_outputs(got, {k: ref[k] for k in got}).values()) < 1e-4
    import onnx

    full = export_onnx(model, cfg, tmp_path / "full.onnx", HW)
    assert len(onnx.load(str(path)).graph.node) < len(onnx.load(str(full)).graph.node)
    parser = FrameParser(lean_cfg.tasks)
    want, have = parser.parse(ref, lbs), parser.parse(got, lbs)
    assert sum(len(f.robots) for f in want) > 0
    for a, b in zip(want, have):
        assert len(a.robots) == len(b.robots)
        for ra, rb in zip(a.robots, b.robots):
            assert np.abs(ra.keypoints - rb.keypoints).max() < 1e-3
    # the INT8 graph quantizes the lean graph as it does the full one
    from unified_net.export.onnx_export import relative_error
    from unified_net.export.quantize import CalibrationFrame, quantize_int8

    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(9, seed=5)]
    int8 = OnnxRunner(quantize_int8(path, tmp_path / "lean.int8.onnx", frames))
    assert int8.output_names == list(got)
    assert max(relative_error(int8(x)[k], got[k]) for k in got) < 0.15
    # and the fused decoding does read s2: it finds other robots on the same maps
    def skeletons(frame):
        return np.stack([r.keypoints for r in frame.robots]) if frame.robots else np.zeros((0, 6, 3))

    fused = FrameParser(cfg.tasks).parse(ref, lbs)
    assert any(skeletons(a).shape != skeletons(b).shape or np.abs(skeletons(a) - skeletons(b)).max() > 1e-3 for a, b in zip(fused, want))


def test_onnx_takes_other_sizes(tiny, exported):
    model, _ = tiny
    x = np.random.default_rng(0).standard_normal((2, 3, 96, 224)).astype(np.float32)
    got = OnnxRunner(exported)(x)
    assert got["robot_pose.s2"].shape == (2, 7, 48, 112)
    assert max(compare_outputs(got, torch_outputs(model, x)).values()) < 1e-4
    with pytest.raises(ValueError, match="multiples of 32"):
        OnnxRunner(exported)(np.zeros((1, 3, 100, 128), np.float32))


def test_spinning_modes_give_the_same_outputs(exported):
    x = np.random.default_rng(1).standard_normal((1, 3, *HW)).astype(np.float32)
    want = OnnxRunner(exported, threads=2, spinning="always")(x)
    for mode in ("in-run", "never"):
        got = OnnxRunner(exported, threads=2, spinning=mode)(x)
        assert max(compare_outputs(got, want).values()) < 1e-5, mode
    with pytest.raises(ValueError, match="spinning must be one of"):
        OnnxRunner(exported, spinning="sometimes")


def test_metadata_makes_the_onnx_file_self_contained(tiny, exported):
    _, cfg = tiny
    meta = read_metadata(exported)
    assert meta["graph"] == "cpu-friendly"
    assert meta["keypoint_names"] == list(KEYPOINT_NAMES)
    assert meta["skeleton"] == [list(limb) for limb in SKELETON]
    assert meta["class_names"]["ball_goal"] == cfg.tasks["ball_goal"]["classes"]
    assert meta["input"]["color"] == "RGB" and (meta["input"]["height"], meta["input"]["width"]) == HW
    assert np.allclose(meta["input"]["mean"], [0.485, 0.456, 0.406]) and np.allclose(meta["input"]["std"], [0.229, 0.224, 0.225])
    runner, loaded, _ = load_runner(exported, threads=1)
    assert isinstance(runner, OnnxRunner) and runner.metadata["config"] == meta["config"]
    assert loaded.model_dump() == cfg.model_dump()


def test_int8_quantization_close_to_fp32(tiny, exported, tmp_path):
    from unified_net.export.onnx_export import relative_error
    from unified_net.export.quantize import CalibrationFrame, compare_int8, quantize_int8

    _, cfg = tiny
    frames = [CalibrationFrame(s.image_id, *prepare(s.image, net_hw=HW), s) for s in make_toy_samples(9, seed=5)]
    q = quantize_int8(exported, tmp_path / "tiny.int8.onnx", frames)
    fp32, int8 = OnnxRunner(exported), OnnxRunner(q)
    assert read_metadata(q)["graph"] == "int8" and int8.output_names == fp32.output_names
    x = prepare(make_toy_samples(1, seed=6)[0].image, net_hw=HW)[0]
    errors = [relative_error(b, a) for a, b in zip(fp32(x).values(), int8(x).values())]
    assert 0 < min(errors) and max(errors) < 0.15, errors  # really quantized, and close
    result = compare_int8(fp32, int8, make_toy_samples(3, seed=6), cfg, "toy")
    assert result.images == 3 and {"pose AP", "detection F1", "IoU field"} <= set(result.metrics)  # toy samples carry every label
    lines = result.lines()
    assert lines[0].startswith("INT8 vs FP32 on 3 labelled images (toy)") and len(lines) == 2 + len(result.metrics)
    assert all(line.split()[-1] in ("PASS", "MISS") for line in lines[2:])


def test_export_cli_with_int8(tiny, tmp_path, capsys):
    model, cfg = tiny
    ckpt = tmp_path / "tiny.pt"
    save_checkpoint(ckpt, model, cfg)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, s in enumerate(make_toy_samples(8, seed=7)):
        cv2.imwrite(str(folder / f"{i:02d}.png"), s.image)
    parser = argparse.ArgumentParser()
    export_cli.add_arguments(parser)
    out = tmp_path / "model.onnx"
    args = parser.parse_args(["--checkpoint", str(ckpt), "--out", str(out), "--height", "96", "--width", "128", "--int8", "--calib", str(folder),
                              "--calib", "synthetic:generate", "--calib-frames", "10", "--compare", "synthetic:generate", "--compare-limit", "3"])
    assert export_cli.run(args) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "calibrated on 10 frames; in float: decoder.conv3, decoder.lat2" in text  # 5 from each --calib; the default float convs
    # The long steps report as plain lines (stderr is not a terminal here): every calibration pass, both comparison passes.
    for line in ("int8 calibration: 50/50 (100 %) frame", "int8 compare: FP32: 3/3 (100 %) img", "int8 compare: INT8: 3/3 (100 %) img"):
        assert line in captured.err, captured.err
    assert "INT8 vs FP32 on 3 labelled images (synthetic:generate)" in text and "pose AP" in text and "F1 ball" in text
    assert read_metadata(out)["input"]["height"] == 96
    _, loaded, _ = load_runner(export_cli.int8_path(out))
    assert json.dumps(loaded.tasks, sort_keys=True) == json.dumps(cfg.tasks, sort_keys=True)


def test_export_cli_errors(tmp_path):
    parser = argparse.ArgumentParser()
    export_cli.add_arguments(parser)
    with pytest.raises(ValueError, match="--calib, --compare and --int8-float belong to --int8"):
        export_cli.run(parser.parse_args(["--checkpoint", "x.pt", "--out", str(tmp_path / "m.onnx"), "--calib", "synthetic:generate"]))
    with pytest.raises(CheckpointError, match="not found"):
        export_cli.run(parser.parse_args(["--checkpoint", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "m.onnx")]))
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(CheckpointError, match="bad.onnx"):
        OnnxRunner(bad)
    with pytest.raises(CheckpointError, match="unknown model file type"):
        load_runner(tmp_path / "model.bin")


def test_calibration_takes_exactly_calib_frames_shared_over_the_sources(tmp_path):
    """--calib-frames N is N frames: equal shares, a short source's rest taken by the sources
    after it, and no source past the count read (16 over 11 sources gave 18 before)."""
    from unified_net.export.quantize import calibration_frames

    folders = []
    for n_images, name in ((1, "one"), (9, "nine"), (9, "nine_b")):
        folder = tmp_path / name
        folder.mkdir()
        for i, s in enumerate(make_toy_samples(n_images, seed=3)):
            cv2.imwrite(str(folder / f"{i:02d}.png"), s.image)
        folders.append(str(folder))
    ids = [f.image_id for f in calibration_frames(folders, (64, 64), 9)]
    assert len(ids) == 9  # 1 (all it has) + 4 + 4
    assert len(calibration_frames(folders, (64, 64), 2)) == 2  # 1 + 1, the third folder not needed
    assert len(calibration_frames(folders[1:] * 6, (64, 64), 16)) == 16  # 12 sources: 2 x 4 + 1 x 8
    assert len(calibration_frames(folders, (64, 64), 100)) == 19  # all there is
