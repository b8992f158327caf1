"""A tiny scene to fit: a ground grid of Gaussians seen by nadir cameras at 32x24, rendered by renderer=torch."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from lsgsfw.data.dataset import Dataset, PointCloud
from lsgsfw.fit.config import FitOptions
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.io.colmap import ColmapCamera, ColmapImage, ColmapPoint3D, write_model
from lsgsfw.io.images import write_image
from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera
from lsgsfw.types import View
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

TRAIN_XY = [(x, y) for x in (-0.4, 0.0, 0.4) for y in (-0.3, 0.3)]
HELD_OUT_XY = [(-0.2, 0.0), (0.2, 0.1)]
HEIGHT = 2.5


def ground_truth():
    return ground_grid_scene(size=12, spacing=0.25, seed=3)


def rendered_views(positions, prefix: str) -> list[View]:
    renderer, scene, camera = TorchRenderer(), ground_truth(), tiny_camera(32, 24)
    views = []
    for i, (x, y) in enumerate(positions):
        pose = nadir_pose(HEIGHT, x, y)
        with torch.no_grad():
            image = renderer.render(scene, camera, pose.float()).rgb.clamp(0, 1)
        views.append(View(f"{prefix}_{i:02d}.png", camera, pose.double(), image=image))
    return views


def jittered_points(seed: int = 0, sigma: float = 0.05) -> PointCloud:
    """The grid's centres moved by ``sigma`` with a grey colour: what a rough SfM would give."""
    g = torch.Generator().manual_seed(seed)
    xyz = ground_truth().means
    return PointCloud(xyz + sigma * torch.randn(xyz.shape, generator=g), torch.full(xyz.shape, 0.5))


def tiny_dataset(root: Path, with_points: bool = True) -> Dataset:
    points = jittered_points() if with_points else None
    return Dataset("tiny_fit", root, rendered_views(TRAIN_XY, "train"), rendered_views(HELD_OUT_XY, "query"), None,
                   points_loader=lambda: points)


def quick_options(**changes) -> FitOptions:
    """FitOptions of a few-dozen-iteration fit: SH degree 1, colours learnt 10x faster than over
    the default's thousands of iterations (Adam moves a value by about its rate per step)."""
    options = FitOptions(iterations=60, sh_degree=1, sh_degree_every=20, checkpoint_every=10, log_every=5)
    options.lr = replace(options.lr, sh_dc=0.025, sh_rest=0.00125)
    options.densify = replace(options.densify, strategy="none", start=10, every=10, max_gaussians=400)
    for key, value in changes.items():
        setattr(options, key, value)
    return options


def write_colmap_capture(root: Path, with_points: bool = True, camera_model: str = "PINHOLE") -> Path:
    """``root`` in the colmap layout (images/, sparse/0) of the tiny scene, every third frame held out; no map."""
    positions = TRAIN_XY + HELD_OUT_XY
    views = rendered_views(positions, "frame")
    cam = views[0].camera
    cameras = {1: ColmapCamera(1, "PINHOLE", cam.width, cam.height, np.array([cam.fx, cam.fy, cam.cx, cam.cy]))}
    images = {}
    for image_id, view in enumerate(views, start=1):
        qvec, tvec = pose_to_qvec_tvec(view.cam_from_world)
        images[image_id] = ColmapImage(image_id, np.array(qvec), np.array(tvec), 1, view.name)
        write_image(root / "images" / view.name, view.image)
    points = {}
    if with_points:
        cloud = jittered_points()
        empty = np.zeros(0, dtype=np.int32)
        points = {k + 1: ColmapPoint3D(k + 1, cloud.xyz[k].double().numpy(), np.array([128, 128, 128], dtype=np.uint8), 0.0, empty, empty)
                  for k in range(len(cloud))}
    write_model(root / "sparse" / "0", cameras, images, points, ext=".txt")
    if camera_model != "PINHOLE":  # a model the readers refuse: rewrite the camera line by hand
        text = (root / "sparse" / "0" / "cameras.txt").read_text().replace(" PINHOLE ", f" {camera_model} ")
        (root / "sparse" / "0" / "cameras.txt").write_text(text)
    return root
