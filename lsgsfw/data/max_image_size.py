"""``dataset.max_image_size`` of the photo datasets: the setting checked, and one log line when photos load downscaled."""

from __future__ import annotations

import logging

from .dataset import Dataset

log = logging.getLogger("lsgsfw")


def checked_max_image_size(value: int) -> int:
    """``value`` as an int; ValueError for a negative one (a typo would otherwise keep the full size silently)."""
    if int(value) < 0:
        raise ValueError(f"dataset.max_image_size must be >= 0 (0 keeps the files' size), got {value}")
    return int(value)


def log_downscaled_sizes(dataset: Dataset, max_image_size: int) -> list[str]:
    """Log (info) each distinct ``file size -> loaded size`` of the dataset's views; returns the pairs logged."""
    pairs = sorted({
        f"{view.loader.expected_size[0]}x{view.loader.expected_size[1]} -> {view.camera.width}x{view.camera.height}"
        for view in [*dataset.database, *dataset.queries]
        if getattr(view.loader, "output_size", None) is not None and hasattr(view.loader, "expected_size")
    })
    if pairs:
        log.info("dataset.max_image_size=%d: photos load downscaled (%s), K with them; dataset.max_image_size=0 keeps "
                 "the files' size", max_image_size, ", ".join(pairs))
    return pairs
