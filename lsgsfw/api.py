"""The Python API: localize single images in a map, with the same config as ``lsgsfw localize``.

::

    from lsgsfw.api import Localizer

    loc = Localizer.from_config(["dataset=colmap", "dataset.root=DIR"])   # map, database, stages: once
    result = loc.localize("DIR/images/IMG_0042.jpg")   # an image of the dataset: camera from its model
    result.cam_from_world                               # [4, 4] float64, world-to-camera (COLMAP)
    loc.localize(image, camera=Camera.from_fxfycxcy(640, 480, fx, fy, cx, cy))   # any other image

:meth:`Localizer.from_config` sets up the process as the command line does (one torch thread by
default, freed memory kept for reuse, the run's seed): without that one tiny query took 200 s
instead of 6 s. A stage that fails for an image raises :class:`~lsgsfw.localizer.StageError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import torch
from omegaconf import DictConfig, open_dict

from .data.dataset import Dataset
from .localizer import Localizer as QueryLocalizer
from .localizer import QueryOutcome, Stages
from .types import Camera, GaussianScene, View


@dataclass
class LocalizationResult:
    """The pose of one image and how it was found.

    Attributes:
        cam_from_world: ``[4, 4]`` float64 pose of the last phase that ran (world-to-camera).
        qvec: its rotation as a quaternion, wxyz (COLMAP's images.txt).
        tvec: its translation.
        phase_poses: phase (1 retrieval, 2 search, 3 refinement) -> ``[4, 4]`` float64 pose.
        confidence: the localizer's confidence in the final pose, or None where it gives none.
        timings: seconds per stage (retrieval, relpose, search, refine) and in total.
        diagnostics: what the stages reported (retrieval candidates, refinement stop reason, ...).
        name: the dataset view's name when the image is one of the dataset, else None.
    """

    cam_from_world: torch.Tensor
    qvec: list[float]
    tvec: list[float]
    phase_poses: dict[int, torch.Tensor]
    confidence: float | None
    timings: dict[str, float]
    diagnostics: dict[str, Any] = field(default_factory=dict)
    name: str | None = None

    @property
    def camera_center(self) -> torch.Tensor:
        """``[3]`` float64 camera centre in world coordinates, ``-R^T t``."""
        from .geometry import camera_center

        return camera_center(self.cam_from_world)


def compose_config(overrides: Sequence[str] = ()) -> DictConfig:
    """The config that ``lsgsfw localize OVERRIDES...`` composes, checked the same way.

    The ``hydra`` node is left out, and with it ``output_dir`` (the API writes no run folder).
    """
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    from .cli import prepare_hydra
    from .config_checks import check_optional_groups

    prepare_hydra()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        cfg = compose("config", overrides=list(overrides), return_hydra_config=True)
        check_optional_groups(cfg.hydra.runtime.choices, GlobalHydra.instance().config_loader().get_group_options)
    with open_dict(cfg):
        del cfg["hydra"]
        cfg.output_dir = ""  # was ${hydra:runtime.output_dir}
    return cfg


class Localizer:
    """Localizes images in the map of one config; the map, database and stages are built once."""

    def __init__(self, cfg: DictConfig, dataset: Dataset, scene: GaussianScene, stages: Stages) -> None:
        from .pipeline import make_localizer

        self.cfg = cfg
        self.dataset = dataset
        self.scene = scene
        self.stages = stages
        self._engine: QueryLocalizer = make_localizer(cfg, stages, scene, dataset.database)
        self._views_by_path = {_resolved(view.loader.path): view for view in self._dataset_views() if _file_of(view)}

    @classmethod
    def from_config(cls, overrides: Sequence[str] = ()) -> "Localizer":
        """Compose the config of ``lsgsfw localize OVERRIDES...``, set up the process as the command
        line does, load the dataset and the map, build the stages and the retrieval database.

        User errors (a missing folder, a bad setting) raise the exceptions of :mod:`lsgsfw.errors`
        and the file readers, with the messages the command line prints.
        """
        from .data.database_check import readable_database
        from .pipeline import build_stages, load_map, open_dataset, start_process

        cfg = compose_config(overrides)
        start_process(cfg)  # threads, allocator, seed: as `lsgsfw localize`, in the same order
        stages = build_stages(cfg)
        dataset = open_dataset(cfg)
        scene = load_map(dataset, cfg)
        dataset.database = readable_database(dataset.database)
        stages.retriever.build(dataset.database, scene=scene, renderer=stages.renderer, cache_dir=Path(cfg.cache_dir) / "retrieval")
        return cls(cfg, dataset, scene, stages)

    def localize(self, image: str | Path | torch.Tensor, camera: Camera | None = None) -> LocalizationResult:
        """Localize one image.

        Args:
            image: a path, or an ``[H, W, 3]`` float tensor in [0, 1]. A path to an image of the
                dataset (or its name, e.g. ``"frame_0003.jpg"``) is loaded as the run loads it
                (undistorted, resized) and gets the camera of its model.
            camera: the pinhole camera of ``image``; required unless the image is one of the dataset.

        Raises:
            ValueError: no camera for an image outside the dataset, or an image that does not
                have the camera's size.
            StageError: a stage failed for this image.
        """
        view = self.dataset_view(image) if isinstance(image, (str, Path)) else None
        if view is not None:
            pixels, camera = view.load_image(), camera or view.camera
        else:
            pixels = _image_tensor(image)
            if camera is None:
                raise ValueError(f"{_describe(image)} is not an image of dataset {self.dataset.name!r}: pass its camera=Camera(...)")
        if tuple(pixels.shape[:2]) != (camera.height, camera.width):
            raise ValueError(f"{_describe(image)} is {pixels.shape[1]}x{pixels.shape[0]} but its camera is {camera.width}x{camera.height}")
        outcome = QueryOutcome()
        self._engine.localize(pixels.to(self.scene.device), camera, outcome)  # on pipeline.device, as the map
        return _result(outcome, None if view is None else view.name)

    def dataset_view(self, image: str | Path) -> View | None:
        """The dataset view (query or database) whose file is ``image``, or whose name it is."""
        by_path = self._views_by_path.get(_resolved(image))
        if by_path is not None:
            return by_path
        return next((view for view in self._dataset_views() if view.name == str(image)), None)

    def _dataset_views(self) -> list[View]:
        return self.dataset.queries + self.dataset.database


def _result(outcome: QueryOutcome, name: str | None) -> LocalizationResult:
    from .geometry import pose_to_qvec_tvec

    final = outcome.poses[max(outcome.poses)].double()
    qvec, tvec = pose_to_qvec_tvec(final)
    confidence = outcome.diagnostics.get("confidence")
    return LocalizationResult(
        cam_from_world=final,
        qvec=qvec,
        tvec=tvec,
        phase_poses={phase: pose.double() for phase, pose in sorted(outcome.poses.items())},
        confidence=None if confidence is None else float(confidence),
        timings=dict(outcome.timings),
        diagnostics=dict(outcome.diagnostics),
        name=name,
    )


def _image_tensor(image: str | Path | torch.Tensor) -> torch.Tensor:
    """``[H, W, 3]`` float32 from a file or a tensor (checked)."""
    if isinstance(image, (str, Path)):
        from .io.images import read_image

        return read_image(image)
    if not isinstance(image, torch.Tensor) or image.ndim != 3 or image.shape[2] != 3 or not image.is_floating_point():
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise ValueError(f"image must be a path or an [H, W, 3] float tensor in [0, 1], got {shape}")
    return image.detach().float().cpu()


def _file_of(view: View) -> bool:
    return view.image is None and getattr(view.loader, "path", None) is not None


def _resolved(path: str | Path) -> Path:
    return Path(path).expanduser().resolve()


def _describe(image: Any) -> str:
    return str(image) if isinstance(image, (str, Path)) else "the image"


__all__ = ["LocalizationResult", "Localizer", "compose_config"]
