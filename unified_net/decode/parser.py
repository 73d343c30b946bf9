"""The parser: raw network outputs of all tasks -> one `Frame` per image, in original pixels.

In: `outputs`, a dict of (B, C, h, w) float32 arrays named as in the network output contract
(from the torch or the ONNX Runtime runner alike), and one `preprocess.Letterbox` per image.
Out: `results.Frame`s holding each task instance's result (its own type: detections, robot
poses, the segmentation label map at the original image size with the field boundary, or a
plugin's); two results claiming one JSON key is a ParseError.

The parser checks each task's maps against its `HeadMeta` (names, channels, strides) and asks
the task's codec to decode them (heads/); it knows no task by name. Non-finite or constant
maps give empty results.
"""

from __future__ import annotations

import numpy as np

from tasks.base import Task
from unified_net.core import registry
from unified_net.core.preprocess import Letterbox
from unified_net.core.results import Frame, ResultClash, check_keys


class ParseError(ValueError):
    """Outputs that do not fit the parser's tasks (missing map, wrong shape, batch mismatch)."""


def build_task(name: str, options: dict) -> Task:
    try:
        return registry.build_task(name, options)
    except registry.TaskTypeError as err:
        raise ParseError(str(err)) from None
    except ValueError as err:
        raise ParseError(f"task {name}: {err}") from None


class FrameParser:
    """Built from a checkpoint config's resolved `tasks` dict (task name -> options)."""

    def __init__(self, task_options: dict[str, dict]):
        self.task_options = dict(task_options)
        self.tasks = [build_task(name, options) for name, options in task_options.items()]
        self.metas = [task.head_meta() for task in self.tasks]

    def for_tracking(self) -> FrameParser:
        """The parser of tracked frames: each task decoded with its track_options (weaker
        candidates, which the tracker keeps only where they continue a track: see `weak`)."""
        return FrameParser({t.name: t.track_options() or self.task_options[t.name] for t in self.tasks})

    def weak(self, task_name: str, item) -> bool:
        """Whether `item` of task `task_name`'s result lies below that task's operating point
        (this parser's options: ask the parser the tracked frames did not come from)."""
        return any(t.name == task_name and t.weak(item) for t in self.tasks)

    def _maps(self, outputs: dict[str, np.ndarray], meta, batch: int, net_hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """One task's maps from the outputs, checked against its contract."""
        maps = {}
        for spec in meta.maps:
            key = f"{meta.task}.{spec.name}"
            if key not in outputs:
                if spec.optional:
                    continue
                raise ParseError(f"network outputs lack {key!r} (have: {', '.join(sorted(outputs)) or 'none'})")
            arr = np.asarray(outputs[key])
            want = (net_hw[0] // spec.stride, net_hw[1] // spec.stride)
            if arr.ndim != 4 or arr.shape[0] != batch or tuple(arr.shape[2:]) != want:
                raise ParseError(f"output {key!r} has shape {arr.shape}, expected ({batch}, C, {want[0]}, {want[1]}) for a {net_hw[0]}x{net_hw[1]} input")
            if arr.shape[1] != spec.channels:
                names = f" for the classes {list(meta.classes)}" if meta.classes else ""
                raise ParseError(f"{key} has {arr.shape[1]} channels, expected {spec.channels}{names}")
            maps[spec.name] = arr
        return maps

    def parse(
        self,
        outputs: dict[str, np.ndarray],
        letterboxes: list[Letterbox],
        image_ids: list[str] | None = None,
        topics: list[str] | None = None,
        stamps: list[int | None] | None = None,
    ) -> list[Frame]:
        """A batch of raw outputs -> one Frame per letterbox (same order)."""
        batch = len(letterboxes)
        if batch == 0:
            return []
        net_hw = (letterboxes[0].net_h, letterboxes[0].net_w)
        if any((lb.net_h, lb.net_w) != net_hw for lb in letterboxes):
            raise ParseError("all images of a batch must share one network input size")
        for name, values in (("image_ids", image_ids), ("topics", topics), ("stamps", stamps)):
            if values is not None and len(values) != batch:
                raise ParseError(f"{name} has {len(values)} entries for {batch} images")
        task_maps = [self._maps(outputs, meta, batch, net_hw) for meta in self.metas]

        frames = []
        for b, lb in enumerate(letterboxes):
            results: dict = {}
            for task, maps in zip(self.tasks, task_maps):
                try:
                    results[task.name] = task.decode({k: v[b] for k, v in maps.items()}, lb)
                except ValueError as err:
                    raise ParseError(f"{task.name}: {err}") from None
            try:
                check_keys(results)
            except ResultClash as err:
                raise ParseError(str(err)) from None
            frames.append(
                Frame(
                    width=lb.orig_w,
                    height=lb.orig_h,
                    results=results,
                    image_id="" if image_ids is None else str(image_ids[b]),
                    topic="" if topics is None else topics[b],
                    stamp_ns=None if stamps is None else stamps[b],
                )
            )
        return frames
