"""Undistortion of distorted COLMAP cameras (SIMPLE_RADIAL, RADIAL, OPENCV) with OpenCV.

Choice of the new intrinsics: by default ``cv2.getOptimalNewCameraMatrix`` with ``alpha=0``, at the
same image size, i.e. the undistorted image is cropped to the region where every pixel has a
source pixel. The photometric search and refinement compare *every* query pixel with a render,
so black borders without image content would bias the loss. This is what COLMAP's
``image_undistorter`` does with its default ``blank_pixels=0``. For barrel distortion the new focal
length is a little shorter (the valid region is larger than the frame), for pincushion longer.
``keep_K=True`` keeps the original K instead (with pincushion distortion the output then has
black pixels at the border; with barrel distortion some source pixels fall outside the frame).

OpenCV puts pixel centres at integer coordinates, COLMAP and lsgsfw at +0.5: K is shifted by
0.5 px on the way into OpenCV and back.
"""

from __future__ import annotations

import numpy as np
import torch

from ..types import Camera
from .colmap import ColmapCamera, check_camera_model, distortion_coefficients, intrinsics_matrix

_HALF_PIXEL = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])  # K_ours = _HALF_PIXEL @ K_opencv


def scale_colmap_camera(cam: ColmapCamera, width: int, height: int) -> ColmapCamera:
    """The same camera for images resized to ``width x height`` (focal lengths and principal point scaled)."""
    check_camera_model(cam)
    sx, sy = width / cam.width, height / cam.height
    p = cam.params.copy()
    if cam.model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        if not np.isclose(sx, sy, rtol=1e-2):
            raise ValueError(
                f"camera {cam.camera_id} ({cam.model}, one focal length) cannot be resized anisotropically "
                f"from {cam.width}x{cam.height} to {width}x{height}"
            )
        p[0] *= (sx + sy) / 2
        p[1] *= sx
        p[2] *= sy
    else:  # PINHOLE, OPENCV: fx fy cx cy ...
        p[0] *= sx
        p[1] *= sy
        p[2] *= sx
        p[3] *= sy
    return ColmapCamera(cam.camera_id, cam.model, int(width), int(height), p, source=cam.source)


class Undistorter:
    """Maps images (and pixels) of a distorted camera to a pinhole camera.

    Attributes:
        source: the distorted COLMAP camera.
        camera: the pinhole :class:`Camera` of the undistorted images (same size as the source).
    """

    def __init__(self, cam: ColmapCamera, keep_K: bool = False) -> None:
        check_camera_model(cam)
        self.source = cam
        self.keep_K = keep_K
        size = (int(cam.width), int(cam.height))
        self._K_cv = np.linalg.inv(_HALF_PIXEL) @ intrinsics_matrix(cam)  # [3, 3]
        self._dist = distortion_coefficients(cam)  # [4] k1 k2 p1 p2
        if keep_K:
            new_K_cv = self._K_cv.copy()
        else:
            import cv2

            new_K_cv, _ = cv2.getOptimalNewCameraMatrix(self._K_cv, self._dist, size, 0.0, size)
        self._new_K_cv = np.asarray(new_K_cv, dtype=np.float64)
        self.camera = Camera(size[0], size[1], torch.from_numpy(_HALF_PIXEL @ self._new_K_cv))
        self._maps: tuple[np.ndarray, np.ndarray] | None = None  # built on first use

    def _remap_tables(self) -> tuple[np.ndarray, np.ndarray]:
        if self._maps is None:
            import cv2

            size = (self.camera.width, self.camera.height)
            self._maps = cv2.initUndistortRectifyMap(self._K_cv, self._dist, None, self._new_K_cv, size, cv2.CV_32FC1)
        return self._maps

    def undistort_image(self, image: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Undistort ``[H, W, C]`` (float, any range) to a float32 tensor of the same shape."""
        import cv2

        array = image.detach().cpu().numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
        if array.shape[:2] != (self.source.height, self.source.width):
            raise ValueError(
                f"image of size {array.shape[1]}x{array.shape[0]} does not match camera {self.source.camera_id} "
                f"({self.source.width}x{self.source.height})"
            )
        map_x, map_y = self._remap_tables()
        # alpha=0 maps every output pixel inside the source up to rounding: replicate the border for that.
        border = cv2.BORDER_CONSTANT if self.keep_K else cv2.BORDER_REPLICATE
        out = cv2.remap(np.ascontiguousarray(array, dtype=np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=border)
        if out.ndim == 2 and array.ndim == 3:
            out = out[..., None]
        return torch.from_numpy(out)

    def undistort_points(self, points: torch.Tensor | np.ndarray) -> np.ndarray:
        """Pixels ``[N, 2]`` (x, y) of the distorted image -> the same points in the undistorted image."""
        import cv2

        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2) - 0.5
        out = cv2.undistortPoints(pts, self._K_cv, self._dist, P=self._new_K_cv)
        return out.reshape(-1, 2) + 0.5


__all__ = ["Undistorter", "scale_colmap_camera"]
