"""A tiny dataset folder in the colmap layout, built per test (helpers and the ``colmap_dir`` fixture)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lsgsfw.geometry import look_at, pose_to_qvec_tvec
from lsgsfw.io.colmap import ColmapCamera, ColmapImage, write_model
from lsgsfw.io.images import write_image
from lsgsfw.io.ply import write_ply
from lsgsfw.testing.scenes import random_scene

WIDTH, HEIGHT = 40, 30
NAMES = [f"frame_{i:02d}.png" for i in (5, 0, 3, 1, 6, 2, 4)]  # not in sorted order on purpose


def frame_pose(index: int) -> torch.Tensor:
    return look_at(torch.tensor([float(index), -3.0, 2.0]), torch.tensor([float(index), 0.0, 0.0]))


def frame_image(index: int, width: int = WIDTH, height: int = HEIGHT) -> torch.Tensor:
    y, x = torch.meshgrid(torch.linspace(0, 1, height), torch.linspace(0, 1, width), indexing="ij")
    return torch.stack([x, y, torch.full_like(x, index / 10)], -1)


def make_colmap_dataset(
    root: Path,
    model: str = "PINHOLE",
    ext: str = ".bin",
    layout: str = "sparse/0",
    images_dir: str = "images",
    image_scale: float = 1.0,
    write_map: bool = True,
) -> Path:
    """``root`` with images/, a COLMAP model and map.ply; image i is frame_0i.png at pose frame_pose(i)."""
    params = {
        "PINHOLE": [35.0, 36.0, 20.0, 15.0],
        "SIMPLE_PINHOLE": [35.0, 20.0, 15.0],
        "OPENCV": [35.0, 36.0, 20.0, 15.0, -0.2, 0.03, 0.001, 0.0],
    }[model]
    cameras = {1: ColmapCamera(1, model, WIDTH, HEIGHT, np.array(params))}
    images = {}
    w, h = round(WIDTH * image_scale), round(HEIGHT * image_scale)
    for image_id, name in enumerate(NAMES, start=1):
        index = int(name[6:8])
        qvec, tvec = pose_to_qvec_tvec(frame_pose(index))
        images[image_id] = ColmapImage(image_id, np.array(qvec), np.array(tvec), 1, name)
        write_image(root / images_dir / name, frame_image(index, w, h))
    write_model(root / layout, cameras, images, {}, ext=ext)
    if write_map:
        write_ply(root / "map.ply", random_scene(num=20))
    return root


@pytest.fixture
def colmap_dir(tmp_path) -> Path:
    return make_colmap_dataset(tmp_path / "scene")
