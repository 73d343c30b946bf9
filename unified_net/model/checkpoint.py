"""Checkpoints: atomic writes, safe loads (weights_only / safetensors), the default model.

A training checkpoint (.pt) is a plain dict: format, config (resolved, plain data),
metadata (class/keypoint names), model state, and for resuming optimizer, scheduler,
epoch, step, sampler and RNG states. A shipped model (.safetensors) holds the weights
(FP16 or FP32) with the config and metadata as JSON in the file's metadata.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save

from unified_net.core import registry
from unified_net.core.config import Config, relative_paths, validate_tree
from unified_net.core.outputs import atomic_write
from unified_net.model.network import UnifiedNet, build_tasks

FORMAT = "unified-net/1"
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_MODEL = WEIGHTS_DIR / "unified.safetensors"


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit; the message names the file."""


def task_metadata(cfg: Config) -> dict[str, Any]:
    """Per task instance: the names viewers need (classes, keypoints, ...) and its type's
    provenance (type, distribution, version), so a missing plugin can be named on load."""
    return {name: {**t.metadata(), **registry.provenance(name, cfg.tasks[name])} for name, t in build_tasks(cfg).items()}


def save_checkpoint(path: str | Path, model: torch.nn.Module, cfg: Config, **state: Any) -> None:
    payload = {
        "format": FORMAT,
        "config": cfg.model_dump(mode="json"),
        "metadata": task_metadata(cfg),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        **state,
    }
    atomic_write(Path(path), lambda f: torch.save(payload, f))


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a .pt checkpoint with weights_only=True, or a .safetensors model, as a dict with
    at least "config", "metadata" and "model"."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    if path.suffix.lower() == ".onnx":
        raise CheckpointError(f"{path}: an ONNX model, not a checkpoint; this command needs the .pt or .safetensors it was exported from (infer runs .onnx files with --model)")
    if path.suffix == ".safetensors":
        try:
            with safe_open(str(path), "pt") as f:
                meta = f.metadata() or {}
            tensors = load_file(str(path))
        except Exception as err:
            raise CheckpointError(f"{path}: not a readable safetensors file ({err})") from None
        if "config" not in meta:
            raise CheckpointError(f"{path}: safetensors file has no unified-net config in its metadata")
        try:
            return {"format": meta.get("format", FORMAT), "config": json.loads(meta["config"]), "metadata": json.loads(meta.get("metadata", "{}")), "model": tensors}
        except json.JSONDecodeError as err:
            raise CheckpointError(f"{path}: the unified-net metadata (config/metadata) is not valid JSON ({err})") from None
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise CheckpointError(f"{path}: corrupt or not a unified-net checkpoint ({type(err).__name__}: {str(err)[:200]})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT or "model" not in ckpt:
        raise CheckpointError(f"{path}: not a unified-net checkpoint (expected format {FORMAT})")
    return ckpt


def config_of(ckpt: dict[str, Any], source: str = "<checkpoint>") -> Config:
    return validate_tree(ckpt["config"], source, ckpt.get("metadata"))


def load_model(path: str | Path | None = None, dtype: torch.dtype = torch.float32):
    """Checkpoint or shipped model -> (UnifiedNet in eval mode, Config). None = default model."""
    path = Path(path) if path is not None else default_model_path()
    ckpt = read_checkpoint(path)
    cfg = config_of(ckpt, str(path))
    cfg.model.pretrained = None  # the checkpoint holds the weights
    model = UnifiedNet(cfg)
    state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in ckpt["model"].items()}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError:
        own = model.state_dict()
        missing = [k for k in own if k not in state]
        unexpected = [k for k in state if k not in own]
        shapes = [k for k in state if k in own and own[k].shape != state[k].shape]
        raise CheckpointError(
            f"{path}: weights do not match the architecture in its config "
            f"({len(missing)} missing, {len(unexpected)} unexpected, {len(shapes)} of another shape, e.g. {(missing + unexpected + shapes)[:3]})"
        ) from None
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:  # it runs, but every output is meaningless: say so instead of exiting 0 in silence
        print(f"warning: {path}: {len(bad)} weight tensors hold NaN or inf (e.g. {bad[0]}); the network's outputs are meaningless", file=sys.stderr)
    return model.eval(), cfg


