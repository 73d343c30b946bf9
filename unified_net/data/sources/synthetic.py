"""synthetic: rendered scenes from unified_net.synth.dataset -> samples of every task.

Reads: nothing (cfg.path "generate": scenes rendered on the fly) or a folder written by
unified_net.synth.dataset.write_dataset (COCO JSON, images/, masks/).
Yields: the renderer's samples (detection boxes, keypoints, seg); split and limit apply like
to any source. With split all and path generate the lazy scene list comes back as is.
Options (checked by unified_net.synth.dataset): count (default: the source's
limit, else 100), seed, width, height, league for "generate"; none for a folder.
"""

from __future__ import annotations

from unified_net.core.config import SourceConfig
from unified_net.data.sources.common import SampleList, select


def load_synthetic_source(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Rendered scenes from unified_net.synth.dataset (imported here so that importing the sources
    package does not load the renderer); split and limit apply to its samples like to any source."""
    from unified_net.synth.dataset import load_synthetic

    scenes = load_synthetic(cfg)
    if cfg.split == "all" and cfg.path == "generate":
        return scenes  # rendered on demand (lazy): fresh scenes cost no memory
    return SampleList(select(list(scenes), cfg), [])
