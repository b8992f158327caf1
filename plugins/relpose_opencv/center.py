"""Where the query's centre pixel lies in the reference, from the inlier matches around it."""

from __future__ import annotations

import cv2
import numpy as np


def rotation_homography(rotation: np.ndarray, K_query: np.ndarray, K_ref: np.ndarray) -> np.ndarray:
    """``[3, 3]`` homography query pixels -> reference pixels of a pure rotation ``query_from_ref``."""
    return K_ref @ rotation.T @ np.linalg.inv(K_query)


def apply_homography(H: np.ndarray, pixel: np.ndarray) -> np.ndarray | None:
    """``[2]`` image of ``pixel`` ``[2]`` under ``H``; None when it maps to infinity or behind."""
    p = H @ np.array([pixel[0], pixel[1], 1.0])
    if not np.isfinite(p).all() or abs(p[2]) < 1e-12:
        return None
    return p[:2] / p[2]


def local_affine_transfer(
    pixel: np.ndarray, query_xy: np.ndarray, ref_xy: np.ndarray, num_neighbors: int, threshold_px: float = 3.0
) -> tuple[np.ndarray | None, str, int]:
    """Map ``pixel`` ``[2]`` through an affine fit of the ``num_neighbors`` matches nearest to it.

    Args:
        query_xy, ref_xy: ``[M, 2]`` inlier matches (query pixel, reference pixel).

    Returns:
        (reference pixel ``[2]`` or None, the method used, number of matches used).
    """
    if query_xy.shape[0] == 0:
        return None, "none", 0
    order = np.argsort(np.linalg.norm(query_xy - pixel, axis=1), kind="stable")[: max(num_neighbors, 1)]
    src, dst = query_xy[order], ref_xy[order]
    if src.shape[0] >= 3:
        affine, _ = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=threshold_px)
        if affine is not None and np.isfinite(affine).all():
            return affine[:, :2] @ pixel + affine[:, 2], "affine", int(src.shape[0])
    # Too few (or collinear) neighbours: shift by their median displacement.
    return pixel + np.median(dst - src, axis=0), "translation", int(src.shape[0])
