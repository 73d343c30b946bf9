"""`unified-net export`: checkpoint -> ONNX (CPU-friendly FP32, optionally INT8).

In: --checkpoint (.pt or .safetensors; default: the shipped model), --out MODEL.onnx, optional --height/--width (the
recorded input size; the graph accepts any multiple of 32), --int8 [--calib SRC ...] [--compare KIND:PATH ...].
Out: MODEL.onnx (and MODEL.int8.onnx with --int8); prints the parity check and the table of
INT8 against FP32 on labelled data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from unified_net.cli.arguments import positive_int, side
from unified_net.core.outputs import guard_outputs
from unified_net.export.quantize import CALIBRATION_FRAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None, help="training checkpoint (.pt) or .safetensors model; default: the shipped model")
    parser.add_argument("--out", required=True, help="output .onnx path")
    parser.add_argument("--height", type=side, help="input height recorded in the model (multiple of 32; default: the config's test size for 640x480)")
    parser.add_argument("--width", type=side, help="input width recorded in the model (multiple of 32)")
    parser.add_argument("--published", action="store_true", help="export the graph as built (no BN folding / ConvT rewrite / channel padding)")
    parser.add_argument("--int8", action="store_true", help="also write an INT8 (static QDQ) model next to --out as NAME.int8.onnx")
    parser.add_argument(
        "--calib", action="append", default=None, metavar="SRC",
        help="calibration frames for --int8: KIND:PATH data spec (as eval --data), image folder, MCAP log or video (repeatable, an equal share "
        "from each; default: the checkpoint config's data.train sources)",
    )
    parser.add_argument("--calib-frames", type=positive_int, default=CALIBRATION_FRAMES,
                        help=f"at most this many calibration frames in all (default {CALIBRATION_FRAMES}: fewer make the INT8 accuracy depend on which frames)")
    parser.add_argument(
        "--compare", action="append", default=None, metavar="KIND:PATH",
        help="labelled data on which --int8 compares INT8 with FP32 (repeatable; default: the checkpoint config's data.val sources)",
    )
    parser.add_argument("--compare-limit", type=positive_int, default=None, help="compare on at most this many images per --compare source")
    parser.add_argument(
        "--int8-float", action="append", default=None, metavar="MODULE",
        help="keep this model module in float in the --int8 model (repeatable; e.g. decoder, heads, heads.robot_pose, decoder.conv3: its "
        "layers and the ops between them). Default: decoder.conv3 and decoder.lat2, the convs that make the stride-8 concat, which keeps "
        "the metrics within a point of FP32 (README); 'none': every layer INT8",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars for the INT8 calibration and comparison")


def int8_path(out: Path) -> Path:
    return out.with_name(out.stem + ".int8.onnx")


def _int8_data(args: argparse.Namespace, cfg, hw: tuple[int, int]):
    """The calibration frames and the labelled comparison samples, read before any export
    work so that bad data fails at once -> (frames, samples, where)."""
    from unified_net.core.config import SourceConfig
    from unified_net.decode.parser import FrameParser
    from unified_net.evaluation.run import load_samples, tasks_to_evaluate
    from unified_net.export.quantize import QuantizeError, as_source, calibration_frames

    calib = args.calib or list(cfg.data.train)
    if not calib:
        raise QuantizeError(f"{args.checkpoint}: its config names no training sources (data.train); pass --calib SRC")
    frames = calibration_frames(calib, hw, args.calib_frames)
    limit = args.compare_limit or 100  # a count for synthetic:generate only; real sources give all unless limited
    sources = [as_source(SourceConfig.parse_spec(s), limit) for s in args.compare] if args.compare else [as_source(s, limit) for s in cfg.data.val]
    if not sources:
        raise QuantizeError(f"{args.checkpoint}: its config names no validation sources (data.val); pass --compare KIND:PATH")
    samples = []
    for src in sources:  # each source capped on its own: every kind of label is compared
        samples += load_samples([src], progress=False, limit=args.compare_limit)
    where = ", ".join(src.name or f"{src.kind}:{src.path}" for src in sources)
    tasks_to_evaluate(FrameParser(cfg.tasks), samples, where)  # data without labels of the model's tasks: refused now
    return frames, samples, where


def run(args: argparse.Namespace) -> int:
    from unified_net.cli.eval import data_inputs
    from unified_net.data.sources import spec_inputs
    from unified_net.model.checkpoint import default_model_path

    if (args.calib or args.compare or args.int8_float) and not args.int8:
        raise ValueError("--calib, --compare and --int8-float belong to --int8")
    out = Path(args.out)
    if out.suffix != ".onnx":
        raise ValueError(f"--out {out}: the file name must end in .onnx")
    args.checkpoint = args.checkpoint or str(default_model_path())
    outputs = {"--out": out} | ({"--int8 output": int8_path(out)} if args.int8 else {})
    # Refused before any work; locked while the export runs.
    inputs = [args.checkpoint]
    if args.int8:  # calibration and comparison data: the given specs, else the config's train and val sources
        inputs += spec_inputs(args.calib) if args.calib else data_inputs(args.checkpoint, None, "train")
        inputs += spec_inputs(args.compare) if args.compare else data_inputs(args.checkpoint, None, "val")
    with guard_outputs(outputs, inputs, overwrite=args.overwrite):
        _export(args, out)
    return 0


def _export(args: argparse.Namespace, out: Path) -> None:
    """The export itself, once its outputs are guarded: the FP32 model, then the INT8 one."""
    from unified_net.export.onnx_export import default_input_size, export_onnx
    from unified_net.export.quantize import QuantizeError
    from unified_net.model.checkpoint import load_model

    model, cfg = load_model(args.checkpoint)
    top = sorted(name for name, _ in model.named_children())
    for prefix in (m for m in args.int8_float or [] if m != "none" and m.split(".")[0] not in top):  # before any output is written
        raise QuantizeError(f"--int8-float {prefix}: no layer of the model is named so (its modules: {', '.join(top)})")
    hw = default_input_size(cfg)
    if args.height or args.width:
        hw = (args.height or hw[0], args.width or hw[1])
    data = _int8_data(args, cfg, hw) if args.int8 else None  # before the export: bad data costs no export work
    export_onnx(model, cfg, out, hw, fast=not args.published)
    print(f"wrote {out} ({'published' if args.published else 'CPU-friendly'} graph, recorded input {hw[1]}x{hw[0]}, ONNX Runtime matches torch)")
    if data is not None:
        from unified_net.export.onnx_export import read_metadata
        from unified_net.export.quantize import compare_int8, quantize_int8
        from unified_net.runtime.onnx_runner import OnnxRunner

        frames, samples, where = data
        float_modules = None if args.int8_float is None else [m for m in args.int8_float if m != "none"]
        q = quantize_int8(out, int8_path(out), frames, float_modules=float_modules, progress=not args.no_progress)
        kept = read_metadata(q).get("float_modules") or []
        print(f"wrote {q} (INT8 QDQ, calibrated on {len(frames)} frames; in float: {', '.join(kept) if kept else 'no module'})")
        for line in compare_int8(OnnxRunner(out), OnnxRunner(q), samples, cfg, where, progress=not args.no_progress).lines():
            print(line)
