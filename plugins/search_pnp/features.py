"""Mutual ratio-test matches of RootSIFT descriptors (keypoints: :mod:`lsgsfw.features`)."""

from __future__ import annotations

import cv2
import numpy as np


def match(descriptors_a: np.ndarray, descriptors_b: np.ndarray, ratio: float, mutual: bool) -> np.ndarray:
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
