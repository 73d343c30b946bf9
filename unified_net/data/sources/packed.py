"""packed: a data pack (zip) written by `unified_net.training.gpu_recipe pack` -> its samples.

Reads: cfg.path, a pack of unified_net.data.pack (JPEG images, PNG masks, labels as packed).
Yields: the packed samples with source renamed to this source's name; split and limit apply.
Options (PackedOptions): source (one packed source by name; None: all of it).
"""

from __future__ import annotations

from unified_net.core.config import SourceConfig
from unified_net.data.sources.common import DataError, Options, SampleList, existing, parse_options, select, source_name


class PackedOptions(Options):
    source: str | None = None  # the pack's source of this name; None: all of it


def load_packed(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """A data pack written by `unified_net.training.gpu_recipe pack` (unified_net.data.pack) -> its samples."""
    from unified_net.data.pack import read_pack

    opts = parse_options(PackedOptions, cfg)
    path = existing(cfg.path, "data pack", want_dir=False)
    try:
        samples = read_pack(path, opts.source)
    except ValueError as err:
        raise DataError(str(err)) from None
    name = source_name(cfg)
    return SampleList(select([s.copy_with(source=name) for s in samples], cfg), [])
