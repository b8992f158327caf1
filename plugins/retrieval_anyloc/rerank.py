"""Geometric re-ranking of retrieval hits: RootSIFT matches with the query that a two-view
model (the fundamental matrix, USAC MAGSAC) explains.

Global descriptors rank views by what they contain; views of the same place share geometry. On
survey flights the two disagree often enough (repeated fields, roofs and parking lots; strips
flown at other headings) that a view of the same place can sit at rank 5-12. Counting verified
matches over the first few hits puts it back on top.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from lsgsfw.features import gray_uint8, rootsift

MIN_MATCHES = 8  # a fundamental matrix needs at least 8 correspondences


def rootsift_features(image: torch.Tensor, max_keypoints: int) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints ``[N, 2]`` and RootSIFT descriptors ``[N, 128]`` of ``image`` ``[H, W, 3]`` in [0, 1]."""
    return rootsift(gray_uint8(image), max_keypoints, contrast_threshold=0.02)


def verified_matches(query: tuple[np.ndarray, np.ndarray], reference: tuple[np.ndarray, np.ndarray], ratio: float = 0.85,
                     threshold_px: float = 2.0) -> int:
    """Number of ratio-test matches between two feature sets that one fundamental matrix explains."""
    (query_xy, query_desc), (ref_xy, ref_desc) = query, reference
    if len(query_desc) < 2 or len(ref_desc) < 2:
        return 0
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(query_desc, ref_desc, k=2)
    pairs = [(m[0].queryIdx, m[0].trainIdx) for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    if len(pairs) < MIN_MATCHES:
        return 0
    pairs = np.asarray(pairs)
    a, b = query_xy[pairs[:, 0]], ref_xy[pairs[:, 1]]
    cv2.setRNGSeed(0)  # the same counts (and so the same order) whatever ran before in the process
    try:
        _, inliers = cv2.findFundamentalMat(a, b, cv2.USAC_MAGSAC, threshold_px, 0.999, 2000)
    except cv2.error:  # OpenCV's USAC asserts on degenerate sets (e.g. the same image: no motion); a homography holds there
        _, inliers = cv2.findHomography(a, b, cv2.RANSAC, threshold_px)
    return 0 if inliers is None else int(inliers.sum())
