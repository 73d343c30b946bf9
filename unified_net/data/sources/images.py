"""images: a folder of images without labels (inference, calibration) -> samples.

Reads: the images (IMAGE_SUFFIXES) of cfg.images or cfg.path, sub-folders with recursive.
Yields: image, image_id (path relative to the folder), group (the stem); every task None.
Options (ImagesOptions): recursive.
"""

from __future__ import annotations

from unified_net.core.config import SourceConfig
from unified_net.data.sources.common import DataError, Options, Record, SampleList, existing, images_in, materialise, parse_options
from unified_net.io.image_limits import IMAGE_SUFFIXES


class ImagesOptions(Options):
    recursive: bool = False


def load_images(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """A folder of images without labels (inference, calibration): every task None."""
    opts = parse_options(ImagesOptions, cfg)
    folder = existing(cfg.images or cfg.path, "image folder", want_dir=True)
    paths = images_in(folder, opts.recursive)
    if not paths:
        raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    records = [Record(p, p.relative_to(folder).as_posix(), p.stem, lambda image: {}) for p in paths]
    return materialise(records, cfg, progress, max_bad_fraction)
