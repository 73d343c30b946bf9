"""Operating points: thresholds swept over cached network outputs, chosen per class / per task,
written into the checkpoint's config and used from there by the parser."""

from __future__ import annotations

import pytest
import torch
from test_recipe import tiny_tree
from toy_data import make_toy_samples

from tasks.tuning import BLOB_THRESHOLDS, LIMB_QUANTILES, MIN_SCORES, PEAK_NMS_KERNELS, PEAK_THRESHOLDS, choose_pose_options
from unified_net.core.config import validate_tree
from unified_net.evaluation.operating_points import choose_operating_points
from unified_net.evaluation.run import evaluate_samples
from unified_net.export.onnx_export import relative_error
from unified_net.model.checkpoint import load_model, read_checkpoint, save_with_task_options
from unified_net.runtime.runners import TorchRunner
from unified_net.training.trainer import Trainer


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny focal-loss model trained a little on toy scenes, saved as last.pt."""
    out = tmp_path_factory.mktemp("op")
    tree = tiny_tree(max_steps=40, val_every=1000)
    tree["data"]["val"] = [{"kind": "synthetic", "path": "generate", "options": {"count": 3, "seed": 5, "width": 160, "height": 128}}]
    cfg = validate_tree(tree)
    trainer = Trainer(cfg, out, train_sources=[make_toy_samples(4, seed=3) * 10], progress=False, log=lambda *a: None)
    trainer.run()
    return out / "last.pt"


class CountingRunner(TorchRunner):
    calls = 0

    def __call__(self, batch):
        CountingRunner.calls += 1
        return super().__call__(batch)


def test_sweep_runs_the_network_once_and_picks_the_best_f1(trained):
    model, cfg = load_model(trained)
    samples = make_toy_samples(6, seed=11)
    CountingRunner.calls = 0
    runner = CountingRunner(model)
    chosen, report = choose_operating_points(runner, cfg.tasks, samples, cfg.model.input.test_short_side)
    assert CountingRunner.calls == len(samples)  # the sweep replays cached outputs
    thresholds = chosen["ball_goal"]["threshold"]
    assert set(thresholds) == {"ball", "goalpost", "robot"}
    assert thresholds["ball"] in BLOB_THRESHOLDS and thresholds["robot"] in BLOB_THRESHOLDS
    assert thresholds["goalpost"] == cfg.tasks["ball_goal"]["threshold"]  # no goal posts in the toy scenes: kept
    assert chosen["robot_pose"]["peak_threshold"] in PEAK_THRESHOLDS and chosen["robot_pose"]["peak_nms_kernel"] in PEAK_NMS_KERNELS[chosen["robot_pose"]["fuse_s2"]]
    # The pose sweep: the threshold grid at the current window, then every other window, then
    # the grid again (less the row already tried) when another window won, then the limb quantiles.
    pose_rows = report[report.index(next(line for line in report if "best AP" in line)) + 3 :]
    grid_rows = pose_rows[: pose_rows.index("")]
    start = (cfg.tasks["robot_pose"].get("peak_nms_kernel", 3), cfg.tasks["robot_pose"].get("fuse_s2", True))
    moved = (chosen["robot_pose"]["peak_nms_kernel"], chosen["robot_pose"]["fuse_s2"]) != start
    windows = len(PEAK_NMS_KERNELS[True]) + len(PEAK_NMS_KERNELS[False])
    assert len(grid_rows) == 5 * 5 * 5 + windows - 1 + (5 * 5 * 5 - 1 if moved else 0) + len(LIMB_QUANTILES) - 1
    # Then the robot min score by F1, one row per value.
    score_rows = pose_rows[pose_rows.index("") + 3 :]
    assert len([r for r in score_rows if r.startswith("| 0.")]) == len(MIN_SCORES)
    assert chosen["robot_pose"]["min_score"] in MIN_SCORES
    assert any("best F1" in line for line in report) and any("best AP" in line for line in report)
    # The chosen threshold is at least as good as any other on the same data, class by class.
    best = evaluate_samples(runner, {"ball_goal": {**cfg.tasks["ball_goal"], "threshold": thresholds}}, samples, cfg.model.input.test_short_side)
    for t in (0.1, 0.5, 0.9):
        other = evaluate_samples(runner, {"ball_goal": {**cfg.tasks["ball_goal"], "threshold": t}}, samples, cfg.model.input.test_short_side)
        for c in ("ball", "robot"):
            assert (best["ball_goal"]["per_class"][c]["F1"] or 0) >= (other["ball_goal"]["per_class"][c]["F1"] or 0) - 1e-9


def test_pose_sweep_searches_the_thresholds_again_at_a_new_nms_window():
    """The best peak threshold depends on the window (a wider window removes the duplicate
    peaks a lower threshold lets in): after the window (or the stride-2 fusion) moves, the
    grid runs again there."""

    def ap_of(o):
        # best at the start (window 3, fused): peak 0.2; overall best: the stride-4 maps alone,
        # window 11, with peak 0.1 (not 0.2)
        if o["peak_nms_kernel"] == 3 and o["fuse_s2"]:
            return 0.5 - abs(o["peak_threshold"] - 0.2)
        window_px = o["peak_nms_kernel"] * (2 if o["fuse_s2"] else 4)  # best near 44 input px
        return 0.7 - abs(window_px - 44) / 200 - abs(o["peak_threshold"] - 0.1) - (0.01 if o["fuse_s2"] else 0.0)

    seen = []

    def evaluate(o):
        seen.append(o)
        ap = ap_of(o) - 0.01 * o["limb_min_share"] - 0.01 * o["limb_min_value"] + (0.005 if o["limb_quantile"] == 0.4 else 0.0)
        return {"AP": ap, "AP50": ap, "AR": ap, "precision": 1.0, "recall": 1.0, "F1": 1.0 - o.get("min_score", 0.0)}

    chosen, lines = choose_pose_options(evaluate, {"peak_threshold": 0.2, "peak_nms_kernel": 3, "limb_min_share": 0.8, "limb_min_value": 0.05})
    assert (chosen["fuse_s2"], chosen["peak_nms_kernel"], chosen["peak_threshold"], chosen["limb_min_share"], chosen["limb_min_value"]) == (False, 11, 0.1, 0.0, 0.0)
    assert chosen["limb_quantile"] == 0.4  # swept last, at the best thresholds and window
    assert chosen["min_score"] == 0.0  # the F1 falls with the min score here
    grids = [o for o in seen if "min_score" not in o]
    windows = len(PEAK_NMS_KERNELS[True]) + len(PEAK_NMS_KERNELS[False])
    assert len(grids) == 2 * 5 * 5 * 5 - 1 + windows - 1 + len(LIMB_QUANTILES) - 1  # no trial evaluated twice
    assert len({tuple(sorted(o.items())) for o in grids}) == len(grids)


def test_min_score_drops_robots_from_the_output_but_not_from_the_ap(trained):
    model, cfg = load_model(trained)
    samples = make_toy_samples(6, seed=11)
    runner, size = TorchRunner(model), cfg.model.input.test_short_side
    results = {t: evaluate_samples(runner, {"robot_pose": {**cfg.tasks["robot_pose"], "peak_threshold": 0.05, "min_score": t}}, samples, size)["robot_pose"] for t in (0.0, 0.3, 1.0)}
    assert results[0.0]["AP"] == results[0.3]["AP"] == results[1.0]["AP"]  # the AP ranks all robots
    assert results[1.0]["precision"] is None and results[1.0]["recall"] == 0.0  # no robot scores 1.0
    assert results[0.0]["recall"] > 0.0

    from unified_net.core.preprocess import prepare
    from unified_net.decode.parser import FrameParser

    batch, lb = prepare(samples[0].image, short_side=size)
    outputs = runner(batch)
    every = FrameParser({"robot_pose": {**cfg.tasks["robot_pose"], "peak_threshold": 0.05}}).parse(outputs, [lb])[0].robots
    assert every, "the toy model finds robots"
    cut = sorted(r.score for r in every)[len(every) // 2]
    kept = FrameParser({"robot_pose": {**cfg.tasks["robot_pose"], "peak_threshold": 0.05, "min_score": cut}}).parse(outputs, [lb])[0].robots
    assert [r.score for r in kept] == [r.score for r in every if r.score >= cut]
    assert len(kept) < len(every) or min(r.score for r in every) >= cut


@pytest.mark.parametrize("suffix", [".pt", ".safetensors"])
def test_operating_points_travel_in_the_checkpoint(trained, tmp_path, suffix):
    out = save_with_task_options(trained, tmp_path / f"tuned{suffix}", {"ball_goal": {"threshold": {"ball": 0.65, "goalpost": 0.3, "robot": 0.45}}, "robot_pose": {"peak_threshold": 0.15}})
    model, cfg = load_model(out)
    assert cfg.tasks["ball_goal"]["threshold"] == {"ball": 0.65, "goalpost": 0.3, "robot": 0.45}
    assert cfg.tasks["robot_pose"]["peak_threshold"] == 0.15
    original, _ = load_model(trained)
    x = torch.randn(1, 3, 128, 128)
    with torch.no_grad():
        a, b = original(x), model(x)
    assert max(relative_error(b[k].numpy(), a[k].numpy()) for k in a) < 1e-2  # same weights (FP16 in .safetensors)
    if suffix == ".pt":
        assert "optimizer" in read_checkpoint(out)  # a .pt copy keeps the training state


def test_tune_cli_refuses_to_overwrite_its_input(trained):
    from unified_net.cli.main import main

    assert main(["tune", "--checkpoint", str(trained), "--out", str(trained)]) == 2


def test_tune_cli_writes_a_model_the_other_commands_read(trained, tmp_path, capsys):
    from unified_net.cli.main import main

    out = tmp_path / "tuned.safetensors"
    before = trained.read_bytes()
    assert main(["tune", "--checkpoint", str(trained), "--out", str(out), "--no-progress"]) == 0  # data: the config's data.val
    printed = capsys.readouterr().out
    assert "blob threshold per class" in printed and f"written to {out}" in printed
    _, cfg = load_model(out)
    assert isinstance(cfg.tasks["ball_goal"]["threshold"], dict) and set(cfg.tasks["ball_goal"]["threshold"]) == {"ball", "goalpost", "robot"}
    assert trained.read_bytes() == before


def test_the_default_sweep_takes_each_threshold_like_operating_point_by_the_headline():
    from tasks.tuning import GENERIC_GRID, sweep_operating_points

    seen = []

    def evaluate(o):
        seen.append(o)
        return {"F1": 1.0 - abs(o["threshold"] - 0.35) - abs(o.get("min_size", 0.5) - 0.5), "precision": 0.0}

    points = (("threshold", 0.5), ("fuse", True), ("classes", ("a", "b")), ("radius", 12.0))
    chosen, lines = sweep_operating_points(evaluate, {"threshold": 0.5, "weight": 2.0}, points, lambda r: {"mark F1": r["F1"]})
    assert chosen == {"threshold": 0.35}  # booleans, tuples and numbers outside [0, 1] are not swept
    assert len(seen) == len(GENERIC_GRID) and all(o["weight"] == 2.0 for o in seen)
    assert len([line for line in lines if line.startswith("| threshold |")]) == len(GENERIC_GRID)
