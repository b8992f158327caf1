"""dataset.map_check: a map outside the model's frame is warned about, with the PSNR; an aligned one is not."""

import dataclasses
import logging
import time

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.config import ColmapDatasetConfig
from lsgsfw.data import load_dataset
from lsgsfw.data.map_check import MIN_GAIN_DB, check_views, matched_psnr
from lsgsfw.io.colmap import ColmapCamera, ColmapImage, write_model
from lsgsfw.io.images import write_image
from lsgsfw.io.ply import write_ply
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.plugin import get_registry
from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera

CAMERA = tiny_camera(48, 36)


def write_capture(root, map_offset=(0.0, 0.0, 0.0)):
    """``root`` in the colmap layout: 6 nadir photos rendered from a grid map (exposure changed),
    and that map moved by ``map_offset`` as map.ply."""
    scene = ground_grid_scene(size=24)
    registry = get_registry()
    renderer = registry.create("renderer", registry.default_config("renderer", "torch"))
    K = CAMERA.K
    cameras = {1: ColmapCamera(1, "PINHOLE", CAMERA.width, CAMERA.height, np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], dtype=float))}
    images = {}
    for index, x in enumerate(np.linspace(-1.2, 1.2, 6)):
        pose = nadir_pose(3.0, x=float(x), y=0.3 * index - 0.75)
        with torch.no_grad():
            photo = renderer.render(scene, CAMERA, pose).rgb.clamp(0, 1) * 0.7 + 0.2  # another exposure
        name = f"frame_{index:02d}.png"
        write_image(root / "images" / name, photo)
        qvec, tvec = pose_to_qvec_tvec(pose.double())
        images[index + 1] = ColmapImage(index + 1, np.array(qvec), np.array(tvec), 1, name)
    write_model(root / "sparse" / "0", cameras, images, {}, ext=".txt")
    moved = dataclasses.replace(scene, means=scene.means + torch.tensor(map_offset, dtype=scene.means.dtype))
    write_ply(root / "map.ply", moved)
    return root


def load(root, **fields):
    return load_dataset(OmegaConf.merge(OmegaConf.structured(ColmapDatasetConfig), {"root": str(root), **fields}))


def map_warnings(caplog):
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "does not line up" in r.getMessage()]


def test_aligned_map_passes_quickly(tmp_path, caplog):
    root = write_capture(tmp_path / "aligned")
    with caplog.at_level(logging.INFO, logger="lsgsfw"):
        start = time.perf_counter()
        load(root)
        elapsed = time.perf_counter() - start
    assert map_warnings(caplog) == []
    assert elapsed < 1.0


@pytest.mark.parametrize("offset", [(500.0, 0.0, 0.0), (1.0, 0.5, 0.0), (0.0, 0.0, 2.5)])  # out of view; another part in view; too close
def test_moved_map_is_warned_about_with_its_psnr(tmp_path, caplog, offset):
    root = write_capture(tmp_path / "moved", map_offset=offset)
    with caplog.at_level(logging.INFO, logger="lsgsfw"):
        dataset = load(root)
    messages = map_warnings(caplog)
    assert len(messages) == 1
    assert "median PSNR of" in messages[0] and " dB" in messages[0] and str(root / "map.ply") in messages[0]
    assert "dataset.map_check=false" in messages[0]
    assert len(dataset.database) == 4  # a warning, not a refusal


def test_check_can_be_turned_off(tmp_path, caplog):
    root = write_capture(tmp_path / "moved", map_offset=(500.0, 0.0, 0.0))
    with caplog.at_level(logging.INFO, logger="lsgsfw"):
        load(root, map_check=False)
    assert map_warnings(caplog) == []


def test_matched_psnr_ignores_exposure_and_scores_a_blank_render_as_blank():
    photo = torch.rand(12, 16, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    psnr, blank = matched_psnr(photo * 0.5 + 0.3, photo)  # same content, other exposure
    assert psnr > blank + 60
    psnr, blank = matched_psnr(torch.full_like(photo, 0.4), photo)
    assert psnr == pytest.approx(blank) and blank == pytest.approx(-10 * np.log10(float(photo.var(unbiased=False))))
    unrelated = torch.rand(12, 16, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    psnr, blank = matched_psnr(unrelated, photo)
    assert psnr - blank < MIN_GAIN_DB


def test_check_views_spread_over_the_database():
    assert check_views(list(range(10))) == [0, 4, 9] or check_views(list(range(10))) == [0, 5, 9]
    assert check_views([1, 2]) == [1, 2]
