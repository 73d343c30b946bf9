"""The task registry: task types offered by installed distributions, one door for all.

In: a task type name (a config's `tasks.<instance>.type`, defaulting to the instance name).
Out: the task class (a `tasks.base.Task`) and who provided it (distribution and version).

Every task type, the three built-in ones included, is an entry point of the group
`unified_net.tasks` declared in its distribution's pyproject.toml, e.g.

    [project.entry-points."unified_net.tasks"]
    my_marks = "my_marks.task:MyMarksTask"

The group is read once, lazily (importlib.metadata); a type's module is imported only when a
config asks for that type, so a plugin that fails to import is named in one line and the other
types still load. Artefacts (checkpoints, .onnx files) record each task's type, distribution
and version (`provenance`), so a model that needs a plugin not installed here says which
package to install instead of failing on an unknown name.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tasks.base import Task

GROUP = "unified_net.tasks"
TYPE_KEY = "type"  # the key of a task's config entry that names its type


class TaskTypeError(ValueError):
    """A task type that is not installed, offered twice, or fails to load; one line naming it."""


@dataclass(frozen=True)
class TaskType:
    """One registered type: its name, the entry point's target ("module:Class") and provider."""

    name: str
    target: str
    distribution: str
    version: str
    entry_point: Any

    @functools.cached_property
    def cls(self) -> type[Task]:
        try:
            cls = self.entry_point.load()
        except Exception as err:  # any import-time error of a plugin is reported, not raised as is
            raise TaskTypeError(f"task type {self.name!r} ({self.target}, from {self.distribution} {self.version}) cannot be loaded: {type(err).__name__}: {err}") from None
        if not isinstance(cls, type) or not all(hasattr(cls, a) for a in ("Options", "head_meta", "build_head", "decode")):
            raise TaskTypeError(f"task type {self.name!r}: {self.target} (from {self.distribution}) is not a unified-net Task class")
        return cls


@functools.cache
def task_types() -> dict[str, TaskType]:
    """Every task type of the installed distributions, by name (read once)."""
    found: dict[str, TaskType] = {}
    for ep in metadata.entry_points(group=GROUP):
        dist = ep.dist
        entry = TaskType(ep.name, ep.value, dist.metadata["Name"] if dist else "?", dist.version if dist else "?", ep)
        other = found.get(ep.name)
        if other is not None and other.target != entry.target:
            found[ep.name] = TaskType(ep.name, f"{other.target} or {entry.target}", f"{other.distribution} and {entry.distribution}", "", None)
            continue
        found.setdefault(ep.name, entry)
    return found


def reload() -> None:
    """Forget what was read, so that distributions installed since are found (tests, notebooks)."""
    task_types.cache_clear()


def type_of(name: str, options: dict | None) -> str:
    """The type of the task instance `name` with config entry `options`."""
    value = (options or {}).get(TYPE_KEY, name)
    if not isinstance(value, str) or not value:
        raise TaskTypeError(f"task {name}: {TYPE_KEY} must be the name of a task type, got {value!r}")
    return value


def lookup(type_name: str, instance: str | None = None, recorded: dict | None = None) -> TaskType:
    """The registered type `type_name` (for the task instance `instance`). `recorded`: what an
    artefact recorded of it (distribution, version), for the install hint when it is missing."""
    types = task_types()
    entry = types.get(type_name)
    what = f"task {instance!r}" + (f" (type {type_name!r})" if instance != type_name else "") if instance else f"task type {type_name!r}"
    if entry is None:
        dist = (recorded or {}).get("distribution")
        if dist and dist != "?":
            raise TaskTypeError(f"{what} comes from the plugin {dist} {(recorded or {}).get('version', '')}".rstrip() + f", which is not installed here: pip install {dist}")
        known = ", ".join(sorted(types)) or "none (is unified-net installed? pip install -e .)"
        raise TaskTypeError(f"unknown {what}; installed task types: {known} (a plugin adds one under the entry point group {GROUP})")
    if entry.entry_point is None:
        raise TaskTypeError(f"{what} is offered by two distributions, {entry.distribution} ({entry.target}): uninstall one")
    return entry


def task_class(name: str, options: dict | None = None, recorded: dict | None = None) -> type[Task]:
    """The class of the task instance `name` configured with `options` (its `type`, else `name`)."""
    return lookup(type_of(name, options), name, recorded).cls


def build_task(name: str, options: dict | None = None) -> Task:
    """Task instance `name` from its config entry (the `type` key and the type's options)."""
    options = dict(options or {})
    cls = task_class(name, options)
    options.pop(TYPE_KEY, None)
    return cls(name, options)


def provenance(name: str, options: dict | None) -> dict[str, str]:
    """What artefacts record of a task instance's type: {"type", "distribution", "version"}."""
    entry = lookup(type_of(name, options), name)
    return {"type": entry.name, "distribution": entry.distribution, "version": entry.version}
