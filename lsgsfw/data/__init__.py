"""Datasets: database and query views plus the map, read from a folder (colmap, transforms_json) or
generated (synthetic_uav); the ``dataset_builtin`` plugin registers these loaders."""

from __future__ import annotations

from typing import Any

from .colmap_dataset import load_colmap_dataset, load_colmap_dataset_dir
from .dataset import Dataset
from .split import split_names
from .transforms_json_dataset import load_transforms_json_dataset, load_transforms_json_dataset_dir


def load_dataset(cfg: Any) -> Dataset:
    """The :class:`Dataset` of a dataset config, built by the dataset plugin that ``cfg.name`` names
    (built in: colmap, synthetic_uav, transforms_json); an unknown name lists the available ones."""
    from ..plugin import get_registry  # not at import time: the registry imports this package

    return get_registry().create("dataset", cfg)


__all__ = [
    "Dataset", "load_dataset", "load_colmap_dataset", "load_colmap_dataset_dir", "load_transforms_json_dataset",
    "load_transforms_json_dataset_dir", "split_names",
]
