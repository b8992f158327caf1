"""The dataset of a run: database views (with poses), query views, and the map."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import torch

from ..io.ply import read_ply
from ..types import GaussianScene, View


@dataclass
class PointCloud:
    """A sparse point cloud of the scene (e.g. COLMAP ``points3D``), in the frame of the poses.

    Attributes:
        xyz: ``[P, 3]`` float32 world positions.
        rgb: ``[P, 3]`` float32 colours in [0, 1].
    """

    xyz: torch.Tensor
    rgb: torch.Tensor

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


@dataclass
class Dataset:
    """Database and query views of one scene and its 3DGS map.

    Attributes:
        name: dataset name (for logs and reports).
        root: the dataset folder.
        database: reference views, each with ``cam_from_world``.
        queries: query views; ``cam_from_world`` is the ground truth (for evaluation only) or None.
        map_path: the 3DGS PLY, read by :meth:`load_scene`; None when the dataset was loaded
            with ``map_required=False`` and has no map yet (``lsgsfw fit`` makes one).
        metadata: free-form, JSON-serialisable facts about the dataset (model folder, split, ...).
        points_loader: reads the scene's sparse points (:meth:`load_points`); None: the dataset has none.

    On construction every view whose loader reads a file (``loader.path``) is checked: all missing
    image files are reported at once.
    """

    name: str
    root: Path
    database: list[View]
    queries: list[View]
    map_path: Path | None
    metadata: dict[str, Any] = field(default_factory=dict)
    points_loader: Callable[[], PointCloud | None] | None = field(default=None, repr=False, compare=False)
    _scene: GaussianScene | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        self.map_path = Path(self.map_path) if self.map_path is not None else None
        check_image_files(self.database + self.queries, self.root)

    def load_scene(self) -> GaussianScene:
        """The map (activated float32 Gaussians), read on first call and cached."""
        if self._scene is None:
            if self.map_path is None:
                raise FileNotFoundError(missing_map_message(self.root))
            self._scene = read_ply(self.map_path)
        return self._scene

    def replace_scene(self, scene: GaussianScene) -> None:
        """Make ``scene`` the map that :meth:`load_scene` returns from now on (e.g. the file's map
        reordered), so that the file's copy is not kept beside it."""
        self._scene = scene

    def load_points(self) -> PointCloud | None:
        """The scene's sparse points (e.g. COLMAP ``points3D``), or None when it has none."""
        points = self.points_loader() if self.points_loader is not None else None
        return points if points is not None and len(points) > 0 else None

    def view(self, name: str) -> View:
        """The database or query view called ``name``."""
        for view in self.database + self.queries:
            if view.name == name:
                return view
        raise KeyError(f"dataset {self.name!r} has no view named {name!r}")


def explicit_map(value: str) -> Path:
    """The map file a user gave as ``dataset.map`` (absolute); FileNotFoundError naming it when missing."""
    path = Path(str(value)).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"dataset.map={value}: no such map file")
    return path.resolve()


def missing_map_message(root: Path) -> str:
    """The line that says where a dataset's map was looked for."""
    return (
        f"{root}: no map found; looked for {root / 'map.ply'} and {root / 'point_cloud' / 'iteration_*' / 'point_cloud.ply'}"
        " (give one with dataset.map=PATH, or make one with lsgsfw fit)"
    )


def check_image_files(views: list[View], root: Path | None = None) -> None:
    """Raise one FileNotFoundError that lists every view whose image file (``loader.path``) is missing."""
    paths = [getattr(view.loader, "path", None) for view in views if view.image is None]
    require_files([Path(p) for p in paths if p is not None], root)


def require_files(paths: list[Path], root: Path | None = None) -> None:
    """Raise one FileNotFoundError that lists all of ``paths`` that are not files."""
    missing = [str(path) for path in paths if not path.is_file()]
    if missing:
        where = f" in dataset {root}" if root is not None else ""
        listing = "\n  ".join(missing)
        raise FileNotFoundError(f"{len(missing)} image file(s) missing{where}:\n  {listing}")


__all__ = ["Dataset", "PointCloud", "check_image_files", "missing_map_message", "require_files"]
