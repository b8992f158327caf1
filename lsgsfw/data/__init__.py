"""Datasets: database and query views plus the map, from a folder (colmap) or generated (synthetic_uav)."""

from __future__ import annotations

from typing import Any

from .colmap_dataset import load_colmap_dataset, load_colmap_dataset_dir
from .dataset import Dataset
from .split import split_names

DATASET_NAMES = ("colmap", "synthetic_uav")


def load_dataset(cfg: Any) -> Dataset:
    """The :class:`Dataset` of a dataset config (``cfg.name`` selects: colmap, synthetic_uav)."""
    name = cfg.name
    if name == "colmap":
        return load_colmap_dataset(cfg)
    if name == "synthetic_uav":
        from .synthetic_uav import load_synthetic_uav  # generator code only when it is used

        return load_synthetic_uav(cfg)
    raise ValueError(f"unknown dataset {name!r}; available: {', '.join(DATASET_NAMES)}")


__all__ = ["Dataset", "load_dataset", "load_colmap_dataset", "load_colmap_dataset_dir", "split_names", "DATASET_NAMES"]
