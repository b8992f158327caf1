"""SIFT keypoints and ratio-test matches, in lsgsfw pixel coordinates (pixel centres at +0.5)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch


@dataclass
class Features:
    """Keypoints of one image.

    Attributes:
        xy: ``[N, 2]`` float64 (x, y) in the original image's pixels, centres at +0.5.
        descriptors: ``[N, 128]`` float32 SIFT descriptors (``None`` when N == 0).
    """

    xy: np.ndarray
    descriptors: np.ndarray | None

    def __len__(self) -> int:
        return int(self.xy.shape[0])


def to_gray_uint8(image: torch.Tensor) -> np.ndarray:
    """``[H, W, 3]`` float image in [0, 1] -> ``[H, W]`` uint8 grey (non-finite values become 0)."""
    rgb = torch.nan_to_num(image.detach().float().cpu(), nan=0.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)
    rgb8 = (rgb.numpy() * 255.0 + 0.5).astype(np.uint8)
    return cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY)


def detect_sift(gray: np.ndarray, max_keypoints: int, contrast_threshold: float, max_image_size: int) -> Features:
    """SIFT on ``gray`` ``[H, W]`` (downscaled so the long side is at most ``max_image_size``)."""
    height, width = gray.shape
    scale = 1.0
    if max_image_size > 0 and max(height, width) > max_image_size:
        scale = max_image_size / max(height, width)
        small = (max(1, round(width * scale)), max(1, round(height * scale)))
        gray = cv2.resize(gray, small, interpolation=cv2.INTER_AREA)
    sift = cv2.SIFT_create(nfeatures=max_keypoints, contrastThreshold=contrast_threshold)
    keypoints, descriptors = sift.detectAndCompute(gray, None)
    if not keypoints or descriptors is None:
        return Features(np.zeros((0, 2)), None)
    # OpenCV puts pixel centres at integer coordinates; ours are at +0.5. Scaling the continuous
    # coordinate (centres at +0.5) by the per-axis size ratio undoes the resize exactly.
    xy = np.array([kp.pt for kp in keypoints], dtype=np.float64) + 0.5  # [N, 2]
    if scale != 1.0:
        xy *= np.array([width / gray.shape[1], height / gray.shape[0]])
    return Features(xy, descriptors.astype(np.float32))


def ratio_test_matches(ref: Features, query: Features, ratio: float) -> np.ndarray:
    """``[M, 2]`` int index pairs (ref index, query index) that pass Lowe's ratio test.

    Each query keypoint is matched to its nearest reference descriptor; it is kept when that
    distance is below ``ratio`` times the second-nearest one.
    """
    if len(ref) < 2 or len(query) < 1:
        return np.zeros((0, 2), dtype=np.int64)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    knn = matcher.knnMatch(query.descriptors, ref.descriptors, k=2)
    pairs = [(m[0].trainIdx, m[0].queryIdx) for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    return np.asarray(pairs, dtype=np.int64)
