"""``dataset=transforms_json``: a NeRF / instant-ngp / nerfstudio capture.

::

    DIR/transforms.json            frames with file_path and transform_matrix (``dataset.transforms``)
    DIR/<file_path> ...            the photos, relative to the json file's folder
    DIR/map.ply                    the 3DGS map, or DIR/point_cloud/iteration_*/point_cloud.ply;
                                   ``dataset.map`` overrides

The map must be in the frame of the transform matrices (a nerfstudio export that re-centres and
rescales the poses is in another frame). Poses are converted to ``cam_from_world`` with OpenCV
axes by :func:`lsgsfw.io.transforms_json.read_transforms_json`; distorted OPENCV cameras are
undistorted at load. Split as everywhere: view names (the ``file_path`` strings) sorted, every
``query_every``-th (offset ``query_offset``) is a query whose pose is the ground truth.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ..io.errors import FormatError
from ..io.image_loader import fit_long_side
from ..io.transforms_json import read_transforms_json
from ..types import View
from .colmap_dataset import _map_path, find_map, required_root
from .dataset import Dataset
from .max_image_size import checked_max_image_size, log_downscaled_sizes
from .split import split_names


def load_transforms_json_dataset_dir(
    root: str | Path,
    transforms: str = "transforms.json",
    map_path: str | Path | None = None,
    query_every: int = 3,
    query_offset: int = 0,
    max_image_size: int = 0,
    name: str = "transforms_json",
    map_required: bool = True,
) -> Dataset:
    """The :class:`Dataset` of a capture folder (see the module docstring).

    Raises FileNotFoundError (folder, json, map or image files missing) and FormatError (malformed
    json, unsupported camera model). Without ``map_required`` a capture without a map loads with
    ``map_path`` None. A capture has no sparse points.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: dataset folder not found")
    json_path = root / transforms
    frames = read_transforms_json(json_path)
    views = {view.name: downscaled(view, max_image_size) for view in frames}
    if len(views) != len(frames):
        repeated = sorted({view.name for view in frames if sum(other.name == view.name for other in frames) > 1})
        raise FormatError(json_path, f"file_path given more than once: {', '.join(repeated)}")
    database_names, query_names = split_names(list(views), query_every, query_offset)
    return Dataset(
        name=name,
        root=root,
        database=[views[n] for n in database_names],
        queries=[views[n] for n in query_names],
        map_path=find_map(root, map_path, required=map_required),
        metadata={
            "transforms": str(json_path),
            "num_frames": len(views),
            "split": f"every {query_every} offset {query_offset}",
            "max_image_size": int(max_image_size),
        },
    )


def downscaled(view: View, max_image_size: int) -> View:
    """``view`` with images larger than ``max_image_size`` (long side) resized on load, K with them."""
    camera = view.camera
    width, height = fit_long_side(camera.width, camera.height, max_image_size)
    if (width, height) == (camera.width, camera.height):
        return view
    loader = dataclasses.replace(view.loader, output_size=(width, height))
    return dataclasses.replace(view, camera=camera.resized(width, height), loader=loader)


def load_transforms_json_dataset(cfg: Any) -> Dataset:
    """``dataset=transforms_json``: :func:`load_transforms_json_dataset_dir` with the fields of
    ``TransformsJsonDatasetConfig``; relative paths are taken from the directory the command was
    started in."""
    max_image_size = checked_max_image_size(cfg.max_image_size)
    dataset = load_transforms_json_dataset_dir(
        root=required_root(cfg, "dataset=transforms_json needs the capture folder"),
        transforms=str(cfg.transforms),
        map_path=_map_path(cfg.map),
        query_every=int(cfg.query_every),
        query_offset=int(cfg.query_offset),
        max_image_size=max_image_size,
        name=str(cfg.name),
        map_required=bool(getattr(cfg, "map_required", True)),
    )
    log_downscaled_sizes(dataset, max_image_size)
    if getattr(cfg, "map_check", True) and dataset.map_path is not None:
        from .map_check import check_map_alignment

        check_map_alignment(dataset, f"the poses of {dataset.metadata['transforms']}")
    return dataset


__all__ = ["load_transforms_json_dataset", "load_transforms_json_dataset_dir"]