def load_init_weights(model: torch.nn.Module, path: str | Path, fresh: list[str] = ()) -> dict[str, list[str]]:
    """Weights of a checkpoint / shipped model into `model`, in place: every tensor whose name
    and shape match, except names starting with a prefix in `fresh`. -> {"loaded", "fresh",
    "missing", "mismatched"} name lists, so the caller can report what was not taken."""
    own = model.state_dict()
    unmatched = [p for p in fresh if not any(name.startswith(p) for name in own)]
    if unmatched:  # a misspelt prefix would silently load the old weights of what was meant to start fresh
        raise CheckpointError(f"train.init_fresh: {', '.join(repr(p) for p in unmatched)} is the start of no tensor name of this model "
                              f"(its modules: {', '.join(sorted({n.split('.')[0] for n in own}))})")
    ckpt = read_checkpoint(path)
    report: dict[str, list[str]] = {"loaded": [], "fresh": [], "missing": [], "mismatched": []}
    take = {}
    for name, tensor in own.items():
        theirs = ckpt["model"].get(name)
        if any(name.startswith(p) for p in fresh):
            report["fresh"].append(name)
        elif theirs is None:
            report["missing"].append(name)
        elif theirs.shape != tensor.shape:
            report["mismatched"].append(name)
        else:
            take[name] = theirs.to(tensor.dtype)
            report["loaded"].append(name)
    if not take:
        raise CheckpointError(f"{path}: no tensor fits this architecture (train.init)")
    model.load_state_dict(take, strict=False)
    return report


def save_safetensors(ckpt_path: str | Path | dict, out: str | Path, fp16: bool = True) -> Path:
    """A training checkpoint (path, or as read) -> a shipped model file (weights only, FP16 by
    default) whose config's paths are relative to the working directory (relative_paths: write
    it from the checkout's root, and it carries no machine's folders)."""
    ckpt = read_checkpoint(ckpt_path) if isinstance(ckpt_path, (str, Path)) else ckpt_path
    tensors = {k: (v.half() if fp16 and v.is_floating_point() else v).contiguous() for k, v in ckpt["model"].items()}
    config = relative_paths(ckpt["config"], Path.cwd())
    meta = {"format": FORMAT, "config": json.dumps(config), "metadata": json.dumps(ckpt["metadata"])}
    data = save(tensors, metadata=meta)
    atomic_write(Path(out), lambda f: f.write(data))
    return Path(out)


def save_with_task_options(ckpt_path: str | Path, out: str | Path, updates: dict[str, dict]) -> Path:
    """The checkpoint with some task options replaced (operating points) -> `out`: a .pt keeps
    everything else as it was, a .safetensors becomes a shipped FP16 model."""
    ckpt = read_checkpoint(ckpt_path)
    tree = json.loads(json.dumps(ckpt["config"]))
    for task, options in updates.items():
        tree["tasks"][task] = {**tree["tasks"][task], **options}
    cfg = validate_tree(tree, f"{ckpt_path} with new options")
    ckpt = {**ckpt, "config": cfg.model_dump(mode="json")}
    out = Path(out)
    if out.suffix == ".safetensors":
        return save_safetensors(ckpt, out)
    atomic_write(out, lambda f: torch.save(ckpt, f))
    return out


def default_model_path() -> Path:
    if not DEFAULT_MODEL.is_file():
        raise CheckpointError(
            f"no default model shipped at {DEFAULT_MODEL}; pass --model CHECKPOINT "
            "(train one with `unified-net train --config configs/unified.yaml`)"
        )
    return DEFAULT_MODEL
