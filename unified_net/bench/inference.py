"""`unified-net bench`: speed of the network per backend, beside the paper's PoseNet.

In: one or more configs (random weights unless --checkpoint), input sizes "WxH", thread
counts, runs. Out: a markdown table like the paper's Tables 1/3 (params, GFLOPs = 2 x MACs
counted by torch's FLOP counter, median latency in ms, FPS, GFLOP/s, latency ratio against
the paper's PoseNet as published) for torch eager FP32, ONNX Runtime FP32 (CPU-friendly
graph; the PoseNet baseline as published), ONNX Runtime INT8, ORT FP32 with test-time
augmentation (--tta, default flip; its cost against the plain call in the same rounds) and the end-to-end log
pipeline (decode + network + parse + rerun logging on an MCAP log, in runs of 15 frames between
as many calls of the network alone; with the FP32 and with the INT8 model), then the targets with
PASS/MISS; --json writes the rows. Latencies are medians of --runs calls after warm-up.
--train measures training throughput instead (unified_net.bench.training), --profile the time
per operator type (unified_net.bench.profile).
"""

from __future__ import annotations

import argparse
import gc
import itertools
import json
import statistics
import tempfile
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from unified_net.bench import training as train_bench
from unified_net.bench.training import FP32_CEILING_GFLOPS
from unified_net.cli.arguments import MAX_SIDE, MAX_THREADS, add_tta_arguments, count, positive_int
from unified_net.core.config import load_config
from unified_net.core.memory import reuse_freed_memory
from unified_net.core.outputs import atomic_write, guard_outputs
from unified_net.core.preprocess import letterbox, normalize
from unified_net.io.image_sources import ImageSource
from unified_net.runtime.infer import run_pipeline
from unified_net.synth.scenes import bench_synth

# The modules that load torch, onnx, onnxruntime or rerun are imported inside the functions that
# use them: this module is loaded by every `unified-net` start (the subcommands' arguments).

BASELINE_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "paper_pose.yaml"
TRAIN_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "unified.yaml"
DEFAULT_LOG = Path("logs/sample_match.mcap")
TARGET_SIZE, TARGET_THREADS = "512x384", 2
PIPELINE_INT8_FPS = 25.0  # the three tasks end to end (infer on a log) with the INT8 model at its inference size, TARGET_THREADS
BACKEND_LABELS = {
    "torch": "torch eager FP32",
    "onnx": "ORT FP32",
    "onnx-int8": "ORT INT8",
    "onnx-tta": "ORT FP32 + test-time augmentation",
    "pipeline": "log pipeline (ORT FP32)",
    "network-alone": "ORT FP32, between pipeline runs",
    "pipeline-int8": "log pipeline (ORT INT8)",
    "network-alone-int8": "ORT INT8, between pipeline runs",
}


@dataclass
class Row:
    model: str
    input: str
    backend: str
    threads: int
    params: int
    gmacs: float
    latency_ms: float
    fps: float


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """'512x384,384x384' -> [(width, height), ...]; each a positive multiple of 32."""
    sizes = []
    for item in text.split(","):
        w, sep, h = item.strip().lower().partition("x")
        if not sep or not w.isdigit() or not h.isdigit():
            raise ValueError(f"--sizes {item!r}: expected WIDTHxHEIGHT, e.g. 512x384")
        if int(w) % 32 or int(h) % 32 or not int(w) or not int(h):
            raise ValueError(f"--sizes {item!r}: width and height must be positive multiples of 32")
        if max(int(w), int(h)) > MAX_SIDE:
            raise ValueError(f"--sizes {item!r}: width and height must be at most {MAX_SIDE} pixels")
        sizes.append((int(w), int(h)))
    return sizes


def parse_threads(text: str) -> list[int]:
    try:
        threads = [int(t) for t in text.split(",")]
    except ValueError:
        raise ValueError(f"--threads {text!r}: expected a comma-separated list of integers, e.g. 1,2") from None
    if any(not 1 <= t <= MAX_THREADS for t in threads):
        raise ValueError(f"--threads {text!r}: thread counts must lie in 1..{MAX_THREADS}")
    return threads


