"""``dataset=colmap``: a folder laid out as the paper's data and as the usual 3DGS tools leave it.

::

    DIR/images/...                 the photos (``dataset.images`` names another folder, e.g. images_2)
    DIR/sparse/0/ or DIR/sparse/   a COLMAP model, .bin or .txt
    DIR/map.ply                    the 3DGS map, or the Inria trainer's
    DIR/point_cloud/iteration_*/point_cloud.ply   (highest iteration number); ``dataset.map`` overrides

Split (the paper's): model image names sorted, every ``query_every``-th (offset ``query_offset``) is
a query whose model pose is kept as ground truth for evaluation; the others are the database.
With ``query_list`` (hloc ``query_list_with_intrinsics.txt``) the listed images are the queries,
with the ground-truth pose when the model has the same name and without a pose otherwise, and
every other model image is in the database.

Images load lazily (:class:`~lsgsfw.io.image_loader.ImageLoader`). When the image files are
smaller or larger than the COLMAP camera (e.g. ``images_2``), the camera is scaled to the files'
size (the first image of each camera decides; the loader checks every image). Distorted cameras
are undistorted at load (image and K, :mod:`lsgsfw.io.undistort`); then images larger than
``max_image_size`` (long side) are downscaled with K scaled the same way.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io.colmap import ColmapCamera, detect_model_format, find_model_dir, pinhole_camera, read_model, read_points3D_binary, read_points3D_text
from ..io.errors import FormatError
from ..io.image_loader import ImageLoader, fit_long_side
from ..io.images import image_size
from ..io.query_list import read_query_list
from ..io.undistort import Undistorter, scale_colmap_camera
from ..types import Camera, View
from .dataset import Dataset, PointCloud, missing_map_message, require_files
from .max_image_size import checked_max_image_size, log_downscaled_sizes
from .split import split_names

_ITERATION = re.compile(r"^iteration_(\d+)$")


def find_map(root: str | Path, map_path: str | Path | None = None, required: bool = True) -> Path | None:
    """The map PLY: ``map_path`` if given (relative: to the cwd, else to ``root``), else
    ``root/map.ply``, else ``root/point_cloud/iteration_<N>/point_cloud.ply`` with the largest N.
    Without any of them: FileNotFoundError, or None when not ``required`` (a given ``map_path``
    must exist either way)."""
    root = Path(root)
    if map_path is not None:
        candidates = [Path(map_path)] if Path(map_path).is_absolute() else [Path(map_path), root / map_path]
        for candidate in candidates:
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"map file (dataset.map) not found: {' or '.join(str(c) for c in candidates)}")
    if (root / "map.ply").is_file():
        return root / "map.ply"
    iterations = []
    for folder in (root / "point_cloud").glob("iteration_*"):
        match = _ITERATION.match(folder.name)
        if match and (folder / "point_cloud.ply").is_file():
            iterations.append((int(match.group(1)), folder / "point_cloud.ply"))
    if iterations:
        return max(iterations)[1]  # highest iteration number, not the lexicographically last
    if not required:
        return None
    raise FileNotFoundError(missing_map_message(root))


@dataclass
class _CameraSetup:
    """How images of one camera become pinhole images: scale to the files, undistort, downscale."""

    file_size: tuple[int, int]  # (width, height) of the image files
    undistorter: Undistorter | None
    output_size: tuple[int, int] | None
    camera: Camera  # the final pinhole camera of the loaded images


def _camera_setup(cam: ColmapCamera, first_image: Path, max_image_size: int) -> _CameraSetup:
    width, height = image_size(first_image)
    if (width, height) != (cam.width, cam.height):
        sx, sy = width / cam.width, height / cam.height
        if abs(sx - sy) > 0.01 * max(sx, sy) + 1.0 / min(cam.width, cam.height):
            raise FormatError(
                first_image,
                f"image is {width}x{height} but camera {cam.camera_id} is {cam.width}x{cam.height} "
                "(not the same aspect ratio, so it is not a resized copy)",
            )
        cam = scale_colmap_camera(cam, width, height)
    if cam.is_distorted:
        undistorter = Undistorter(cam)
        pinhole = undistorter.camera
    else:
        undistorter, pinhole = None, pinhole_camera(cam)
    out_w, out_h = fit_long_side(width, height, max_image_size)
    output_size = None if (out_w, out_h) == (width, height) else (out_w, out_h)
    camera = pinhole if output_size is None else pinhole.resized(out_w, out_h)
    return _CameraSetup((width, height), undistorter, output_size, camera)


def _view(name: str, image_dir: Path, setup: _CameraSetup, cam_from_world, metadata: dict[str, Any]) -> View:
    path = image_dir / name
    return View(
        name=name,
        camera=setup.camera,
        cam_from_world=cam_from_world,
        loader=ImageLoader(path, setup.file_size, setup.undistorter, setup.output_size),
        metadata=metadata,
    )


def load_colmap_dataset_dir(
    root: str | Path,
    map_path: str | Path | None = None,
    query_every: int = 3,
    query_offset: int = 0,
    max_image_size: int = 0,
    query_list: str | Path | None = None,
    name: str = "colmap",
    images: str = "images",
    map_required: bool = True,
) -> Dataset:
    """The :class:`Dataset` of a folder in the colmap layout (see the module docstring).

    Raises FileNotFoundError (missing folder, model, map, or image files — all of them listed at
    once) and FormatError (malformed model, query list or map location). Without ``map_required``
    a folder without a map loads with ``map_path`` None. The model's ``points3D`` are read on
    :meth:`Dataset.load_points`.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: dataset folder not found (dataset.root)")
    image_dir = root / images
    if not image_dir.is_dir():
        raise FileNotFoundError(f"{image_dir}: image folder not found (dataset.images names it)")
    model_dir = find_model_dir(root)
    cameras, model_images, _ = read_model(model_dir, with_points3D=False)
    if not model_images:
        raise FormatError(model_dir, "the COLMAP model has no registered images")
    by_name = {image.name: image for image in model_images.values()}
    listed = read_query_list(Path(query_list)) if query_list is not None else None

    if listed is None:
        database_names, query_names = split_names(list(by_name), query_every, query_offset)
    else:
        query_names = [n for n, _ in listed]
        database_names = sorted(set(by_name) - set(query_names))

    # all missing files at once, before anything reads an image header
    all_names = database_names + query_names
    require_files([image_dir / n for n in all_names], root)

    setups: dict[Any, _CameraSetup] = {}

    def setup_for(key: Any, cam: ColmapCamera, image_name: str) -> _CameraSetup:
        if key not in setups:
            setups[key] = _camera_setup(cam, image_dir / image_name, max_image_size)
        return setups[key]

    database = []
    for image_name in database_names:
        image = by_name[image_name]
        setup = setup_for(image.camera_id, cameras[image.camera_id], image_name)
        database.append(_view(image_name, image_dir, setup, image.cam_from_world(),
                              {"image_id": image.image_id, "camera_id": image.camera_id}))
    queries = []
    if listed is None:
        for image_name in query_names:
            image = by_name[image_name]
            setup = setup_for(image.camera_id, cameras[image.camera_id], image_name)
            queries.append(_view(image_name, image_dir, setup, image.cam_from_world(),
                                 {"image_id": image.image_id, "camera_id": image.camera_id}))
    else:
        for index, (image_name, cam) in enumerate(listed):
            setup = setup_for(("query", index), cam, image_name)
            gt = by_name[image_name].cam_from_world() if image_name in by_name else None
            queries.append(_view(image_name, image_dir, setup, gt, {"query_list_index": index}))

    return Dataset(
        name=name,
        root=root,
        database=database,
        queries=queries,
        map_path=find_map(root, map_path, required=map_required),
        points_loader=ModelPoints(model_dir),
        metadata={
            "model_dir": str(model_dir),
            "model_format": detect_model_format(model_dir),
            "images_dir": str(image_dir),
            "num_model_images": len(model_images),
            "split": "query_list" if listed is not None else f"every {query_every} offset {query_offset}",
            "query_list": str(query_list) if query_list is not None else None,
            "max_image_size": int(max_image_size),
            "undistorted_cameras": sorted(str(k) for k, s in setups.items() if s.undistorter is not None),
        },
    )


