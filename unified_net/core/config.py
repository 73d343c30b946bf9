"""YAML configuration: strict pydantic models, `--set key=value` overrides, resolved dumps.

Input: a YAML file path (+ overrides). Output: a validated `Config`. Unknown or misspelt
keys are errors that name the key and the file.

Paths (model.pretrained, train.init, data.train/val.N.path and .images; _path_places): a relative
path in a config file is relative to that file's folder, a relative path in a `--set` override
to the working directory (it is typed in a shell); both are made absolute when the config is
loaded, so the resolved config a run folder keeps (config.yaml, and the config in its
checkpoints) holds absolute paths that still hold for `--resume` from any folder. A config read
from a checkpoint or model (validate_tree) is taken as it is: relative paths there (written
before paths were resolved) stay relative to the working directory. Each path remembers where it
came from (PathOrigin), so that a missing one is reported with its key, the path as given, the
resolved path and the config file (require_path). A shipped model (.safetensors) stores its
paths relative to the folder it was written from (relative_paths).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from unified_net.core import registry
from unified_net.core.yaml_io import load_yaml


@dataclass(frozen=True)
class PathOrigin:
    """Where a path-valued config key came from: its key (e.g. "data.train.0.path"), the path
    as written, the file or override that wrote it, and the folder a relative one was resolved
    against (None: taken as it is)."""

    key: str
    given: str
    source: str
    base: str | None
    resolved: str


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")
    # field name -> PathOrigin, for the path-valued fields set from a config (see _path_places)
    _origins: dict[str, PathOrigin] = PrivateAttr(default_factory=dict)


class InputSize(Strict):
    height: int = 384  # training canvas (the paper warps to 384x384)
    width: int = 384
    test_short_side: int = Field(384, gt=0, le=4096)  # inference: short side, long side rounded up to 64

    @field_validator("height", "width")
    @classmethod
    def _multiple_of_32(cls, v: int) -> int:
        if v <= 0 or v % 32:
            raise ValueError(f"must be a positive multiple of 32, got {v}")
        return v


class ModelConfig(Strict):
    backbone: Literal["resnet18", "resnet34", "resnet50"] = "resnet18"
    pretrained: str | None = None  # local torchvision/timm state dict (safetensors or torch file)
    planes: int = Field(128, gt=0)  # decoder lateral/step channels
    input: InputSize = Field(default_factory=InputSize)


class SourceConfig(Strict):
    """One dataset source. `kind` picks the loader (unified_net.data.sources.LOADERS);
    `options` are validated by that loader."""

    kind: str
    path: str
    name: str | None = None  # defaults to the folder/file stem
    images: str | None = None  # image folder where the loader cannot infer it
    weight: float = Field(1.0, ge=0, allow_inf_nan=False)  # sampling weight when sources are mixed
    split: Literal["all", "train", "val"] = "all"
    val_fraction: float = Field(0.15, ge=0, le=1)  # share of groups (videos / sequences) held out for "val"
    split_seed: int = 0
    limit: int | None = Field(None, ge=1)  # use at most this many samples (smoke tests)
    options: dict[str, Any] = Field(default_factory=dict)

    def path_fields(self) -> list[str]:
        """The fields of this source that name files or folders: path (not the synthetic
        renderer's "generate") and images when set."""
        fields = [] if is_generated(self.kind, self.path) else ["path"]
        return fields + (["images"] if self.images is not None else [])

    @classmethod
    def parse_spec(cls, spec: str) -> "SourceConfig":
        """'KIND:PATH' (as in `eval --data`) -> SourceConfig."""
        kind, sep, path = spec.partition(":")
        if not sep or not kind or not path:
            raise ValueError(f"data spec {spec!r} must look like KIND:PATH, e.g. coco_keypoints:ann.json")
        return cls(kind=kind, path=path)

    def input_paths(self) -> list[Path]:
        """The files and folders this source is read from, which no output may be or replace:
        its path and image folder (coco_keypoints: images/ beside the JSON unless given)."""
        images = self.images or (str(Path(self.path).parent / "images") if self.kind == "coco_keypoints" else None)
        return [Path(self.path)] + ([Path(images)] if images else [])


class AugmentConfig(Strict):
    """One affine per sample + photometric jitter. Defaults: the paper's geometric ranges,
    NimbRoNet3-like photometric ranges."""

    enabled: bool = True
    flip: float = Field(0.5, ge=0, le=1)  # probability
    # What scale 1 means: "canvas" the letterbox fit of the whole image to the training canvas;
    # "inference" the image at the inference size (model.input.test_short_side), the canvas then
    # being a crop window that roams over it, so small balls keep the size the model sees live.
    scale_reference: Literal["canvas", "inference"] = "canvas"
    # With "inference": the share of samples letterboxed whole onto the canvas instead (as with
    # "canvas"), so large robots are also seen uncut, with every limb in view.
    whole_share: float = 0.0
    scale: tuple[float, float] = (0.5, 1.5)
    rotation: float = Field(40.0, ge=0, le=180)  # degrees, uniform in [-r, r]
    translation: float = Field(0.4, ge=0, allow_inf_nan=False)  # share of the canvas size (beyond the crop window's roaming range)
    brightness: float = Field(0.3, ge=0, le=1)
    contrast: float = Field(0.3, ge=0, le=1)
    saturation: float = Field(0.3, ge=0, le=1)
    hue: float = Field(0.03, ge=0, le=0.5)  # share of the hue circle
    blur: float = Field(0.2, ge=0, le=1)  # probability of a Gaussian blur
    noise: float = Field(0.02, ge=0, le=1)  # std of additive noise in [0, 1] units
    # Halls unlike the training ones (all off by default, so earlier recipes replay draw for draw):
    gamma: float = Field(0.0, ge=0, le=2)  # gamma drawn log-uniformly in [1/(1+g), 1+g]
    white_balance: float = Field(0.0, ge=0, le=0.5)  # per-channel gain in [1-w, 1+w] (bluer, redder light)
    darken: float = Field(0.0, ge=0, le=1)  # probability of a dim hall: brightness times 0.35-0.7
    motion_blur: float = Field(0.0, ge=0, le=1)  # probability of a linear motion blur, 3-9 px long

    @field_validator("scale")
    @classmethod
    def _scale_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 < v[0] <= v[1] < float("inf"):
            raise ValueError(f"must be [low, high] with 0 < low <= high, got {list(v)}")
        return v


class DataConfig(Strict):
    train: list[SourceConfig] = Field(default_factory=list)
    val: list[SourceConfig] = Field(default_factory=list)
    augment: AugmentConfig = Field(default_factory=AugmentConfig)
    max_bad_fraction: float = Field(0.05, ge=0, le=1)  # stop when more samples than this are unreadable
    cache_images: bool = True  # decode once, keep in RAM


class TrainConfig(Strict):
    # Counts are strict integers (`epochs: true` is not 1) with bounds that a real run stays in
    # (a thread count of 100000 crashed libgomp; a batch of 1e9 ran one step on 8 samples).
    epochs: int = Field(200, ge=1, le=1_000_000, strict=True)
    batch_size: int = Field(16, ge=1, le=4096, strict=True)
    lr: float = Field(1e-4, gt=0, allow_inf_nan=False)
    weight_decay: float = Field(1e-4, ge=0, allow_inf_nan=False)
    schedule: Literal["constant", "cosine", "onecycle"] = "constant"
    warmup_steps: int = Field(0, ge=0, le=10_000_000, strict=True)
    seed: int = Field(0, strict=True)
    val_every: int = Field(1, ge=1, strict=True)  # epochs
    best_metric: str = "loss"  # "loss" (lower is better) or e.g. "robot_pose.AP" (higher)
    checkpoint_every_steps: int = Field(0, ge=0, strict=True)  # 0: only at epoch ends
    num_workers: int = Field(0, ge=0, le=256, strict=True)
    threads: int | None = Field(None, ge=1, le=1024, strict=True)  # torch intra-op threads; None = torch default
    device: str = Field("cpu", pattern=r"^(cpu|cuda(:\d+)?)$")
    channels_last: bool = True
    grad_clip: float | None = Field(None, gt=0, allow_inf_nan=False)  # a negative value would flip the gradient
    nan_policy: Literal["stop", "skip"] = "stop"
    sync_bn: bool = False
    bf16: bool | Literal["auto"] = False  # bfloat16 autocast; auto: where the device has bf16 units (trainer.bf16_is_fast)
    max_steps: int | None = Field(None, ge=1, le=100_000_000, strict=True)  # stop after this many optimiser steps (smoke tests)
    # Exponential moving average of the weights (0: off): validation and best.pt use the averaged
    # weights, last.pt keeps the raw ones beside the average for --resume.
    ema_decay: float = Field(0.0, ge=0, lt=1, allow_inf_nan=False)
    deterministic: bool = False
    # Start from the weights of a checkpoint or shipped model (fresh optimiser and schedule):
    # tensors of the same name and shape are loaded, except those under an `init_fresh` prefix
    # (e.g. a head whose loss changed), which keep their initialisation.
    init: str | None = None
    init_fresh: list[str] = Field(default_factory=list)


class Config(Strict):
    model: ModelConfig = Field(default_factory=ModelConfig)
    tasks: dict[str, dict[str, Any]] = Field(default_factory=dict)  # validated per task
    data: DataConfig = Field(default_factory=DataConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)

    @field_validator("tasks")
    @classmethod
    def _task_entries(cls, v: dict) -> dict:
        if not v:
            raise ValueError("at least one task is needed")
        for name, opts in v.items():
            if opts is not None and not isinstance(opts, dict):
                raise ValueError(f"task {name}: expected a mapping of options, got {type(opts).__name__}")
        return {name: (opts or {}) for name, opts in v.items()}

    @model_validator(mode="after")
    def _best_metric_of_a_task(self) -> "Config":
        # The full list (loss terms, evaluation metrics) is known at the first validation, which
        # checks it again; a metric of a task the config does not train can never appear.
        name = self.train.best_metric.removeprefix("val.")
        if name != "loss" and name.split(".")[0] not in self.tasks:
            raise ValueError(f"train.best_metric {self.train.best_metric!r}: must be 'loss' or a metric of a configured task ({', '.join(self.tasks)}), e.g. {next(iter(self.tasks))}.<metric>")
        return self


class ConfigError(ValueError):
    """A config file or override that cannot be used; the message names the file and key."""


class ConfigPathError(ConfigError, FileNotFoundError):
    """A path named by a config that does not exist (see require_path)."""


GENERATE = "generate"  # the synthetic source's path for scenes rendered on the fly (not a path)


def is_generated(kind: Any, path: Any) -> bool:
    return kind == "synthetic" and path == GENERATE


def _path_places(tree: dict) -> Iterator[tuple[str, dict, str]]:
    """(key, the mapping that holds it, field) of each path-valued key set in a raw config
    tree: model.pretrained, train.init, data.train/val.N.path and .images."""
    for section, field in (("model", "pretrained"), ("train", "init")):
        node = tree.get(section)
        if isinstance(node, dict) and isinstance(node.get(field), str):
            yield f"{section}.{field}", node, field
    data = tree.get("data")
    for split in ("train", "val"):
        sources = data.get(split) if isinstance(data, dict) else None
        for i, src in enumerate(sources if isinstance(sources, list) else []):
            if not isinstance(src, dict):
                continue
            for field in ("path", "images"):
                value = src.get(field)
                if isinstance(value, str) and not (field == "path" and is_generated(src.get("kind"), value)):
                    yield f"data.{split}.{i}.{field}", src, field


def resolve_paths(tree: dict, base: Path | None, source: str, origins: dict[str, PathOrigin] | None = None) -> dict[str, PathOrigin]:
    """Make the relative paths of `tree` absolute against `base` (in place; None: leave them as
    they are) -> key -> PathOrigin. A key already in `origins` whose value is the one resolved
    then keeps that origin (a second pass after the overrides touches only what they set)."""
    out = {}
    for key, node, field in _path_places(tree):
        value = node[field]
        known = (origins or {}).get(key)
        if known is not None and known.resolved == value:
            out[key] = known
            continue
        relative = base is not None and not os.path.isabs(value)
        # abspath, not resolve(): `..` is taken as written, beside the folder the user sees.
        node[field] = os.path.abspath(os.path.join(base, value)) if relative else value
        out[key] = PathOrigin(key, value, source, str(base) if relative else None, node[field])
    return out


def relative_paths(tree: dict, base: str | Path) -> dict:
    """A config tree (as dumped) -> a copy whose absolute paths are relative to `base`
    (os.path.relpath; a path on another drive stays absolute). For a shipped model: a config read
    from a model resolves relative paths against the working directory, so a model written from
    a checkout's root names no machine's folders and reads the same from any clone's root."""
    tree = copy.deepcopy(tree)
    for _, node, field in _path_places(tree):
        value = node[field]
        if os.path.isabs(value):
            try:
                node[field] = os.path.relpath(value, base)
            except ValueError:  # another drive (Windows)
                pass
    return tree


def _attach_origins(cfg: "Config", origins: dict[str, PathOrigin]) -> None:
    """Hand each PathOrigin to the model object that holds its field."""
    for key, origin in origins.items():
        parts = key.split(".")  # model.pretrained, train.init, data.train.0.path
        owner = getattr(cfg, parts[0]) if len(parts) == 2 else getattr(cfg.data, parts[1])[int(parts[2])]
        owner._origins[parts[-1]] = origin


def require_path(model: Strict, field: str, what: str, error: type[Exception] = ConfigPathError) -> Path:
    """The path in `model.<field>` (a path-valued config key) if it exists; else `error` (a
    caller's own FileNotFoundError kind) in one line: the config file, the key, what it should be, the path as given and the resolved
    path, e.g. "configs/x.yaml: data.train.0.path: voc data ../data/a not found (resolved
    against the config's folder: /work/data/a)"."""
    value = getattr(model, field)
    path = Path(value)
    if path.exists():
        return path
    origin = model._origins.get(field)
    if origin is not None and origin.resolved != value:  # replaced in code since it was read
        origin = None
    if origin is not None and origin.base is not None:
        folder = "the working directory" if origin.source == "--set" else "the config's folder"
        where = f" (resolved against {folder}: {value})"
    else:
        where = "" if path.is_absolute() else f" (resolved against the working directory: {os.path.abspath(value)})"
    named = f"{origin.source}: {origin.key}: {what} {origin.given}" if origin is not None else f"{value}: {what}"
    raise error(f"{named} not found{where}")


def _set_dotted(tree: dict, dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = tree
    for k in keys[:-1]:
        if isinstance(node, list):
            node = node[int(k)]
            continue
        node = node.setdefault(k, {})
        if node is None:
            node = {}
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def apply_overrides(tree: dict, overrides: list[str]) -> dict:
    """['train.lr=3e-4', 'tasks.ball_goal.weight=2'] -> tree with the values set (YAML-typed)."""
    for item in overrides or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. train.lr=3e-4")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as err:
            raise ConfigError(f"--set {item!r}: the value is not valid YAML ({str(err).splitlines()[0]})") from None
        try:
            _set_dotted(tree, key.strip(), value)
        except (IndexError, ValueError, TypeError, AttributeError):
            raise ConfigError(f"--set {item!r}: {key.strip()} names no place in the config (a list index out of range, or a key below a plain value)") from None
    return tree


def validation_lines(err: ValidationError, prefix: str = "", unknown: str = "unknown key", strip_value_error: bool = True) -> list[str]:
    """A pydantic ValidationError -> one "PREFIX.LOC: problem" line per error (extra keys: "`unknown` (check the spelling)")."""
    lines = []
    for e in err.errors():
        loc = prefix + ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ") if strip_value_error else e["msg"]
        msg = f"{unknown} (check the spelling)" if e["type"] == "extra_forbidden" else msg
        lines.append(f"{loc}: {msg}" if loc else msg)
    return lines


def _format_errors(err: ValidationError, source: str, prefix: str = "") -> str:
    """One line for one problem ("FILE: invalid config: KEY: problem"), else one line per key;
    `prefix` is the dotted path of the validated part (e.g. "tasks.ball_goal.")."""
    lines = validation_lines(err, prefix)
    if len(lines) == 1:
        return f"{source}: invalid config: {lines[0]}"
    return "\n  ".join([f"{source}: invalid config"] + lines)


def validate_tree(tree: dict, source: str = "<config>", recorded: dict | None = None, origins: dict[str, PathOrigin] | None = None) -> Config:
    """Validate a plain dict as a Config, including every task's options against its type (see
    core.registry). `recorded`: an artefact's per-task metadata (its plugins' distributions),
    named in the error when a type is not installed. `origins`: where its paths came from
    (load_config); without them its paths are taken as they are, from `source`."""
    try:
        cfg = Config.model_validate(tree)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from None
    _attach_origins(cfg, origins if origins is not None else resolve_paths(tree, None, source))
    resolved = {}
    for name, opts in cfg.tasks.items():
        try:
            task_class = registry.task_class(name, opts, (recorded or {}).get(name))
        except registry.TaskTypeError as err:
            raise ConfigError(f"{source}: tasks.{name}: {err}") from None
        options = {k: v for k, v in opts.items() if k != registry.TYPE_KEY}
        try:
            # Stored fully resolved (type and defaults filled in).
            resolved[name] = {registry.TYPE_KEY: registry.type_of(name, opts), **task_class.Options.model_validate(options).model_dump()}
        except ValidationError as err:
            raise ConfigError(_format_errors(err, source, f"tasks.{name}.")) from None
    cfg.tasks = resolved
    return cfg


def load_config(path: str | Path, overrides: list[str] | None = None) -> Config:
    """Read a YAML config (safe constructors, a key given twice refused: core.yaml_io), apply
    overrides, validate strictly. Relative paths of the file resolve against its folder, those
    of the overrides against the working directory (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        tree = load_yaml(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}); a config is a YAML text file") from None
    if not isinstance(tree, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    origins = resolve_paths(tree, Path(os.path.abspath(path.parent)), str(path))
    tree = apply_overrides(tree, overrides or [])
    origins = resolve_paths(tree, Path.cwd(), "--set", origins)
    return validate_tree(tree, str(path), origins=origins)


def dump_config(cfg: Config) -> str:
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
