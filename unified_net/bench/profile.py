"""`unified-net bench --profile`: where the time of one network call goes, per operator type.

In: an ONNX model (ONNX Runtime's per-node profiler) or a torch module (torch.profiler), one
(B, 3, H, W) float32 input, a thread count, a number of calls and the network's GMACs (10^9 multiply-adds) per call.
Out: a Profile: one OpRow per operator type (nodes and ms per call, share of the operator time,
slowest first), the wall time per call and the convolutions' time, whose rate (GFLOP/s = 2 x
the network's MACs / convolution time: all but a fraction of a percent of the MACs are in
convolutions) shows how near the kernels run to the machine's ceiling; report() prints it as
markdown. The first call is a warm-up and not counted (ONNX Runtime allocates there).
"""

from __future__ import annotations

import json
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# ONNX Runtime's convolution kernels (the float NCHWc/fused ones and the INT8 ones after fusion).
ORT_CONVS = {"Conv", "FusedConv", "QLinearConv", "ConvInteger", "NhwcFusedConv"}
TORCH_CONV = "aten::*conv* (all convolution ops)"


@dataclass
class OpRow:
    op: str
    nodes: float  # nodes (ORT) or top-level calls (torch) of this type per network call
    ms: float  # per network call, summed over the nodes
    share: float  # of the summed operator time, in %


@dataclass
class Profile:
    backend: str
    threads: int
    calls: int
    wall_ms: float  # median wall time per profiled call
    op_ms: float  # summed operator time per call
    conv_ms: float  # of which in convolutions
    gmacs: float  # the network's GMACs (10^9 multiply-adds) per call
    conv_gflops_per_s: float  # 2 x gmacs / conv_ms
    ops: list[OpRow]


def _profile(backend: str, threads: int, calls: int, walls: list[float], totals: dict, convs: set[str], gmacs: float) -> Profile:
    """{op: [summed us, node count]} over `calls` calls -> a Profile, the slowest type first."""
    all_us = sum(v[0] for v in totals.values()) or 1.0
    rows = sorted((OpRow(op, n / calls, round(us / 1e3 / calls, 3), round(100 * us / all_us, 1)) for op, (us, n) in totals.items()), key=lambda r: -r.ms)
    conv_ms = sum(r.ms for r in rows if r.op in convs)
    rate = round(2 * gmacs / conv_ms * 1e3, 1) if conv_ms else 0.0
    return Profile(backend, int(threads), calls, round(float(np.median(walls)), 2), round(all_us / 1e3 / calls, 3), round(conv_ms, 3), round(gmacs, 3), rate, rows)


def profile_onnx(path: str | Path, x: np.ndarray, threads: int, gmacs: float, calls: int = 10) -> Profile:
    """ONNX Runtime's per-node profile of `calls` calls of the model at `path` on `x` (after one
    uncounted call), with the session options OnnxRunner uses (onnx_runner.session_options).
    `gmacs`: the network's GMACs (10^9 multiply-adds) per call (an INT8 graph's padded convs add a few zero ones)."""
    import onnxruntime as ort

    from unified_net.runtime.onnx_runner import session_options

    if calls < 1:
        raise ValueError(f"calls must be >= 1, got {calls}")
    with tempfile.TemporaryDirectory(prefix="unified-net-profile-") as tmp:
        opts = session_options(threads)
        opts.enable_profiling = True
        opts.profile_file_prefix = str(Path(tmp) / "ort")
        session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        feed = {session.get_inputs()[0].name: np.ascontiguousarray(x, dtype=np.float32)}
        walls = []
        for i in range(calls + 1):
            t0 = time.perf_counter()
            session.run(None, feed)
            if i:
                walls.append((time.perf_counter() - t0) * 1e3)
        events = json.loads(Path(session.end_profiling()).read_text())
    runs = sorted((e["ts"], e["ts"] + e["dur"]) for e in events if e.get("cat") == "Session" and e.get("name") == "model_run")
    if len(runs) != calls + 1:
        raise RuntimeError(f"{path}: ONNX Runtime's profile holds {len(runs)} runs, expected {calls + 1}")
    first_end = runs[0][1]
    totals: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    for e in events:
        if e.get("cat") != "Node" or not e.get("name", "").endswith("_kernel_time") or e["ts"] < first_end:
            continue
        t = totals[e["args"].get("op_name", "?")]
        t[0] += e["dur"]
        t[1] += 1
    return _profile("onnx", threads, calls, walls, totals, ORT_CONVS, gmacs)


def profile_torch(model, x: np.ndarray, threads: int, gmacs: float, calls: int = 10) -> Profile:
    """torch.profiler's per-operator self CPU time of `calls` eager calls of `model` (channels
    last, inference mode, as TorchRunner runs it) after one uncounted call. `gmacs`: the
    network's GMACs per call (bench's count; the profiler's own estimate leaves out transposed
    convolutions)."""
    import torch
    from torch.profiler import ProfilerActivity, profile

    from unified_net.runtime.runners import TorchRunner

    if calls < 1:
        raise ValueError(f"calls must be >= 1, got {calls}")
    previous = torch.get_num_threads()
    runner = TorchRunner(model, threads=threads)
    try:
        runner(x)
        walls = []
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(calls):
                t0 = time.perf_counter()
                runner(x)
                walls.append((time.perf_counter() - t0) * 1e3)
    finally:
        torch.set_num_threads(previous)
    totals: dict[str, list] = defaultdict(lambda: [0.0, 0])
    for avg in prof.key_averages():
        # A convolution is a stack of aten ops (conv2d -> convolution -> _convolution -> the
        # kernel), its self time spread over them: they are summed as one type, counted by the
        # top op (one per convolution).
        conv = "conv" in avg.key
        key = TORCH_CONV if conv else avg.key
        t = totals[key]
        t[0] += avg.self_cpu_time_total
        t[1] += avg.count if not conv or avg.key in ("aten::conv2d", "aten::conv_transpose2d") else 0
    totals = {k: v for k, v in totals.items() if v[0] > 0}
    return _profile("torch", threads, calls, walls, totals, {TORCH_CONV}, gmacs)


def report(profile: Profile, title: str, ceiling_gflops: float, top: int = 12) -> list[str]:
    """Markdown lines: the totals, the `top` slowest operator types and the rest summed."""
    p = profile
    lines = [
        f"{title}: {p.wall_ms:.1f} ms per call (median of {p.calls}, threads {p.threads}), operators {p.op_ms:.1f} ms, of which convolutions "
        f"{p.conv_ms:.1f} ms ({100 * p.conv_ms / p.op_ms if p.op_ms else 0:.0f} %): {2 * p.gmacs:.1f} GFLOP in them at {p.conv_gflops_per_s:.0f} GFLOP/s "
        f"({100 * p.conv_gflops_per_s / ceiling_gflops:.0f} % of {ceiling_gflops:g})",
        "",
        "| operator | nodes per call | ms per call | share |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r.op} | {r.nodes:g} | {r.ms:.2f} | {r.share:.1f} % |" for r in p.ops[:top]]
    rest = p.ops[top:]
    if rest:
        lines.append(f"| ({len(rest)} other types) | {sum(r.nodes for r in rest):g} | {sum(r.ms for r in rest):.2f} | {sum(r.share for r in rest):.1f} % |")
    return lines
