"""dataset=colmap: layout detection, the paper's split, lazy images, resizing, undistortion, errors."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from colmap_layout import HEIGHT, NAMES, WIDTH, colmap_dir, frame_image, frame_pose, make_colmap_dataset  # noqa: F401 (fixture)
from lsgsfw.config import ColmapDatasetConfig
from lsgsfw.data import Dataset, load_colmap_dataset_dir, load_dataset
from lsgsfw.data.colmap_dataset import find_map
from lsgsfw.data.split import split_names
from lsgsfw.io import images as images_module
from lsgsfw.io.colmap import ColmapCamera
from lsgsfw.io.errors import FormatError
from lsgsfw.io.ply import write_ply
from lsgsfw.io.query_list import write_query_list
from lsgsfw.plugin import UnknownComponentError
from lsgsfw.testing.scenes import random_scene

SORTED = sorted(NAMES)


def test_paper_split(colmap_dir):
    dataset = load_colmap_dataset_dir(colmap_dir)
    assert isinstance(dataset, Dataset)
    assert [v.name for v in dataset.queries] == [SORTED[0], SORTED[3], SORTED[6]]
    assert [v.name for v in dataset.database] == [SORTED[i] for i in (1, 2, 4, 5)]
    for view in dataset.queries + dataset.database:
        index = int(view.name[6:8])
        assert view.cam_from_world.dtype == torch.float64
        torch.testing.assert_close(view.cam_from_world, frame_pose(index))  # GT of queries kept for evaluation
        assert view.source == "real" and view.image is None
    assert dataset.map_path == colmap_dir / "map.ply"
    assert dataset.metadata["model_format"] == ".bin"


def test_query_offset(colmap_dir):
    dataset = load_colmap_dataset_dir(colmap_dir, query_every=3, query_offset=1)
    assert [v.name for v in dataset.queries] == [SORTED[1], SORTED[4]]


def test_split_names():
    assert split_names(["c", "a", "b", "d"], 2, 1) == (["a", "c"], ["b", "d"])
    assert split_names(["b", "a"], 0) == (["a", "b"], [])
    with pytest.raises(ValueError, match="query_every"):
        split_names(["a"], 1)
    with pytest.raises(ValueError, match="query_offset"):
        split_names(["a"], 3, 3)


def test_images_load_lazily(colmap_dir, monkeypatch):
    calls = []
    original = images_module.read_image
    monkeypatch.setattr("lsgsfw.io.image_loader.read_image", lambda p: calls.append(p) or original(p))
    dataset = load_colmap_dataset_dir(colmap_dir)
    assert calls == []
    view = dataset.database[0]
    image = view.load_image()
    assert calls == [colmap_dir / "images" / view.name]
    assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == torch.float32
    torch.testing.assert_close(image, frame_image(int(view.name[6:8])), atol=1 / 255, rtol=0)
    cam = view.camera
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (WIDTH, HEIGHT, 35, 36, 20, 15)


def test_max_image_size_scales_k(colmap_dir):
    dataset = load_colmap_dataset_dir(colmap_dir, max_image_size=20)
    view = dataset.queries[0]
    assert (view.camera.width, view.camera.height) == (20, 15)
    assert (view.camera.fx, view.camera.fy, view.camera.cx, view.camera.cy) == (17.5, 18, 10, 7.5)
    assert view.load_image().shape == (15, 20, 3)


def test_downscaled_image_folder(tmp_path):
    """images_2/ holds half-size copies: the camera follows the files."""
    root = make_colmap_dataset(tmp_path / "s", images_dir="images_2", image_scale=0.5)
    dataset = load_colmap_dataset_dir(root, images="images_2")
    view = dataset.database[0]
    assert (view.camera.width, view.camera.height, view.camera.fx, view.camera.cx) == (20, 15, 17.5, 10)
    assert view.load_image().shape == (15, 20, 3)


def test_distorted_camera_is_undistorted(tmp_path):
    root = make_colmap_dataset(tmp_path / "s", model="OPENCV")
    dataset = load_colmap_dataset_dir(root)
    view = dataset.database[0]
    assert view.camera.fx != 35.0  # the new pinhole K of the undistorted images
    assert dataset.metadata["undistorted_cameras"] == ["1"]
    image = view.load_image()
    assert image.shape == (HEIGHT, WIDTH, 3)
    # the centre pixel barely moves, the image is not the raw file
    raw = frame_image(int(view.name[6:8]))
    assert not torch.allclose(image, raw, atol=2 / 255)


@pytest.mark.parametrize("layout, ext", [("sparse", ".txt"), ("sparse/0", ".txt"), ("sparse", ".bin")])
def test_model_layouts(tmp_path, layout, ext):
    root = make_colmap_dataset(tmp_path / "s", ext=ext, layout=layout, model="SIMPLE_PINHOLE")
    dataset = load_colmap_dataset_dir(root)
    assert len(dataset.queries) == 3 and dataset.metadata["model_format"] == ext
    assert dataset.database[0].camera.fy == 35.0


def test_all_missing_images_reported_at_once(colmap_dir):
    (colmap_dir / "images" / SORTED[1]).unlink()
    (colmap_dir / "images" / SORTED[6]).unlink()
    with pytest.raises(FileNotFoundError) as info:
        load_colmap_dataset_dir(colmap_dir)
    message = str(info.value)
    assert "2 image file(s) missing" in message and SORTED[1] in message and SORTED[6] in message


def test_image_missing_at_load_time(colmap_dir):
    dataset = load_colmap_dataset_dir(colmap_dir)
    path = colmap_dir / "images" / dataset.queries[1].name
    path.unlink()
    with pytest.raises(FileNotFoundError, match=str(path)):
        dataset.queries[1].load_image()
    path.write_bytes(b"garbage")
    with pytest.raises(FormatError, match="unreadable image"):
        dataset.queries[1].load_image()


def test_image_of_wrong_size(colmap_dir):
    dataset = load_colmap_dataset_dir(colmap_dir)
    name = dataset.database[2].name
    from lsgsfw.io.images import write_image

    write_image(colmap_dir / "images" / name, torch.zeros(10, 10, 3))
    with pytest.raises(FormatError, match=f"{name}: image is 10x10 but its camera is 40x30"):
        dataset.database[2].load_image()


def test_map_locations(tmp_path):
    root = make_colmap_dataset(tmp_path / "s", write_map=False)
    with pytest.raises(FileNotFoundError, match="map.ply"):
        load_colmap_dataset_dir(root)
    for iteration in (900, 7000, 30000):  # "iteration_900" sorts last as text
        write_ply(root / "point_cloud" / f"iteration_{iteration}" / "point_cloud.ply", random_scene(num=iteration // 100))
    (root / "point_cloud" / "iteration_best").mkdir()
    dataset = load_colmap_dataset_dir(root)
    assert dataset.map_path == root / "point_cloud" / "iteration_30000" / "point_cloud.ply"
    assert len(dataset.load_scene()) == 300
    assert dataset.load_scene() is dataset.load_scene()  # read once
    write_ply(root / "map.ply", random_scene(num=5))
    assert find_map(root) == root / "map.ply"
    assert find_map(root, "point_cloud/iteration_900/point_cloud.ply") == root / "point_cloud/iteration_900/point_cloud.ply"
    with pytest.raises(FileNotFoundError, match="dataset.map"):
        find_map(root, tmp_path / "nope.ply")


def test_query_list(colmap_dir):
    extra = colmap_dir / "images" / "extra_query.png"
    from lsgsfw.io.images import write_image

    write_image(extra, torch.zeros(24, 32, 3))
    write_query_list(colmap_dir / "queries.txt", [
        ("extra_query.png", ColmapCamera(1, "SIMPLE_RADIAL", 32, 24, np.array([30.0, 16, 12, -0.1]))),
        (SORTED[2], ColmapCamera(2, "PINHOLE", WIDTH, HEIGHT, np.array([35.0, 36, 20, 15]))),
    ])
    dataset = load_colmap_dataset_dir(colmap_dir, query_list=colmap_dir / "queries.txt")
    assert [v.name for v in dataset.queries] == ["extra_query.png", SORTED[2]]
    assert dataset.queries[0].cam_from_world is None  # no pose: localize only, no evaluation
    torch.testing.assert_close(dataset.queries[1].cam_from_world, frame_pose(int(SORTED[2][6:8])))
    assert SORTED[2] not in [v.name for v in dataset.database] and len(dataset.database) == 6
    assert dataset.queries[0].load_image().shape == (24, 32, 3)  # SIMPLE_RADIAL undistorted at load
    assert dataset.queries[0].camera.width == 32


def test_load_dataset_from_config(colmap_dir):
    cfg = OmegaConf.merge(OmegaConf.structured(ColmapDatasetConfig), {"root": str(colmap_dir), "max_image_size": 20})
    dataset = load_dataset(cfg)
    assert dataset.name == "colmap" and dataset.queries[0].camera.width == 20


def test_photos_above_1024_pixels_load_downscaled_by_default(tmp_path, caplog):
    root = make_colmap_dataset(tmp_path / "big", image_scale=30, write_map=False)  # 1200x900 photos
    cfg = OmegaConf.merge(OmegaConf.structured(ColmapDatasetConfig), {"root": str(root), "map_required": False})
    with caplog.at_level(logging.INFO, logger="lsgsfw"):
        view = load_dataset(cfg).queries[0]
    assert (view.camera.width, view.camera.height) == (1024, 768)
    assert view.camera.fx == pytest.approx(35.0 * 1024 / 40)  # K at the loaded size
    assert view.load_image().shape == (768, 1024, 3)
    assert "1200x900 -> 1024x768" in caplog.text and "dataset.max_image_size=0" in caplog.text
    assert load_dataset(OmegaConf.merge(cfg, {"max_image_size": 0})).queries[0].camera.width == 1200
    with pytest.raises(ValueError, match=r"dataset.max_image_size must be >= 0.*got -1"):
        load_dataset(OmegaConf.merge(cfg, {"max_image_size": -1}))


def test_load_dataset_relative_paths(colmap_dir, monkeypatch):
    monkeypatch.chdir(colmap_dir.parent)
    cfg = OmegaConf.merge(OmegaConf.structured(ColmapDatasetConfig), {"root": colmap_dir.name, "map": "map.ply"})
    assert load_dataset(cfg).map_path.resolve() == (colmap_dir / "map.ply").resolve()


def test_load_dataset_errors():
    with pytest.raises(ValueError, match="dataset.root=DIR"):
        load_dataset(OmegaConf.structured(ColmapDatasetConfig))
    with pytest.raises(UnknownComponentError, match="no dataset named 'kitti'.*available datasets: colmap, synthetic_uav, transforms_json"):
        load_dataset(OmegaConf.create({"name": "kitti"}))
    with pytest.raises(FileNotFoundError, match="dataset folder not found"):
        load_colmap_dataset_dir(os.path.join("no", "such", "dir"))
