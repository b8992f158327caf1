"""2D-3D correspondences from a rendered depth map, and PnP + RANSAC on them."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from lsgsfw.types import Camera


def depth_step(depth: np.ndarray) -> np.ndarray:
    """``[H, W]``: (max - min) / min of the depth over each pixel's 3x3 neighbourhood (inf where a
    neighbour has no depth): large at occluding edges, where the expected depth blends two surfaces."""
    padded = np.pad(np.where(np.isfinite(depth) & (depth > 0), depth, np.nan), 1, mode="edge")
    height, width = depth.shape
    shifted = np.stack([padded[r:r + height, c:c + width] for r in range(3) for c in range(3)])  # [9, H, W]
    with np.errstate(invalid="ignore", divide="ignore"):
        step = (shifted.max(0) - shifted.min(0)) / shifted.min(0)
    return np.where(np.isnan(step), np.inf, step)


def lift_to_world(pixels: np.ndarray, depth: torch.Tensor, alpha: torch.Tensor, camera: Camera, cam_from_world: torch.Tensor,
                  min_alpha: float, max_depth_step: float = float("inf")) -> tuple[np.ndarray, np.ndarray]:
    """World points ``[M, 3]`` of ``pixels`` ``[N, 2]`` (centres at +0.5) seen with expected ``depth``
    ``[H, W]``, and the boolean ``[N]`` of the pixels that had a reliable depth: alpha >= min_alpha and,
    when ``max_depth_step`` is finite, no occluding edge in the 3x3 neighbourhood (:func:`depth_step`)."""
    height, width = depth.shape
    cols = np.clip(np.floor(pixels[:, 0]).astype(np.int64), 0, width - 1)
    rows = np.clip(np.floor(pixels[:, 1]).astype(np.int64), 0, height - 1)
    depth_np = depth.detach().double().cpu().numpy()
    d = depth_np[rows, cols]
    a = alpha.detach().double().cpu().numpy()[rows, cols]
    valid = (a >= min_alpha) & np.isfinite(d) & (d > 0)
    if np.isfinite(max_depth_step):
        valid &= depth_step(depth_np)[rows, cols] <= max_depth_step
    K = camera.K.double().numpy()
    rays = np.stack([(pixels[valid, 0] - K[0, 2]) / K[0, 0], (pixels[valid, 1] - K[1, 2]) / K[1, 1], np.ones(int(valid.sum()))], 1)
    points_cam = rays * d[valid, None]  # [M, 3]
    pose = cam_from_world.detach().double().cpu().numpy()
    points_world = (points_cam - pose[:3, 3]) @ pose[:3, :3]  # R^T (X - t), row-wise
    return points_world, valid


@dataclass
class PnPSolution:
    cam_from_world: torch.Tensor  # [4, 4] float64
    num_inliers: int
    inliers: np.ndarray  # [M] bool over the correspondences
    points_world: np.ndarray  # [M, 3] the correspondences it was solved from
    pixels: np.ndarray  # [M, 2]


def solve_pnp(points_world: np.ndarray, pixels: np.ndarray, camera: Camera, threshold_px: float, iterations: int,
              confidence: float, seed: int) -> PnPSolution | None:
    """cam_from_world from correspondences ``points_world`` ``[M, 3]`` <-> ``pixels`` ``[M, 2]``.

    RANSAC with the minimal P3P solver, then Levenberg-Marquardt on the inliers. OpenCV's pixel
    centres are at integers, ours at +0.5: the principal point is shifted accordingly.
    """
    if len(points_world) < 6:
        return None
    cv2.setRNGSeed(seed)
    K = camera.K.double().numpy().copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    image_points = (pixels - 0.5).astype(np.float64)
    # Centre the world points: UAV scenes sit far from the origin in metres, and PnP conditions better near it.
    offset = points_world.mean(0)
    object_points = (points_world - offset).astype(np.float64)
    ok, rvec, tvec, inlier_ids = cv2.solvePnPRansac(
        object_points, image_points, K, None, iterationsCount=iterations, reprojectionError=threshold_px,
        confidence=confidence, flags=cv2.SOLVEPNP_P3P,
    )
    if not ok or inlier_ids is None or len(inlier_ids) < 6:
        return None
    inlier_ids = inlier_ids.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(object_points[inlier_ids], image_points[inlier_ids], K, None, rvec, tvec)
    rotation, _ = cv2.Rodrigues(rvec)
    translation = tvec.ravel() - rotation @ offset  # undo the centring: X_cam = R (X - o) + t
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, :3] = torch.from_numpy(rotation)
    pose[:3, 3] = torch.from_numpy(translation)
    if not torch.isfinite(pose).all():
        return None
    projected = (object_points @ rotation.T + tvec.ravel())  # [M, 3]
    in_front = projected[:, 2] > 0
    reprojected = projected[:, :2] / np.where(in_front, projected[:, 2], 1.0)[:, None] * np.diag(K)[:2] + K[:2, 2]
    errors = np.linalg.norm(reprojected - image_points, axis=1)
    inliers = in_front & (errors < threshold_px)
    return PnPSolution(pose, int(inliers.sum()), inliers, points_world, pixels)
