"""The built-in datasets pass the dataset contract suite, built through the registry by name.

colmap and transforms_json are written from the suite's tiny capture (so the round trip is
checked); synthetic_uav is generated at a miniature size into a temporary cache.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from lsgsfw.config import ColmapDatasetConfig, SyntheticUAVConfig, TransformsJsonDatasetConfig
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.io.colmap import ColmapCamera, ColmapImage, write_model
from lsgsfw.io.images import write_image
from lsgsfw.io.ply import write_ply
from lsgsfw.io.transforms_json import write_transforms_json
from lsgsfw.plugin import get_registry
from lsgsfw.testing.contracts.dataset import DatasetContractSuite, TinyCapture, tiny_capture
from lsgsfw.types import View


def build(schema: type, **fields) -> object:
    """The dataset ``schema`` names, with ``fields`` set, built by the registry as a run builds it."""
    return get_registry().create("dataset", OmegaConf.merge(OmegaConf.structured(schema), fields))


def write_images_and_map(root: Path, capture: TinyCapture, image_dir: str = "images") -> None:
    for name, image in zip(capture.names, capture.images):
        write_image(root / image_dir / name, image)
    write_ply(root / "map.ply", capture.scene)


def write_colmap_capture(root: Path, capture: TinyCapture) -> Path:
    """images/, sparse/0 (binary, one PINHOLE camera) and map.ply."""
    cam = capture.cameras[0]
    cameras = {1: ColmapCamera(1, "PINHOLE", cam.width, cam.height, np.array([cam.fx, cam.fy, cam.cx, cam.cy]))}
    images = {}
    for image_id, (name, pose) in enumerate(zip(capture.names, capture.cam_from_world), start=1):
        qvec, tvec = pose_to_qvec_tvec(pose)
        images[image_id] = ColmapImage(image_id, np.array(qvec), np.array(tvec), 1, name)
    write_model(root / "sparse" / "0", cameras, images, {}, ext=".bin")
    write_images_and_map(root, capture)
    return root


def write_transforms_capture(root: Path, capture: TinyCapture) -> Path:
    """transforms.json (OpenGL camera-to-world, file_path images/<name>), the images and map.ply."""
    views = [View(f"images/{name}", cam, pose) for name, cam, pose in zip(capture.names, capture.cameras, capture.cam_from_world)]
    root.mkdir(parents=True, exist_ok=True)
    write_transforms_json(root / "transforms.json", views)
    write_images_and_map(root, capture)
    return root


class _WrittenCaptureSuite(DatasetContractSuite):
    """The contract on the tiny capture written in a format; subclasses name the writer and the config."""

    write = staticmethod(write_colmap_capture)
    schema = ColmapDatasetConfig

    @pytest.fixture(scope="class")
    @classmethod
    def capture(cls):
        return tiny_capture()

    @pytest.fixture(scope="class")
    @classmethod
    def dataset(cls, capture, tmp_path_factory):
        root = cls.write(tmp_path_factory.mktemp(cls.schema.__name__), capture)
        return build(cls.schema, root=str(root))


class TestColmapDataset(_WrittenCaptureSuite):
    write = staticmethod(write_colmap_capture)
    schema = ColmapDatasetConfig


class TestTransformsJsonDataset(_WrittenCaptureSuite):
    write = staticmethod(write_transforms_capture)
    schema = TransformsJsonDatasetConfig


class TestSyntheticUAVDataset(DatasetContractSuite):
    @pytest.fixture(scope="class")
    @classmethod
    def dataset(cls, tmp_path_factory):
        cache = tmp_path_factory.mktemp("synthetic_cache")
        return build(SyntheticUAVConfig, preset="tiny", cache_dir=str(cache), num_gaussians=3000, num_frames=6,
                     image_width=48, image_height=36)