def _row(model: str, size: tuple[int, int], backend: str, threads: int, params: int, gmacs: float, ms: float) -> Row:
    return Row(model, f"{size[0]}x{size[1]}", backend, threads, params, round(gmacs, 3), round(ms, 2), round(1e3 / ms, 2) if ms > 0 else 0.0)


def pipeline_ms(onnx_path: Path, cfg, log: Path, size: tuple[int, int], threads: int, workdir: Path, rounds: int = 2, segment: int = 15,
                short_side: int | None = None) -> tuple[float | None, float, str]:
    """Throughput of the whole log pipeline (decode + network + parse + rerun logging,
    scheduled as `infer` does) over `log` through infer.run_pipeline, beside the network alone
    on a (1, 3, H, W) input (ORT FP32, spinning threads: its fastest). The log is cut into runs
    of `segment` frames, each following as many back-to-back network calls, `rounds` passes,
    so that bursts of load on a shared machine hit both alike; both are measured as total time
    over frames (throughput, not a median). The frames are letterboxed to `short_side` (default
    min(size): exactly `size` for 4:3 frames). -> (pipeline ms per frame, None when no frame went
    through; network-alone ms per call; per-stage means as text)."""
    from unified_net.decode.parser import FrameParser
    from unified_net.io.rerun_log import RerunLogger
    from unified_net.runtime.onnx_runner import OnnxRunner

    x = np.random.default_rng(0).standard_normal((1, 3, size[1], size[0])).astype(np.float32)
    alone = OnnxRunner(onnx_path, threads=threads)
    runner = OnnxRunner(onnx_path, threads=threads, spinning="in-run")  # as `infer` runs it
    frame_parser = FrameParser(cfg.tasks)
    for r in (alone, runner):  # warm-up
        r(x)
    alone_s = pipeline_s = 0.0
    calls = frames = 0
    stage_ms: dict[str, list[float]] = defaultdict(list)
    for i in range(rounds):
        source = ImageSource(log)
        frame_iter = iter(source)
        with RerunLogger(workdir / f"bench{i}.rrd", source.topics) as rrd:
            while True:
                t0 = time.perf_counter()
                for _ in range(segment):
                    alone(x)
                alone_s += time.perf_counter() - t0
                calls += segment
                summary = run_pipeline(itertools.islice(frame_iter, segment), runner, frame_parser, [rrd], short_side=short_side or min(size), progress=False)
                if not summary.read:
                    break
                pipeline_s += summary.wall_s
                frames += summary.processed
                for k, v in summary.stage_ms.items():
                    stage_ms[k] += v
    stages = ", ".join(f"{k} {sum(v) / len(v):.1f}" for k, v in stage_ms.items() if v)
    return (pipeline_s * 1e3 / frames if frames else None), alone_s * 1e3 / calls, stages


def _random_frames(hw: tuple[int, int], n: int = 8):
    """Calibration stand-ins for random-weight speed runs (ranges do not change the speed)."""
    from unified_net.export.quantize import CalibrationFrame

    rng = np.random.default_rng(0)
    frames = []
    for i in range(n):
        image = rng.integers(0, 256, (*hw, 3), dtype=np.uint8)
        canvas, lb = letterbox(image, hw)
        frames.append(CalibrationFrame(f"random{i}", normalize(canvas), lb))
    return frames


