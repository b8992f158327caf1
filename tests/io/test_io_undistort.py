"""Undistortion: a straight line, curved by distortion, is straight again; pixels map like OpenCV's model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from lsgsfw.io.colmap import ColmapCamera
from lsgsfw.io.undistort import Undistorter, scale_colmap_camera

WIDTH, HEIGHT = 200, 150
CAMERAS = {
    "OPENCV": ColmapCamera(1, "OPENCV", WIDTH, HEIGHT, np.array([150.0, 155.0, 101.0, 74.0, -0.3, 0.08, 0.002, -0.001])),
    "RADIAL": ColmapCamera(2, "RADIAL", WIDTH, HEIGHT, np.array([150.0, 100.0, 75.0, -0.3, 0.08])),
    "SIMPLE_RADIAL": ColmapCamera(3, "SIMPLE_RADIAL", WIDTH, HEIGHT, np.array([150.0, 100.0, 75.0, 0.25])),
}
LINE_Y = 0.25  # the world line y/z = 0.25 (normalised image coordinates)


def _distorted_line_image(cam: ColmapCamera) -> np.ndarray:
    """[H, W, 3] image of the dark line y_n = LINE_Y seen through the distorted camera."""
    p = cam.params
    if cam.model == "OPENCV":
        K = np.array([[p[0], 0, p[2] - 0.5], [0, p[1], p[3] - 0.5], [0, 0, 1]])
        dist = p[4:8]
    else:
        K = np.array([[p[0], 0, p[1] - 0.5], [0, p[0], p[2] - 0.5], [0, 0, 1]])
        dist = np.array([p[3], p[4] if cam.model == "RADIAL" else 0.0, 0, 0])
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    pixels = np.stack([u, v], -1).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(pixels, K, dist, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
    y_n = normalised.reshape(cam.height, cam.width, 2)[..., 1]
    sigma = 1.2 / cam.params[0]  # about 1.2 px wide
    intensity = 1.0 - np.exp(-(((y_n - LINE_Y) / sigma) ** 2))
    return np.repeat(intensity[..., None], 3, -1).astype(np.float32)


def _line_rows(image: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Sub-pixel row (pixel-centre convention, +0.5) of the dark line in each column."""
    darkness = 1.0 - image[..., 0]
    rows = np.arange(image.shape[0]) + 0.5
    weights = darkness[:, columns] ** 4
    return (weights * rows[:, None]).sum(0) / weights.sum(0)


def _straightness(image: np.ndarray) -> float:
    columns = np.arange(int(0.1 * image.shape[1]), int(0.9 * image.shape[1]))
    rows = _line_rows(image, columns)
    fit = np.polyfit(columns + 0.5, rows, 1)
    return float(np.abs(np.polyval(fit, columns + 0.5) - rows).max())


@pytest.mark.parametrize("model", ["OPENCV", "RADIAL", "SIMPLE_RADIAL"])
def test_straight_line_stays_straight(model):
    cam = CAMERAS[model]
    distorted = _distorted_line_image(cam)
    assert _straightness(distorted) > 1.0  # the distortion bends the line noticeably
    undistorter = Undistorter(cam)
    out = undistorter.undistort_image(torch.from_numpy(distorted))
    assert out.shape == (HEIGHT, WIDTH, 3) and out.dtype == torch.float32
    assert _straightness(out.numpy()) < 0.3
    # and the line is where the new pinhole K projects it
    K = undistorter.camera.K.numpy()
    columns = np.arange(60, 140)
    expected = K[1, 1] * LINE_Y + K[1, 2]
    np.testing.assert_allclose(_line_rows(out.numpy(), columns), expected, atol=0.3)


@pytest.mark.parametrize("model", ["OPENCV", "RADIAL", "SIMPLE_RADIAL"])
def test_undistort_points_matches_opencv_model(model):
    """Project 3D points with OpenCV's distortion model, undistort the pixels, compare with new K."""
    cam = CAMERAS[model]
    undistorter = Undistorter(cam)
    rng = np.random.default_rng(0)
    normalised = np.concatenate([rng.uniform(-0.4, 0.4, size=(50, 2)), np.ones((50, 1))], 1)  # [50, 3]
    K_ours = undistorter._K_cv + np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])
    distorted, _ = cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), undistorter._K_cv, undistorter._dist)
    undistorted = undistorter.undistort_points(distorted.reshape(-1, 2) + 0.5)
    expected = (undistorter.camera.K.numpy() @ normalised.T).T[:, :2]
    np.testing.assert_allclose(undistorted, expected, atol=1e-3)
    # K_ours keeps the +0.5 convention of COLMAP: the principal point is cx, cy of the params
    assert K_ours[0, 2] == pytest.approx(cam.params[2] if model == "OPENCV" else cam.params[1])


def test_alpha_zero_has_no_black_border():
    cam = CAMERAS["OPENCV"]
    out = Undistorter(cam).undistort_image(np.ones((HEIGHT, WIDTH, 3), np.float32))
    assert float(out.min()) > 0.99
    kept = Undistorter(cam, keep_K=True)
    torch.testing.assert_close(kept.camera.K, torch.tensor([[150.0, 0, 101], [0, 155, 74], [0, 0, 1]], dtype=torch.float64))
    # pincushion distortion with K kept: the border of the undistorted image has no source pixels
    pincushion = Undistorter(CAMERAS["SIMPLE_RADIAL"], keep_K=True)
    assert float(pincushion.undistort_image(np.ones((HEIGHT, WIDTH, 3), np.float32)).min()) == 0.0
    assert float(Undistorter(CAMERAS["SIMPLE_RADIAL"]).undistort_image(np.ones((HEIGHT, WIDTH, 3), np.float32)).min()) > 0.99


def test_wrong_image_size():
    with pytest.raises(ValueError, match="does not match camera 1"):
        Undistorter(CAMERAS["OPENCV"]).undistort_image(np.zeros((10, 10, 3), np.float32))


def test_scale_camera():
    half = scale_colmap_camera(CAMERAS["OPENCV"], WIDTH // 2, HEIGHT // 2)
    np.testing.assert_allclose(half.params, [75.0, 77.5, 50.5, 37.0, -0.3, 0.08, 0.002, -0.001])
    half = scale_colmap_camera(CAMERAS["RADIAL"], WIDTH // 2, HEIGHT // 2)
    np.testing.assert_allclose(half.params, [75.0, 50.0, 37.5, -0.3, 0.08])
    with pytest.raises(ValueError, match="anisotropically"):
        scale_colmap_camera(CAMERAS["RADIAL"], WIDTH, HEIGHT // 2)
