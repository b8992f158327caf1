"""What a run writes for other tools: the localized queries as a COLMAP model and as hloc results.

* ``estimated_model/`` (``cameras.txt``, ``images.txt``, ``points3D.txt``): a text COLMAP model that
  COLMAP and pycolmap open. A query of the input model keeps its **image id and camera id**, and its
  camera is the input model's (a pose does not change when an image is undistorted or resized); a
  query from a query list gets a new image id and a PINHOLE camera (the camera it was localized
  with, at its image file's resolution) with new ids above the input model's. No 2D or 3D points.
* ``hloc_results.txt``: ``name qw qx qy qz tx ty tz`` per line, the format hloc's localization
  writes and its evaluation reads.

Both hold the final phase of every query that has a pose, sorted by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..types import Camera, View
from .atomic import write_text_atomic
from .colmap import ColmapCamera, ColmapImage, write_model

ESTIMATED_MODEL_DIR = "estimated_model"
HLOC_RESULTS_FILE = "hloc_results.txt"


@dataclass(frozen=True)
class EstimatedPose:
    """The final pose of one query, with the ids it gets in the estimated model."""

    name: str
    qvec: list[float]  # wxyz of cam_from_world
    tvec: list[float]
    image_id: int
    camera_id: int


def final_poses(records: Iterable[dict[str, Any]]) -> dict[str, tuple[list[float], list[float]]]:
    """name -> (qvec, tvec) of the last phase of every record that has a pose."""
    poses = {}
    for record in records:
        if record.get("phases"):
            final = record["phases"][max(record["phases"], key=int)]
            poses[record["name"]] = (list(final["qvec"]), list(final["tvec"]))
    return poses


@dataclass(frozen=True)
class InputModel:
    """What the estimated model keeps of the input COLMAP model: its cameras and its image ids."""

    cameras: dict[int, ColmapCamera]
    image_ids: frozenset[int]

    @classmethod
    def read(cls, model_dir: str | Path | None) -> "InputModel":
        """The model in ``model_dir`` (``.bin`` or ``.txt``); an empty one for None (no input model)."""
        if model_dir is None:
            return cls({}, frozenset())
        from .colmap import read_model

        cameras, images, _ = read_model(model_dir, with_points3D=False)
        return cls(cameras, frozenset(images))


def assign_ids(
    records: Iterable[dict[str, Any]], queries: list[View], model: InputModel
) -> tuple[list[EstimatedPose], dict[int, ColmapCamera]]:
    """The estimated poses with their model ids, and the cameras they use.

    A query whose metadata has an ``image_id`` and a ``camera_id`` of the input ``model`` keeps
    both and the input camera; any other one gets ids above the model's and a PINHOLE camera of
    its :class:`Camera`.
    """
    by_name = {view.name: view for view in queries}
    input_cameras = model.cameras
    next_image_id = max(model.image_ids | {int(v.metadata.get("image_id", 0)) for v in queries}, default=0) + 1
    cameras: dict[int, ColmapCamera] = {}
    next_camera_id = max(input_cameras, default=0) + 1
    estimated = []
    for name, (qvec, tvec) in sorted(final_poses(records).items()):
        view = by_name.get(name)
        metadata = view.metadata if view is not None else {}
        camera_id = metadata.get("camera_id")
        if "image_id" in metadata and camera_id in input_cameras:
            image_id = int(metadata["image_id"])
            cameras[camera_id] = input_cameras[camera_id]
        else:
            image_id, next_image_id = next_image_id, next_image_id + 1
            camera_id, next_camera_id = next_camera_id, next_camera_id + 1
            if view is None:
                raise ValueError(f"query {name!r} of the results is not a view of the dataset: its camera is unknown")
            cameras[camera_id] = pinhole_colmap_camera(camera_id, file_camera(view))
        estimated.append(EstimatedPose(name, qvec, tvec, image_id, int(camera_id)))
    return estimated, cameras


def pinhole_colmap_camera(camera_id: int, camera: Camera) -> ColmapCamera:
    """A COLMAP PINHOLE camera (fx fy cx cy) of a pinhole :class:`Camera`."""
    params = np.array([camera.fx, camera.fy, camera.cx, camera.cy], dtype=np.float64)
    return ColmapCamera(camera_id, "PINHOLE", camera.width, camera.height, params)


def file_camera(view: View) -> Camera:
    """The pinhole camera of ``view`` at its image file's resolution: a query loaded downscaled
    (``dataset.max_image_size``) is written with the camera of the photo the user has, not of the
    smaller copy it was localized at."""
    file_size = getattr(view.loader, "expected_size", None)
    if getattr(view.loader, "output_size", None) is None or file_size is None:
        return view.camera
    return view.camera.resized(int(file_size[0]), int(file_size[1]))


def write_estimated_model(
    out_dir: str | Path, records: Iterable[dict[str, Any]], queries: list[View], model: InputModel
) -> list[EstimatedPose]:
    """Write ``out_dir/estimated_model/`` and ``out_dir/hloc_results.txt``; returns the poses written."""
    out_dir = Path(out_dir)
    estimated, cameras = assign_ids(records, queries, model)
    images = {e.image_id: ColmapImage(e.image_id, np.array(e.qvec), np.array(e.tvec), e.camera_id, e.name) for e in estimated}
    write_model(out_dir / ESTIMATED_MODEL_DIR, cameras, images, {}, ext=".txt")
    lines = [f"{e.name} " + " ".join(f"{v:.17g}" for v in [*e.qvec, *e.tvec]) for e in estimated]
    write_text_atomic(out_dir / HLOC_RESULTS_FILE, "".join(line + "\n" for line in lines))
    return estimated


__all__ = [
    "ESTIMATED_MODEL_DIR", "EstimatedPose", "HLOC_RESULTS_FILE", "InputModel", "assign_ids", "file_camera", "final_poses", "pinhole_colmap_camera",
    "write_estimated_model",
]