def interleaved_medians(fns: dict[str, object], x: np.ndarray, runs: int, warmup: int, block: int = 5) -> dict[str, float]:
    """Median ms per callable over `runs` timed calls (rounded up to whole blocks), in rounds of
    `block` back-to-back calls per callable, so that load from other processes on a shared
    machine hits every variant alike. Each block starts with one untimed call: an ONNX Runtime session keeps its
    workers spinning for a while after a call, and one call of each variant in turn (the old
    protocol) made every call compete with the previous session's spinning workers, which
    cost the short INT8 call most."""
    for fn in fns.values():
        for _ in range(warmup):
            fn(x)
    times: dict[str, list[float]] = {k: [] for k in fns}
    block = max(1, min(block, runs))
    for _ in range(-(-runs // block)):
        for k, fn in fns.items():
            fn(x)  # untimed: the previous variant's workers wind down
            for _ in range(block):
                t0 = time.perf_counter()
                fn(x)
                times[k].append((time.perf_counter() - t0) * 1e3)
    return {k: statistics.median(v) for k, v in times.items()}


@dataclass
class Prepared:
    """One model ready to time: its weights, config, exported graphs and counts."""

    name: str
    model: object
    cfg: object
    params: int
    fp32: Path
    int8: Path | None
    baseline: bool


def prepare_model(name: str, model, cfg, hw: tuple[int, int], workdir: Path, published: bool, int8: bool, calib: str | None, say=print) -> Prepared:
    """Export the FP32 graph (CPU-friendly, or as published for the baseline) and the INT8 one."""
    from unified_net.export.onnx_export import export_onnx
    from unified_net.model.network import count_parameters, inference_model

    # torch eager, the MAC count and ONNX run the same computation: without the maps that the
    # decoding does not read (the export leaves them out too), except for the published graph
    model = model.eval() if published else inference_model(model.eval(), cfg)
    fp32 = export_onnx(model, cfg, workdir / f"{name}.onnx", hw, fast=not published, log=say)
    int8_path = None
    if int8:
        from unified_net.export.quantize import calibration_frames, quantize_int8

        frames = calibration_frames(calib, hw, 16) if calib else _random_frames(hw)
        int8_path = quantize_int8(fp32, workdir / f"{name}.int8.onnx", frames, log=say)
    say(f"{name}: exported the {'published' if published else 'CPU-friendly'} graph" + (" and INT8" if int8_path else ""))
    return Prepared(name, model, cfg, count_parameters(model), fp32, int8_path, published)


def bench_models(models: list[Prepared], sizes, threads, runs: int, warmup: int, workdir: Path, log: Path | None, say=print, tta=None) -> list[Row]:
    """Rows for every model, size and thread count: torch, ONNX FP32, [INT8], [ORT FP32 with
    test-time augmentation `tta` (runtime.tta.TtaOptions; not for the baseline): its passes, the
    mirroring, resampling and averaging] timed interleaved, then the log pipeline (not for the
    baseline) when a log is given."""
    from unified_net.model.network import count_gmacs
    from unified_net.runtime.onnx_runner import OnnxRunner
    from unified_net.runtime.runners import TorchRunner
    from unified_net.runtime.tta import TtaRunner

    rows = []
    for size in sizes:
        hw = (size[1], size[0])
        gmacs = {m.name: count_gmacs(m.model, hw) for m in models}
        x = np.random.default_rng(0).standard_normal((1, 3, *hw)).astype(np.float32)
        for t in threads:
            fns = {}
            for m in models:
                fns[(m.name, "torch")] = TorchRunner(m.model, threads=t)
                fns[(m.name, "onnx")] = OnnxRunner(m.fp32, threads=t)
                if m.int8 is not None:
                    fns[(m.name, "onnx-int8")] = OnnxRunner(m.int8, threads=t)
                if tta is not None and tta.enabled and not m.baseline:
                    fns[(m.name, "onnx-tta")] = TtaRunner.from_tasks(OnnxRunner(m.fp32, threads=t), m.cfg.tasks, tta)
            ms = interleaved_medians(fns, x, runs, warmup)
            # The pipeline runs as `infer` does, in a process that holds one model: the other
            # sessions' thread pools and arenas are let go first (they slowed it measurably).
            fns.clear()
            gc.collect()
            for m in models:
                for backend in ("torch", "onnx", "onnx-int8", "onnx-tta"):
                    if (m.name, backend) in ms:
                        work = tta.work if backend == "onnx-tta" else 1.0  # the TTA row's GFLOPs: all its passes
                        rows.append(_row(m.name, size, backend, t, m.params, gmacs[m.name] * work, ms[(m.name, backend)]))
                if log is None or m.baseline:
                    continue
                # The FP32 pipeline, then the same with the INT8 model (`infer --model X.int8.onnx`).
                for graph, suffix in ((m.fp32, ""), (m.int8, "-int8")):
                    if graph is None:
                        continue
                    per_frame, alone, stages = pipeline_ms(graph, m.cfg, log, size, t, workdir)
                    if per_frame is not None:
                        rows.append(_row(m.name, size, "pipeline" + suffix, t, m.params, gmacs[m.name], per_frame))
                        rows.append(_row(m.name, size, "network-alone" + suffix, t, m.params, gmacs[m.name], alone))
                        say(f"{m.name} pipeline{suffix} {size[0]}x{size[1]}, {t} threads: {per_frame:.1f} ms/frame (network alone {alone:.1f}); mean ms per stage: {stages}")
            say(f"measured {size[0]}x{size[1]}, {t} threads")
    return rows


def inference_size_rows(models: list[Prepared], sizes, threads, workdir: Path, log: Path | None, say=print) -> tuple[list[Row], dict[str, str]]:
    """The INT8 log pipeline of each model at its own inference size, as `infer` runs it (frames
    letterboxed to the config's test_short_side; the network-alone input is that size for
    640x480 frames), where --sizes did not measure it -> (rows, {model: its size "WxH"})."""
    from unified_net.export.onnx_export import default_input_size
    from unified_net.model.network import count_gmacs

    rows, own = [], {}
    for m in models:
        if m.baseline or m.int8 is None or log is None:
            continue
        h, w = default_input_size(m.cfg)
        own[m.name] = f"{w}x{h}"
        if (w, h) in sizes:
            continue
        gmacs = count_gmacs(m.model, (h, w))
        for t in threads:
            per_frame, alone, stages = pipeline_ms(m.int8, m.cfg, log, (w, h), t, workdir, short_side=m.cfg.model.input.test_short_side)
            if per_frame is not None:
                rows += [_row(m.name, (w, h), "pipeline-int8", t, m.params, gmacs, per_frame), _row(m.name, (w, h), "network-alone-int8", t, m.params, gmacs, alone)]
                say(f"{m.name} pipeline-int8 {w}x{h} (its inference size), {t} threads: {per_frame:.1f} ms/frame (network alone {alone:.1f}); mean ms per stage: {stages}")
    return rows, own


# ---------------------------------------------------------------------------------------
# table and targets


def _find(rows: list[Row], model: str, backend: str, size: str, threads: int) -> Row | None:
    return next((r for r in rows if (r.model, r.backend, r.input, r.threads) == (model, backend, size, threads)), None)


def markdown_table(rows: list[Row], baseline: str, backbones: dict[str, str]) -> str:
    head = "| Method | Input | Backbone | Params | GFLOPs | Backend | Threads | Latency (ms) | FPS | GFLOP/s | vs paper PoseNet |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        base = _find(rows, baseline, "onnx", r.input, r.threads)
        ratio = f"{r.latency_ms / base.latency_ms:.2f}x" if base and base.latency_ms > 0 else "-"
        method = "paper PoseNet (as published)" if r.model == baseline else r.model
        lines.append(
            f"| {method} | {r.input} | {backbones.get(r.model, '-')} | {r.params / 1e6:.2f} M | {2 * r.gmacs:.1f} | {BACKEND_LABELS[r.backend]} "
            f"| {r.threads} | {r.latency_ms:.1f} | {r.fps:.1f} | {2 * r.gmacs / r.latency_ms * 1e3:.0f} | {ratio} |"
        )
    return "\n".join(lines)


def targets(rows: list[Row], baseline: str, models: list[str], inference_sizes: dict[str, str] | None = None, tta=None) -> list[str]:
    """The issue's targets at 512x384 / 2 threads (else the first size and thread count
    measured, said so), one PASS/MISS line each per model; with `tta` (runtime.tta.TtaOptions)
    the cost of test-time augmentation against the plain ORT FP32 call (information)."""
    size, threads = TARGET_SIZE, TARGET_THREADS
    if not any(r.input == size and r.threads == threads for r in rows):
        size, threads = rows[0].input, rows[0].threads
    lines = [f"targets at {size}, {threads} threads" + ("" if (size, threads) == (TARGET_SIZE, TARGET_THREADS) else f" (the targets are set for {TARGET_SIZE}, {TARGET_THREADS} threads)") + ":"]

    def check(label: str, value: float | None, limit: float, higher_is_better: bool, unit: str = "x") -> None:
        if value is None:
            lines.append(f"- {label}: not measured")
            return
        ok = value >= limit if higher_is_better else value <= limit
        lines.append(f"- {label}: {value:.2f}{unit} ({'>=' if higher_is_better else '<='} {limit:g}{unit}) {'PASS' if ok else 'MISS'}")

    base = _find(rows, baseline, "onnx", size, threads)
    for m in models:
        torch_r, onnx_r, int8_r = (_find(rows, m, b, size, threads) for b in ("torch", "onnx", "onnx-int8"))
        check(f"{m} ORT FP32 latency / paper PoseNet as published", onnx_r.latency_ms / base.latency_ms if onnx_r and base else None, 1.1, False)
        check(f"{m} ORT FP32 speed-up over torch eager", torch_r.latency_ms / onnx_r.latency_ms if torch_r and onnx_r else None, 1.5, True)
        check(f"{m} INT8 speed-up over ORT FP32", onnx_r.latency_ms / int8_r.latency_ms if onnx_r and int8_r else None, 2.5, True)
        util = 2 * onnx_r.gmacs / onnx_r.latency_ms * 1e3 / FP32_CEILING_GFLOPS * 100 if onnx_r else None
        check(f"{m} ORT FP32 share of {FP32_CEILING_GFLOPS:g} GFLOP/s", util, 60, True, " %")
        pipe_r, alone_r = _find(rows, m, "pipeline", size, threads), _find(rows, m, "network-alone", size, threads)
        check(f"{m} log pipeline throughput / network alone", alone_r.latency_ms / pipe_r.latency_ms if alone_r and pipe_r else None, 0.9, True)
        pipe_q, alone_q = _find(rows, m, "pipeline-int8", size, threads), _find(rows, m, "network-alone-int8", size, threads)
        # The goal itself (the three tasks end to end on the robot's 2 cores): frames per second, not a
        # ratio, so it reads this machine's speed of the day as well as the code's.
        own = (inference_sizes or {}).get(m, size)
        pipe_own = _find(rows, m, "pipeline-int8", own, threads)
        check(f"{m} INT8 log pipeline frames/s at its inference size {own}", 1e3 / pipe_own.latency_ms if pipe_own else None, PIPELINE_INT8_FPS, True, " FPS")
        tta_r = _find(rows, m, "onnx-tta", size, threads)
        if tta_r and onnx_r:  # no target: recorded logs only, real time stays the plain pass
            lines.append(
                f"- {m} test-time augmentation ({tta.describe() if tta else '?'}, {tta.passes if tta else '?'} passes): {tta_r.latency_ms:.1f} ms per frame, "
                f"{tta_r.latency_ms / onnx_r.latency_ms:.2f}x the plain ORT FP32 call (information, no target)"
            )
        if pipe_q and alone_q:  # no target of its own: the side work per frame weighs more beside a faster network
            lines.append(f"- {m} INT8 log pipeline throughput / INT8 network alone: {alone_q.latency_ms / pipe_q.latency_ms:.2f}x (information, no target)")
    return lines


# ---------------------------------------------------------------------------------------
# command


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", action="append", help="model config (repeatable); its file stem names the rows (--train: default configs/unified.yaml)")
    p.add_argument("--train", action="store_true", help="measure training instead: the whole step as `train` runs it vs the network step alone on a fixed batch")
    p.add_argument("--train-steps", type=positive_int, default=12, metavar="N", help="--train: timed steps of each kind (in alternating blocks of 3)")
    p.add_argument("--profile", action="store_true", help="profile instead: time per operator type of torch eager, ORT FP32 and ORT INT8 (the first --sizes and --threads)")
    p.add_argument("--profile-calls", type=positive_int, default=10, metavar="N", help="--profile: profiled calls per backend (after one uncounted call)")
    p.add_argument("--checkpoint", help="weights for the (single) --config model; default: random weights")
    p.add_argument("--baseline", default=str(BASELINE_CONFIG), help="the paper's PoseNet config, measured as published in the same run")
    p.add_argument("--sizes", default=TARGET_SIZE, help="input sizes WIDTHxHEIGHT, comma-separated (e.g. 512x384,384x384,640x480,320x256)")
    p.add_argument("--threads", default=str(TARGET_THREADS), help="intra-op thread counts, comma-separated (e.g. 1,2)")
    p.add_argument("--runs", type=positive_int, default=20, help="timed runs per measurement (median reported)")
    p.add_argument("--warmup", type=count, default=3, help="untimed runs first")
    p.add_argument("--no-int8", action="store_true", help="skip the INT8 rows")
    add_tta_arguments(p, default="flip")
    p.add_argument("--calib", help="INT8 calibration frames (KIND:PATH, image folder, MCAP); default: random frames (speed only)")
    p.add_argument("--log", default=None, help=f"MCAP log for the end-to-end pipeline rows (default {DEFAULT_LOG}, when present; '' to skip)")
    p.add_argument("--json", help="write the rows as a JSON list to this file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    p.add_argument("--synth", type=count, default=50, metavar="N", help="also time the synthetic renderer on N 640x480 scenes, one core (0 to skip)")


def _load(config: str, checkpoint: str | None, seed: int = 0):
    import torch

    from unified_net.model.checkpoint import load_model
    from unified_net.model.network import build_model

    if checkpoint:
        return load_model(checkpoint)
    cfg = load_config(config)
    cfg.model.pretrained = None  # speed does not depend on the weights
    torch.manual_seed(seed)
    return build_model(cfg, log=lambda *_: None).eval(), cfg


def write_rows(path: str | None, rows: list) -> None:
    """The rows as a JSON list to `path` (None: nothing), atomically: a report of a run that was
    cut short never replaces the previous one (replaced at all only with --overwrite, as `make bench` does)."""
    if path:
        atomic_write(Path(path), lambda f: f.write(json.dumps([asdict(r) for r in rows], indent=1).encode()))
        print(f"wrote {path}")


def run_training_bench(args: argparse.Namespace) -> int:
    config = (args.config or [str(TRAIN_CONFIG)])[0]
    rows = train_bench.bench_training(load_config(config), Path(config).stem, steps=args.train_steps)
    print("\n".join(train_bench.report(rows)))
    write_rows(args.json, rows)
    return 0


def run_profile(args: argparse.Namespace) -> int:
    """Per-operator profiles of one model (the --config model, random weights unless
    --checkpoint) at the first --sizes and --threads: torch eager, ORT FP32, ORT INT8."""
    from unified_net.bench import profile
    from unified_net.model.network import count_gmacs

    config = (args.config or [str(TRAIN_CONFIG)])[0]
    (w, h), threads = parse_sizes(args.sizes)[0], parse_threads(args.threads)[0]
    model, cfg = _load(config, args.checkpoint)
    x = np.random.default_rng(0).standard_normal((1, 3, h, w)).astype(np.float32)
    name, n = Path(config).stem, args.profile_calls
    results = []
    with tempfile.TemporaryDirectory(prefix="unified-net-profile-") as tmp:
        m = prepare_model(name, model, cfg, (h, w), Path(tmp), published=False, int8=not args.no_int8, calib=args.calib)
        gmacs = count_gmacs(m.model, (h, w))
        runs = [("torch eager FP32", lambda: profile.profile_torch(m.model, x, threads, gmacs, n)), ("ORT FP32", lambda: profile.profile_onnx(m.fp32, x, threads, gmacs, n))]
        if m.int8 is not None:
            runs.append(("ORT INT8", lambda: profile.profile_onnx(m.int8, x, threads, gmacs, n)))
        for label, fn in runs:
            results.append(fn())
            print()
            print("\n".join(profile.report(results[-1], f"{name} {w}x{h}, {label}", FP32_CEILING_GFLOPS)))
    print("(one profiled run on a shared machine: the shares are what to compare, the profiler adds its own overhead)")
    write_rows(args.json, results)
    return 0


def run(args: argparse.Namespace) -> int:
    # --json is refused (over an input, an existing file without --overwrite, a device...)
    # before the minutes of measuring, and locked while they last.
    from unified_net.data.sources import spec_inputs  # loads torch: not at the command line's start

    if args.log and not Path(args.log).is_file():
        raise ValueError(f"--log {args.log}: no such file (give an MCAP log, or '' for no pipeline rows)")
    inputs = [*(args.config or []), args.checkpoint, args.baseline, args.log or None, *spec_inputs([args.calib] if args.calib else [])]
    with guard_outputs({"--json": args.json} if args.json else {}, inputs, overwrite=args.overwrite):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    import torch

    if args.train and args.profile:
        raise ValueError("--train and --profile are two different measurements: give one of them")
    if args.train:
        return run_training_bench(args)
    if args.profile:
        return run_profile(args)
    if not args.config:
        raise ValueError("bench needs --config (e.g. --config configs/unified.yaml)")

    from unified_net.runtime.tta import parse_tta

    reuse_freed_memory()  # as `infer` runs, for every row alike
    sizes, threads = parse_sizes(args.sizes), parse_threads(args.threads)
    tta = parse_tta(args.tta, args.tta_scales)
    if args.checkpoint and len(args.config) != 1:
        raise ValueError("--checkpoint goes with exactly one --config")
    if args.checkpoint:  # read now, not after the baseline's half-minute export
        from unified_net.model.checkpoint import read_checkpoint

        read_checkpoint(args.checkpoint)
    log = Path(args.log) if args.log else DEFAULT_LOG if args.log is None else None
    if log is not None and not log.is_file():  # the default log only: a --log given is checked at the start
        print(f"note: {log} not found; no pipeline rows")
        log = None
    baseline = Path(args.baseline).stem
    models = [Path(c).stem for c in args.config if Path(c).stem != baseline]
    torch_threads = torch.get_num_threads()
    prepared: list[Prepared] = []
    backbones: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="unified-net-bench-") as tmp:
        specs = [(args.baseline, None, True)] + [(c, args.checkpoint, False) for c in args.config if Path(c).stem != baseline]
        for config, checkpoint, is_baseline in specs:
            model, cfg = _load(config, checkpoint)
            name = Path(config).stem
            backbones[name] = cfg.model.backbone
            first_hw = (sizes[0][1], sizes[0][0])
            prepared.append(prepare_model(name, model, cfg, first_hw, Path(tmp), published=is_baseline, int8=not is_baseline and not args.no_int8, calib=args.calib))
        rows = bench_models(prepared, sizes, threads, args.runs, args.warmup, Path(tmp), log, tta=tta)
        own_rows, inference_sizes = inference_size_rows(prepared, sizes, threads, Path(tmp), log)
        rows += own_rows
    torch.set_num_threads(torch_threads)
    print()
    print(markdown_table(rows, baseline, backbones))
    print()
    print("\n".join(targets(rows, baseline, models, inference_sizes, tta)))
    print("(medians on a shared machine: compare ratios inside one run, not absolute times across runs)")
    if args.synth > 0:
        rate = bench_synth(args.synth)
        verdict = "PASS" if rate >= 50 else "MISS"
        print(f"synthetic renderer: {rate:.1f} images/s at 640x480 on one core (target >= 50) {verdict}")
    from unified_net.bench.tracking import TARGET_MS, tracking_ms

    ms = tracking_ms()
    print(f"tracking: {ms:.2f} ms per frame (a ball and 4 robots on the ground, 4 robot poses; target <= {TARGET_MS:g} ms) {'PASS' if ms <= TARGET_MS else 'MISS'}")
    write_rows(args.json, rows)
    return 0
