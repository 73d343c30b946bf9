"""ONNX Runtime runner: (B, 3, H, W) float32 normalised RGB -> dict[output name, ndarray].

Reads the config and names embedded by unified_net.export.onnx_export, so an .onnx file is all a
robot needs. runners.load_runner opens an .onnx model or a checkpoint behind the same
runner interface.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from unified_net.core.config import Config, validate_tree
from unified_net.model.checkpoint import CheckpointError

METADATA_PREFIX = "unified_net."  # the keys of the ONNX metadata_props that unified_net.export.onnx_export writes
SPINNING = ("always", "in-run", "never")


def session_options(threads: int | None = None, spinning: str = "always"):
    """The ONNX Runtime SessionOptions every unified-net session uses (see OnnxRunner): full
    graph optimisation, `threads` intra-op threads (None: ONNX Runtime's default), one inter-op
    thread, the `spinning` policy, warnings off."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if threads:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    if spinning not in SPINNING:
        raise ValueError(f"spinning must be one of {SPINNING}, got {spinning!r}")
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0" if spinning == "never" else "1")
    if spinning == "in-run":
        opts.add_session_config_entry("session.force_spinning_stop", "1")
    opts.log_severity_level = 3  # warnings about unused initialisers are noise here
    return opts


class OnnxRunner:
    """CPU provider, full graph optimisation (enables the AVX-512 blocked conv layout),
    `threads` intra-op threads (None: ONNX Runtime's default). `spinning` is when idle worker
    threads busy-wait for work: "always" (ONNX Runtime's default, fastest back to back, but
    idle workers keep spinning for a while after each call), "in-run" (between the operators
    of a call, stopped when it returns, so the cores go to decoding and parsing between
    calls) or "never". In the 2-core log pipeline the three measured alike."""

    def __init__(self, path: str | Path, threads: int | None = None, spinning: str = "always"):
        import onnxruntime as ort

        self.path = Path(path)
        self.threads = threads  # None: ONNX Runtime's default (every core)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: ONNX model not found")
        opts = session_options(threads, spinning)
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # ORT raises its own exception types for unreadable graphs
            raise CheckpointError(f"{self.path}: not a loadable ONNX model ({type(err).__name__}: {str(err)[:200]})") from None
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.metadata = self._read_metadata()

    def _read_metadata(self) -> dict:
        props = self.session.get_modelmeta().custom_metadata_map
        try:
            return {k[len(METADATA_PREFIX):]: json.loads(v) for k, v in props.items() if k.startswith(METADATA_PREFIX)}
        except json.JSONDecodeError as err:
            raise CheckpointError(f"{self.path}: the unified-net metadata is not valid JSON ({err})") from None

    @property
    def config(self) -> Config:
        """The resolved config embedded at export time."""
        if "config" not in self.metadata:
            raise CheckpointError(f"{self.path}: ONNX model has no unified-net config in its metadata (export it with `unified-net export`)")
        return validate_tree(self.metadata["config"], str(self.path), self.metadata.get("tasks"))

    def __call__(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        x = np.ascontiguousarray(batch, dtype=np.float32)
        if x.ndim != 4 or x.shape[1] != 3 or x.shape[2] % 32 or x.shape[3] % 32:
            raise ValueError(f"{self.path}: input must be (B, 3, H, W) with H, W multiples of 32, got {x.shape}")
        return dict(zip(self.output_names, self.session.run(self.output_names, {self.input_name: x})))

