"""``lsgsfw render``: PNG + depth/alpha .npy from a PLY map at a COLMAP or command-line pose."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lsgsfw.commands.render import main
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.io.colmap import ColmapCamera, ColmapImage, write_model
from lsgsfw.io.images import read_image
from lsgsfw.io.ply import read_ply, write_ply
from lsgsfw.testing import ground_grid_scene, nadir_pose, tiny_camera
from lsgsfw_plugins.renderer_torch import TorchRenderer


@pytest.fixture
def map_path(tmp_path):
    path = tmp_path / "map.ply"
    write_ply(path, ground_grid_scene(size=16, spacing=0.3))
    return path


def expected_render(map_path, camera, pose):
    with torch.no_grad():
        return TorchRenderer().render(read_ply(map_path), camera, pose)


def test_render_at_command_line_pose(tmp_path, map_path):
    camera = tiny_camera(40, 30)
    pose = nadir_pose(3.0, x=0.2)
    qvec, tvec = pose_to_qvec_tvec(pose)
    out = tmp_path / "out" / "view.png"
    argv = [str(map_path), "--out", str(out), "--pose", *map(str, qvec + tvec),
            "--intrinsics", str(camera.fx), str(camera.fy), str(camera.cx), str(camera.cy), "--size", "40", "30"]
    assert main(argv) == 0
    ref = expected_render(map_path, camera, pose)
    image = read_image(out)
    assert image.shape == (30, 40, 3)
    assert (image - ref.rgb).abs().max() <= 0.5 / 255 + 1e-6  # 8-bit quantisation
    depth = np.load(tmp_path / "out" / "view.depth.npy")
    alpha = np.load(tmp_path / "out" / "view.alpha.npy")
    assert depth.shape == (30, 40) and alpha.shape == (30, 40)
    assert np.allclose(depth, ref.depth.numpy(), atol=1e-5) and np.allclose(alpha, ref.alpha.numpy(), atol=1e-6)


def test_render_at_colmap_image(tmp_path, map_path):
    camera = tiny_camera(32, 24)
    pose = nadir_pose(2.5, y=-0.3)
    qvec, tvec = pose_to_qvec_tvec(pose)
    cameras = {1: ColmapCamera(1, "PINHOLE", 32, 24, np.array([camera.fx, camera.fy, camera.cx, camera.cy]))}
    images = {7: ColmapImage(7, np.array(qvec), np.array(tvec), 1, "frame_007.jpg", np.zeros((0, 2)), np.zeros(0, dtype=np.int64))}
    model = tmp_path / "sparse"
    model.mkdir()
    write_model(model, cameras, images, {}, ext=".txt")
    out = tmp_path / "render.png"
    assert main([str(map_path), "--colmap", str(model), "--image", "frame_007.jpg", "--out", str(out)]) == 0
    ref = expected_render(map_path, camera, pose)
    assert (read_image(out) - ref.rgb).abs().max() <= 0.5 / 255 + 1e-6
    assert np.allclose(np.load(tmp_path / "render.depth.npy"), ref.depth.numpy(), atol=1e-5)

    with pytest.raises(SystemExit, match="no image named 'missing.jpg'"):
        main([str(map_path), "--colmap", str(model), "--image", "missing.jpg", "--out", str(out)])


def test_bad_arguments_fail_clearly(tmp_path, map_path):
    with pytest.raises(SystemExit, match="either --colmap"):
        main([str(map_path), "--out", str(tmp_path / "x.png")])
    with pytest.raises(SystemExit, match="--pose needs --intrinsics"):
        main([str(map_path), "--out", str(tmp_path / "x.png"), "--pose", "1", "0", "0", "0", "0", "0", "0", "--size", "4", "4"])
