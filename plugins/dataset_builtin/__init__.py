"""Built-in plugin dataset_builtin: the ``colmap``, ``synthetic_uav`` and ``transforms_json`` datasets.

The loaders live in :mod:`lsgsfw.data` (they are the framework's readers, used by other commands
too); this plugin only registers them, so datasets are chosen by name through the registry exactly
as a third-party format would be, and ``$LSGSFW_DISABLE_PLUGINS=dataset_builtin`` removes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from lsgsfw.config import ColmapDatasetConfig, SyntheticUAVConfig, TransformsJsonDatasetConfig
from lsgsfw.plugin import hookimpl

if TYPE_CHECKING:
    from lsgsfw.data import Dataset
    from lsgsfw.plugin import Registry


def load_colmap(cfg: Any) -> Dataset:
    from lsgsfw.data.colmap_dataset import load_colmap_dataset

    return load_colmap_dataset(cfg)


def load_synthetic_uav(cfg: Any) -> Dataset:
    from lsgsfw.data.synthetic_uav import load_synthetic_uav  # generator code only when it is used

    return load_synthetic_uav(cfg)


def load_transforms_json(cfg: Any) -> Dataset:
    from lsgsfw.data.transforms_json_dataset import load_transforms_json_dataset

    return load_transforms_json_dataset(cfg)


@hookimpl
def lsgsfw_register(registry: Registry) -> None:
    registry.add("dataset", "colmap", load_colmap, ColmapDatasetConfig)
    registry.add("dataset", "synthetic_uav", load_synthetic_uav, SyntheticUAVConfig)
    registry.add("dataset", "transforms_json", load_transforms_json, TransformsJsonDatasetConfig)
