"""Inputs that used to end in a stack trace, or in a message naming neither file nor key, are
one line naming the file and the problem, with exit code 2 (real files: an ONNX model exported
by torch, a safetensors file, COCO JSON with real PNGs, the real CLI)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from unified_net.cli.main import main
from unified_net.core.config import SourceConfig, load_config
from unified_net.data.sources import load_source
from unified_net.model.checkpoint import save_checkpoint
from unified_net.model.network import UnifiedNet


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory, repo_root):
    cfg = load_config(repo_root / "configs" / "tiny.yaml")
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_checkpoint(path, UnifiedNet(cfg).eval(), cfg)
    return path


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_eval_and_export_given_an_onnx_model_say_what_it_is(tmp_path, capsys):
    onnx_path = tmp_path / "model.onnx"
    torch.onnx.export(torch.nn.Conv2d(3, 4, 3).eval(), (torch.zeros(1, 3, 32, 32),), str(onnx_path), dynamo=False)
    expected = f"error: {onnx_path}: an ONNX model, not a checkpoint; this command needs the .pt or .safetensors it was exported from (infer runs .onnx files with --model)"
    assert main(["eval", "--checkpoint", str(onnx_path), "--data", f"images:{tmp_path}", "--no-progress"]) == 2
    assert one_line(capsys) == expected
    assert main(["export", "--checkpoint", str(onnx_path), "--out", str(tmp_path / "again.onnx")]) == 2
    assert one_line(capsys) == expected


def test_safetensors_with_broken_metadata_names_the_file(tmp_path, capsys):
    path = tmp_path / "model.safetensors"
    save_file({"w": torch.zeros(2)}, str(path), metadata={"config": "{broken", "metadata": "{}"})
    assert main(["export", "--checkpoint", str(path), "--out", str(tmp_path / "m.onnx")]) == 2
    err = one_line(capsys)
    assert err.startswith(f"error: {path}: the unified-net metadata (config/metadata) is not valid JSON (")


def _coco(tmp_path, images, annotations) -> str:
    (tmp_path / "images").mkdir(exist_ok=True)
    for name in ("a.png", "b.png"):
        cv2.imwrite(str(tmp_path / "images" / name), np.full((120, 160, 3), 90, np.uint8))
    cat = {"id": 1, "name": "robot", "keypoints": ["head", "trunk", "right_hand", "left_hand", "right_foot", "left_foot"]}
    path = tmp_path / "ann.json"
    path.write_text(json.dumps({"images": images, "annotations": annotations, "categories": [cat]}))
    return str(path)


def test_coco_image_without_file_name_is_one_line(tmp_path, tiny_ckpt, capsys):
    ann = _coco(tmp_path, [{"id": 1, "file_name": "a.png"}, {"id": 2}], [])
    assert main(["eval", "--checkpoint", str(tiny_ckpt), "--data", f"coco_keypoints:{ann}", "--no-progress"]) == 2
    assert one_line(capsys) == f"error: {ann}: images[1] needs an 'id' and a 'file_name' (a COCO image entry)"


def test_coco_crowd_without_segmentation_and_ragged_keypoints_are_bad_records(tmp_path):
    images = [{"id": 1, "file_name": "a.png"}, {"id": 2, "file_name": "b.png"}]
    anns = [{"id": 7, "image_id": 1, "category_id": 1, "iscrowd": 1},
            {"id": 8, "image_id": 2, "category_id": 1, "keypoints": [[1, 2], [3]]}]
    ann = _coco(tmp_path, images, anns)
    samples = load_source(SourceConfig(kind="coco_keypoints", path=ann), progress=False, max_bad_fraction=1.0)
    assert len(samples) == 0
    assert samples.skipped[0].startswith(f"{ann} image a.png: unreadable or missing crowd segmentation (")
    assert samples.skipped[1] == f"{ann} image b.png: annotation 8: keypoints are not a flat list of numbers"


def test_outputs_that_cannot_be_written_are_one_line(tmp_path, tiny_ckpt, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("in the way")
    assert main(["synth", "--out", str(blocker / "ds"), "--count", "1", "--width", "64", "--height", "48", "--no-progress"]) == 2
    assert one_line(capsys) == f"error: --out {blocker / 'ds'}: cannot write into {blocker}"
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(blocker / "m.onnx")]) == 2
    assert one_line(capsys) == f"error: --out {blocker / 'm.onnx'}: cannot write into {blocker}"
    assert blocker.read_text() == "in the way"


def test_bad_int8_data_fails_in_one_line_before_the_export(tmp_path, tiny_ckpt, capsys):
    bad_log = tmp_path / "broken.mcap"
    bad_log.write_bytes(b"\x89MCAP")  # 5 bytes: the start of a magic, nothing else
    out = tmp_path / "m.onnx"
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--int8", "--calib", str(bad_log), "--compare", "synthetic:generate"]) == 2
    assert str(bad_log) in one_line(capsys)
    # Comparison data without labels of the model's tasks is refused before the export too.
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        cv2.imwrite(str(frames / f"{i}.png"), np.full((96, 128, 3), 90, np.uint8))
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--int8", "--calib", str(frames), "--compare", f"images:{frames}"]) == 2
    assert "carries no labels (no boxes, keypoints, masks or points)" in one_line(capsys)
    assert sorted(tmp_path.iterdir()) == sorted([bad_log, frames])  # no output written
    # A float-module name that names no part of the model: refused before the FP32 export.
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--int8", "--calib", str(frames), "--int8-float", "nonsense.layer"]) == 2
    assert "--int8-float nonsense.layer: no layer of the model is named so (its modules: backbone, decoder, heads)" in one_line(capsys)
    assert sorted(tmp_path.iterdir()) == sorted([bad_log, frames])


def test_nan_weights_are_named_in_a_warning(tmp_path, repo_root, capsys):
    cfg = load_config(repo_root / "configs" / "tiny.yaml")
    model = UnifiedNet(cfg)
    name, param = next(iter(model.named_parameters()))
    with torch.no_grad():
        param.fill_(float("nan"))  # as a diverged training run leaves it
    path = tmp_path / "diverged.pt"
    save_checkpoint(path, model, cfg)
    log = repo_root / "logs" / "sample_match.mcap"
    assert main(["infer", str(log), "--model", str(path), "--end", "0.2", "--jsonl", str(tmp_path / "out.jsonl"), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"warning: {path}: 1 weight tensors hold NaN or inf (e.g. {name}); the network's outputs are meaningless" in err
    assert "frames had non-finite network outputs (NaN or inf)" in err


def test_non_finite_onnx_outputs_are_a_warning(tmp_path, tiny_ckpt, repo_root, capsys):
    import onnx
    from onnx import numpy_helper

    good = tmp_path / "good.onnx"
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(good)]) == 0
    log = repo_root / "logs" / "sample_match.mcap"
    args = ["--end", "0.2", "--jsonl", str(tmp_path / "out.jsonl"), "--threads", "1", "--no-progress", "--overwrite"]
    assert main(["infer", str(log), "--model", str(good), *args]) == 0
    assert "non-finite" not in capsys.readouterr().err
    model = onnx.load(str(good))
    init = max(model.graph.initializer, key=lambda t: int(np.prod(t.dims)))  # a conv's weights
    init.CopyFrom(numpy_helper.from_array(np.full(numpy_helper.to_array(init).shape, np.nan, np.float32), init.name))
    bad = tmp_path / "bad.onnx"
    onnx.save(model, str(bad))
    assert main(["infer", str(log), "--model", str(bad), *args]) == 0
    err = capsys.readouterr().err
    frames = len((tmp_path / "out.jsonl").read_text().splitlines())
    assert frames > 0 and f"warning: {frames} of {frames} frames had non-finite network outputs (NaN or inf)" in err and str(bad) in err
