"""The GPU recipe on the CPU with a tiny schedule: pack -> train from the pack -> weight shards
of bounded size -> one model file that loads and predicts like the trained checkpoint."""

from __future__ import annotations

import json
import zipfile

import cv2
import numpy as np
import pytest
import torch
import yaml
from toy_data import make_toy_samples

from unified_net.core.config import SourceConfig
from unified_net.data.pack import read_pack, write_pack
from unified_net.data.sources import DataError, load_source
from unified_net.export.onnx_export import relative_error
from unified_net.model.checkpoint import load_model
from unified_net.training import gpu_recipe


def test_pack_round_trip_scales_labels_and_keeps_masks(tmp_path):
    samples = make_toy_samples(3, seed=4)  # 160x128
    stats = write_pack(tmp_path / "p.zip", [("toy", samples)], short_side=64)
    assert stats["samples"] == 3 and stats["per_source"] == {"toy": 3}
    back = read_pack(tmp_path / "p.zip")
    for a, b in zip(samples, back):
        assert b.image.shape == (64, 80, 3)
        assert np.allclose(b.labels["boxes"].xyxy, a.labels["boxes"].xyxy * 0.5, atol=1e-4)
        assert np.allclose(b.labels["keypoints"].xyv[..., :2], a.labels["keypoints"].xyv[..., :2] * 0.5, atol=1e-4)
        assert b.labels["segmentation"].values.shape == (64, 80) and set(np.unique(b.labels["segmentation"].values)) <= set(np.unique(a.labels["segmentation"].values))
        assert b.labels["boxes"].labelled == a.labels["boxes"].labelled and b.labels["boxes"].classes == a.labels["boxes"].classes
    names = zipfile.ZipFile(tmp_path / "p.zip").namelist()
    assert "index.json" in names and all(n.endswith((".jpg", ".png", ".json")) for n in names)  # plain data only


def test_packed_source_kind_and_its_errors(tmp_path):
    write_pack(tmp_path / "p.zip", [("a", make_toy_samples(2, seed=1)), ("b", make_toy_samples(3, seed=2))], short_side=128)
    got = load_source(SourceConfig(kind="packed", path=str(tmp_path / "p.zip"), name="b", options={"source": "b"}))
    assert len(got) == 3 and {s.source for s in got} == {"b"}
    with pytest.raises(DataError, match="no source named 'c'.*a, b"):
        load_source(SourceConfig(kind="packed", path=str(tmp_path / "p.zip"), options={"source": "c"}))
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(DataError, match="junk.zip: not a unified-net data pack"):
        load_source(SourceConfig(kind="packed", path=str(tmp_path / "junk.zip")))


def test_tiny_schedule_from_a_pack_on_cpu_writes_bounded_shards(tmp_path):
    # A config whose real source is a YOLO folder of toy scenes, plus a synthetic source.
    folder = tmp_path / "yolo"
    (folder / "images").mkdir(parents=True)
    (folder / "labels").mkdir()
    (folder / "obj.names").write_text("ball\n")

    for i, s in enumerate(make_toy_samples(4, seed=6)):
        cv2.imwrite(str(folder / "images" / f"{i}.jpg"), s.image)
        h, w = s.image.shape[:2]
        lines = [f"0 {(b[0] + b[2]) / 2 / w} {(b[1] + b[3]) / 2 / h} {(b[2] - b[0]) / w} {(b[3] - b[1]) / h}" for b in s.labels["boxes"].xyxy[:1]]
        (folder / "labels" / f"{i}.txt").write_text("\n".join(lines) + "\n")
    config = tmp_path / "cfg.yaml"
    config.write_text(yaml.safe_dump({
        "model": {"planes": 32, "input": {"height": 128, "width": 128, "test_short_side": 128}},
        "tasks": {"robot_pose": {"s2_planes": 16, "keypoint_loss": "focal"}, "ball_goal": {"heatmap_loss": "focal"}, "field_lines": {}},
        "data": {"train": [{"kind": "yolo", "path": str(folder), "name": "toy"},
                           {"kind": "synthetic", "path": "generate", "options": {"count": 4, "width": 160, "height": 128}}],
                 "augment": {"scale_reference": "inference"}},
        "train": {"batch_size": 2, "max_steps": 4, "lr": 1e-3, "threads": 2},
    }))
    pack = tmp_path / "pack.zip"
    assert gpu_recipe.main(["pack", "--config", str(config), "--out", str(pack)]) == 0
    index = json.loads(zipfile.ZipFile(pack).read("index.json"))
    assert len(index["samples"]) == 4 and index["short_side"] == 128  # the inference size: scale 1 of the augmentation
    cfg = gpu_recipe.gpu_config(str(config), str(pack), batch_size=4, device="cpu", workers=0, samples=None)
    assert cfg.train.max_steps == 2 and cfg.train.lr == pytest.approx(1e-3 * 2**0.5) and not cfg.train.bf16
    assert cfg.data.train[0].kind == "packed" and cfg.data.train[1].kind == "synthetic"
    out = tmp_path / "run"
    assert gpu_recipe.main(["train", "--config", str(config), "--pack", str(pack), "--out", str(out), "--device", "cpu", "--batch-size", "4", "--workers", "0"]) == 0
    # Shards of at most 8 MiB here (16 MiB on the GPU machine): several files, one model.
    parts = gpu_recipe.split_weights(out / "last.pt", tmp_path / "shards", shard_bytes=8 * 2**20)
    assert len(parts) > 1 and all(p.stat().st_size <= 8 * 2**20 for p in parts)
    joined = gpu_recipe.join_weights(tmp_path / "shards", tmp_path / "joined.safetensors")
    a, _ = load_model(out / "last.pt")
    b, cfg_b = load_model(joined)
    assert cfg_b.tasks["ball_goal"]["heatmap_loss"] == "focal"
    x = torch.randn(1, 3, 128, 128)
    with torch.no_grad():
        ya, yb = a(x), b(x)
    assert max(relative_error(yb[k].numpy(), ya[k].numpy()) for k in ya) < 1e-2  # FP16 shards
    assert sorted(p.name for p in (out / "weights").iterdir()) == ["part-00.safetensors", "part-01.safetensors"]
