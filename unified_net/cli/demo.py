"""`make demo`: run the default model on the committed sample match log and write a rerun
recording (runs/demo/sample_match.rrd), then print how to open it.

Without a shipped default model (unified_net/weights/unified.safetensors) it first trains
configs/tiny.yaml on synthetic scenes for a few minutes at most and says so: a smoke run of
the whole pipeline, not a useful detector.
"""

from __future__ import annotations

import sys
from pathlib import Path

from unified_net.cli.main import main as cli
from unified_net.core.config import load_config
from unified_net.model.checkpoint import CheckpointError, default_model_path
from unified_net.training.trainer import train

REPO = Path(__file__).resolve().parents[2]
SAMPLE_LOG = REPO / "logs" / "sample_match.mcap"
OUT_DIR = REPO / "runs" / "demo"
FALLBACK_STEPS = 150  # tiny config, batch 4 at 128x128: well under three minutes on 2 cores


def fallback_model() -> Path:
    ckpt = OUT_DIR / "tiny" / "last.pt"
    if ckpt.is_file():
        print(f"using the demo model trained earlier: {ckpt}")
        return ckpt
    print(
        "No trained default model is shipped yet, so the demo trains configs/tiny.yaml on synthetic\n"
        f"scenes for {FALLBACK_STEPS} steps (a few minutes at most) and runs that. Its results only show\n"
        "the pipeline working end to end; they are not meaningful detections."
    )
    cfg = load_config(REPO / "configs" / "tiny.yaml", [f"train.max_steps={FALLBACK_STEPS}", "train.epochs=1000", "data.train.0.options.count=64"])
    train(cfg, ckpt.parent)
    return ckpt


def main() -> int:
    if not SAMPLE_LOG.is_file():
        print(f"error: the sample log {SAMPLE_LOG} is missing (regenerate it with `unified-net synth --match`)", file=sys.stderr)
        return 2
    try:
        model = default_model_path()
        print(f"default model: {model}")
    except CheckpointError:
        model = fallback_model()
    rrd, jsonl = OUT_DIR / "sample_match.rrd", OUT_DIR / "sample_match.jsonl"
    earlier = [p for p in (rrd, jsonl) if p.exists()]
    if earlier:  # the demo's own outputs of an earlier run: said before they are replaced
        print(f"replacing the earlier demo outputs: {', '.join(str(p) for p in earlier)}")
    code = cli(["infer", str(SAMPLE_LOG), "--model", str(model), "--rrd", str(rrd), "--jsonl", str(jsonl), "--overwrite"])
    if code == 0:
        rel = rrd.relative_to(REPO) if rrd.is_relative_to(REPO) else rrd
        print(f"\nwrote {rel}; open it with:\n  .venv/bin/rerun {rel}")
    return code


if __name__ == "__main__":
    sys.exit(main())
