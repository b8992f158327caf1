"""First points for a capture without sparse points: features matched between neighbouring database
photos, triangulated with their known poses.

A ``transforms.json`` capture (or a COLMAP model without ``points3D``) has poses but no structure.
Random points in the frusta leave the fit to find the geometry alone (9-11 dB worse held out at
600 iterations, README); matched RootSIFT keypoints of the photos nearest to each other, lifted by
linear triangulation and kept only where they reproject onto both keypoints in front of both
cameras with enough parallax, give points on the surfaces with the photos' colours.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from ..data.dataset import PointCloud
from ..features import gray_uint8, match_descriptors, rootsift
from ..types import View

MAX_KEYPOINTS = 4000
RATIO = 0.85
CONTRAST_THRESHOLD = 0.005  # low: a survey's fields and roofs have faint texture; the checks remove bad matches


def projection_matrix(view: View) -> np.ndarray:
    """``[3, 4]`` ``K [R | t]`` of ``view`` (pixel centres at +0.5, as the keypoints)."""
    pose = view.cam_from_world.detach().double().cpu().numpy()
    return view.camera.K.double().numpy() @ pose[:3, :]


def neighbour_pairs(views: list[View], neighbours: int, max_axis_angle_deg: float = 60.0) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``i < j``: each view with its ``neighbours`` nearest views (camera
    centres) among those whose optical axis is within ``max_axis_angle_deg`` of its own."""
    poses = torch.stack([v.cam_from_world.detach().double().cpu() for v in views])  # [V, 4, 4]
    centres = -(poses[:, :3, :3].transpose(1, 2) @ poses[:, :3, 3:4])[..., 0]
    axes = poses[:, 2, :3]
    distance = torch.cdist(centres, centres)
    distance[axes @ axes.T < math.cos(math.radians(max_axis_angle_deg))] = math.inf
    distance.fill_diagonal_(math.inf)
    pairs = set()
    for i in range(len(views)):
        for j in distance[i].argsort()[:neighbours].tolist():
            if math.isfinite(float(distance[i, j])):
                pairs.add((min(i, j), max(i, j)))
    return sorted(pairs)


def triangulate_pair(view_a: View, view_b: View, xy_a: np.ndarray, xy_b: np.ndarray, max_error_px: float,
                     min_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """``[N, 3]`` world points of the matched keypoints ``xy_a``, ``xy_b`` (``[N, 2]``) and ``[N]``
    bool: in front of both cameras, reprojected within ``max_error_px`` in both, rays at least
    ``min_angle_deg`` apart."""
    if not len(xy_a):
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    proj_a, proj_b = projection_matrix(view_a), projection_matrix(view_b)
    homogeneous = cv2.triangulatePoints(proj_a, proj_b, xy_a.T.astype(np.float64), xy_b.T.astype(np.float64))  # [4, N]
    w = homogeneous[3]
    safe_w = np.where(np.abs(w) > 1e-12, w, 1e-12)
    points = (homogeneous[:3] / safe_w).T  # [N, 3]
    keep = np.abs(w) > 1e-12
    centres = []
    for proj, xy in ((proj_a, xy_a), (proj_b, xy_b)):
        projected = np.c_[points, np.ones(len(points))] @ proj.T  # [N, 3]
        depth = projected[:, 2]
        pixels = projected[:, :2] / np.where(np.abs(depth) > 1e-12, depth, 1e-12)[:, None]
        keep &= (depth > 0) & (np.linalg.norm(pixels - xy, axis=1) <= max_error_px)
        rotation, translation = proj[:, :3], proj[:, 3]
        centres.append(-np.linalg.solve(rotation, translation))  # K R c + K t = 0
    ray_a, ray_b = points - centres[0], points - centres[1]
    cosine = (ray_a * ray_b).sum(1) / np.maximum(np.linalg.norm(ray_a, axis=1) * np.linalg.norm(ray_b, axis=1), 1e-12)
    keep &= cosine <= math.cos(math.radians(min_angle_deg))
    return points, keep


def triangulated_points(views: list[View], images: list[torch.Tensor], max_points: int, generator: torch.Generator,
                        neighbours: int = 5, max_error_px: float = 2.0, min_angle_deg: float = 1.0) -> PointCloud:
    """Points triangulated from RootSIFT matches of each database photo with its ``neighbours``
    nearest photos (``images[i]`` ``[H, W, 3]`` of ``views[i]``), colour from the first photo; at most
    ``max_points`` (a random subset). Empty when nothing survives the checks."""
    features = [rootsift(gray_uint8(image), MAX_KEYPOINTS, CONTRAST_THRESHOLD) for image in images]
    all_points, all_colours = [], []
    for i, j in neighbour_pairs(views, neighbours):
        (xy_a, desc_a), (xy_b, desc_b) = features[i], features[j]
        pairs = match_descriptors(desc_a, desc_b, RATIO, mutual=True)
        if not len(pairs):
            continue
        points, keep = triangulate_pair(views[i], views[j], xy_a[pairs[:, 0]], xy_b[pairs[:, 1]], max_error_px, min_angle_deg)
        if not keep.any():
            continue
        image = images[i]
        pixel = np.floor(xy_a[pairs[keep, 0]]).astype(np.int64)  # the pixel whose centre is nearest
        x = np.clip(pixel[:, 0], 0, image.shape[1] - 1)
        y = np.clip(pixel[:, 1], 0, image.shape[0] - 1)
        all_points.append(torch.from_numpy(points[keep]).float())
        all_colours.append(image[torch.from_numpy(y), torch.from_numpy(x)].float())
    if not all_points:
        return PointCloud(torch.zeros(0, 3), torch.zeros(0, 3))
    xyz, rgb = torch.cat(all_points), torch.cat(all_colours)
    if max_points > 0 and len(xyz) > max_points:
        keep = torch.randperm(len(xyz), generator=generator)[:max_points].sort().values
        xyz, rgb = xyz[keep], rgb[keep]
    return PointCloud(xyz, rgb)


__all__ = ["neighbour_pairs", "projection_matrix", "triangulate_pair", "triangulated_points"]
