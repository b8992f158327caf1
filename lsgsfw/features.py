"""RootSIFT keypoints and their matches, for what compares images (PnP search, retrieval re-ranking,
the fit's triangulated initialisation).

A shared utility, not a stage: plugins may not import each other, so the one definition of the
keypoints they compare lives in the core.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch


def gray_uint8(image: torch.Tensor) -> np.ndarray:
    """``[H, W, 3]`` float image in [0, 1] -> ``[H, W]`` uint8 (non-finite values become 0)."""
    rgb = torch.nan_to_num(image.detach().float().cpu(), nan=0.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)
    return cv2.cvtColor((rgb.numpy() * 255.0 + 0.5).astype(np.uint8), cv2.COLOR_RGB2GRAY)


def rootsift(gray: np.ndarray, max_keypoints: int, contrast_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints ``[N, 2]`` (x, y, pixel centres at +0.5) and RootSIFT descriptors ``[N, 128]`` of ``gray``.

    RootSIFT (L1-normalise, square root) compares histograms by Hellinger distance, which is
    more robust to the exposure and contrast changes between a photo and a render.
    """
    sift = cv2.SIFT_create(nfeatures=max_keypoints, contrastThreshold=contrast_threshold)
    keypoints, descriptors = sift.detectAndCompute(gray, None)
    if not keypoints or descriptors is None:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    xy = np.array([kp.pt for kp in keypoints], dtype=np.float64) + 0.5  # OpenCV centres are at integers
    descriptors = descriptors / np.maximum(descriptors.sum(1, keepdims=True), 1e-12)
    return xy, np.sqrt(descriptors).astype(np.float32)


def match_descriptors(descriptors_a: np.ndarray, descriptors_b: np.ndarray, ratio: float, mutual: bool) -> np.ndarray:
    """``[M, 2]`` index pairs (a, b): b's nearest neighbour of a passes the ratio test (and, with
    ``mutual``, a is also b's nearest neighbour in a)."""
    if len(descriptors_a) < 2 or len(descriptors_b) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    knn = matcher.knnMatch(descriptors_a, descriptors_b, k=2)
    pairs = np.array([(m[0].queryIdx, m[0].trainIdx) for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance], dtype=np.int64)
    if not len(pairs) or not mutual:
        return pairs.reshape(-1, 2)
    backward = matcher.match(descriptors_b, descriptors_a)
    nearest_in_a = np.full(len(descriptors_b), -1, dtype=np.int64)
    for m in backward:
        nearest_in_a[m.queryIdx] = m.trainIdx
    return pairs[nearest_in_a[pairs[:, 1]] == pairs[:, 0]]
