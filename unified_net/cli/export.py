"""`unified-net export`: checkpoint -> ONNX (CPU-friendly FP32, optionally INT8).

In: --checkpoint (.pt or .safetensors; default: the shipped model), --out MODEL.onnx, optional --height/--width (the
recorded input size; the graph accepts any multiple of 32), --int8 --calib SRC.
Out: MODEL.onnx (and MODEL.int8.onnx with --int8); prints the parity and INT8 accuracy checks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from unified_net.cli.arguments import positive_int
from unified_net.core.outputs import check_outputs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None, help="training checkpoint (.pt) or .safetensors model; default: the shipped model")
    parser.add_argument("--out", required=True, help="output .onnx path")
    parser.add_argument("--height", type=positive_int, help="input height recorded in the model (multiple of 32; default: the config's test size for 640x480)")
    parser.add_argument("--width", type=positive_int, help="input width recorded in the model (multiple of 32)")
    parser.add_argument("--published", action="store_true", help="export the graph as built (no BN folding / ConvT rewrite / channel padding)")
    parser.add_argument("--int8", action="store_true", help="also write an INT8 (static QDQ) model next to --out as NAME.int8.onnx")
    parser.add_argument("--calib", help="calibration frames for --int8: KIND:PATH data spec (as eval --data), image folder, MCAP log or video")
    parser.add_argument("--calib-frames", type=positive_int, default=64, help="at most this many calibration frames (every 4th is held out for the accuracy check)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing output files")


def int8_path(out: Path) -> Path:
    return out.with_name(out.stem + ".int8.onnx")


def run(args: argparse.Namespace) -> int:
    from unified_net.export.onnx_export import default_input_size, export_onnx
    from unified_net.model.checkpoint import default_model_path, load_model

    if args.int8 and not args.calib:
        raise ValueError("--int8 needs --calib SRC (a KIND:PATH data spec, an image folder, an MCAP log or a video)")
    out = Path(args.out)
    if out.suffix != ".onnx":
        raise ValueError(f"--out {out}: the file name must end in .onnx")
    args.checkpoint = args.checkpoint or str(default_model_path())
    outputs = {"--out": out} | ({"--int8 output": int8_path(out)} if args.int8 else {})
    check_outputs(outputs, [args.checkpoint, args.calib], overwrite=args.overwrite)
    model, cfg = load_model(args.checkpoint)
    hw = default_input_size(cfg)
    if args.height or args.width:
        hw = (args.height or hw[0], args.width or hw[1])
    export_onnx(model, cfg, out, hw, fast=not args.published)
    print(f"wrote {out} ({'published' if args.published else 'CPU-friendly'} graph, recorded input {hw[1]}x{hw[0]}, ONNX Runtime matches torch)")
    if args.int8:
        from unified_net.export.quantize import calibration_frames, compare_int8, quantize_int8, split_holdout
        from unified_net.runtime.onnx_runner import OnnxRunner

        calib, held = split_holdout(calibration_frames(args.calib, hw, args.calib_frames))
        q = quantize_int8(out, int8_path(out), calib)
        print(f"wrote {q} (INT8 QDQ, calibrated on {len(calib)} frames)")
        for line in compare_int8(OnnxRunner(out), OnnxRunner(q), held, cfg).lines():
            print(line)
    return 0