def load_colmap_dataset(cfg: Any) -> Dataset:
    """``dataset=colmap``: :func:`load_colmap_dataset_dir` with the fields of ``ColmapDatasetConfig``.

    Relative paths are taken from the directory the command was started in. With
    ``dataset.map_check`` a map that does not line up with the model is warned about
    (:mod:`lsgsfw.data.map_check`).
    """
    max_image_size = checked_max_image_size(cfg.max_image_size)
    dataset = load_colmap_dataset_dir(
        root=required_root(cfg, "dataset=colmap needs the dataset folder"),
        map_path=_map_path(cfg.map),
        query_every=int(cfg.query_every),
        query_offset=int(cfg.query_offset),
        max_image_size=max_image_size,
        query_list=_absolute(cfg.query_list) if cfg.query_list else None,
        name=str(cfg.name),
        images=str(cfg.images),
        map_required=bool(getattr(cfg, "map_required", True)),
    )
    log_downscaled_sizes(dataset, max_image_size)
    if getattr(cfg, "map_check", True) and dataset.map_path is not None:
        from .map_check import check_map_alignment

        check_map_alignment(dataset, f"the COLMAP model {dataset.metadata['model_dir']}")
    return dataset


@dataclass(frozen=True)
class ModelPoints:
    """Reads the ``points3D`` of a COLMAP model folder (``.bin`` or ``.txt``); None when it has none."""

    model_dir: Path

    def __call__(self) -> PointCloud | None:
        ext = detect_model_format(self.model_dir)
        path = self.model_dir / f"points3D{ext}"
        if not path.is_file():
            return None
        points = (read_points3D_binary if ext == ".bin" else read_points3D_text)(path)
        if not points:
            return None
        import numpy as np
        import torch

        xyz = np.stack([p.xyz for p in points.values()]).astype(np.float32)  # [P, 3]
        rgb = np.stack([p.rgb for p in points.values()]).astype(np.float32) / 255.0  # [P, 3]
        return PointCloud(torch.from_numpy(xyz), torch.from_numpy(rgb))


def _map_path(map_value: str | None) -> Path | None:
    """``dataset.map``: relative to the original working directory if it is there, else to the root."""
    if not map_value:
        return None
    absolute = _absolute(map_value)
    return absolute if absolute.is_file() else Path(map_value)


def required_root(cfg: Any, missing: str) -> Path:
    """``cfg.root`` made absolute; ValueError ``"<missing>: add dataset.root=DIR"`` when it is not set."""
    from omegaconf import MissingMandatoryValue

    try:
        root = cfg.root
    except MissingMandatoryValue as e:
        raise ValueError(f"{missing}: add dataset.root=DIR") from e
    return _absolute(root)


def _absolute(path: str) -> Path:
    """``path`` against the original working directory (Hydra may have changed into the run dir)."""
    try:
        from hydra.utils import to_absolute_path

        return Path(to_absolute_path(str(path)))
    except (ImportError, ValueError):
        return Path(path).absolute()


__all__ = ["load_colmap_dataset", "load_colmap_dataset_dir", "find_map"]
