"""The first Gaussians: from the dataset's sparse points, points triangulated from the database
photos (:mod:`.triangulate`), or random points in the cameras' frusta.

Each point becomes an isotropic Gaussian whose scale is the mean distance to its ``k`` nearest
neighbours (the Inria trainer's rule), with the point's colour as the SH DC term and a low opacity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..data.dataset import PointCloud
from ..types import View
from .params import GaussianParameters
from .triangulate import triangulated_points

SH_C0 = 0.28209479177387814
KNN_CHUNK = 512  # query rows per distance block: [512, P] floats stay small for P ~ 1e5


@dataclass
class Initialisation:
    """The initial parameters and where they came from (``"points"``, ``"triangulated"`` or ``"random"``)."""

    params: GaussianParameters
    source: str


def camera_centres(views: list[View]) -> torch.Tensor:
    """``[V, 3]`` float64 camera centres ``-R^T t`` of views with poses."""
    poses = torch.stack([v.cam_from_world.double() for v in views])  # [V, 4, 4]
    return -(poses[:, :3, :3].transpose(1, 2) @ poses[:, :3, 3:4])[..., 0]


def scene_extent(views: list[View]) -> float:
    """1.1 x the largest distance of a camera centre from their mean (Inria's ``cameras_extent``);
    1 for a single camera."""
    centres = camera_centres(views)
    radius = float((centres - centres.mean(0)).norm(dim=-1).max()) * 1.1
    return radius if radius > 1e-8 else 1.0


def knn_mean_distance(xyz: torch.Tensor, k: int) -> torch.Tensor:
    """``[P]`` mean distance of each point of ``xyz [P, 3]`` to its ``k`` nearest other points."""
    points = xyz.float()
    k = max(1, min(k, len(points) - 1))
    if len(points) < 2:
        return torch.ones(len(points))
    out = torch.empty(len(points))
    for start in range(0, len(points), KNN_CHUNK):
        block = torch.cdist(points[start : start + KNN_CHUNK], points)  # [b, P]
        nearest = block.topk(k + 1, dim=1, largest=False).values[:, 1:]  # drop the point itself
        out[start : start + KNN_CHUNK] = nearest.mean(1)
    return out


def random_frustum_points(views: list[View], count: int, depth_range: tuple[float, float], extent: float,
                          generator: torch.Generator) -> PointCloud:
    """``count`` points, each on the ray of a random pixel of a random database view, at a depth
    uniform in ``depth_range x extent``; grey colour (nothing is known about it)."""
    near, far = depth_range[0] * extent, depth_range[1] * extent
    index = torch.randint(len(views), (count,), generator=generator)
    u, v, depth = torch.rand(3, count, generator=generator, dtype=torch.float64)
    depth = near + depth * (far - near)
    xyz = torch.empty(count, 3, dtype=torch.float64)
    for i, view in enumerate(views):
        pick = index == i
        if not bool(pick.any()):
            continue
        cam = view.camera
        x = (u[pick] * cam.width - cam.cx) / cam.fx
        y = (v[pick] * cam.height - cam.cy) / cam.fy
        in_camera = torch.stack([x, y, torch.ones_like(x)], -1) * depth[pick, None]  # [n, 3]
        pose = view.cam_from_world.double()
        xyz[pick] = (in_camera - pose[:3, 3]) @ pose[:3, :3]  # R^T (p - t)
    return PointCloud(xyz.float(), torch.full((count, 3), 0.5))


def gaussians_from_points(points: PointCloud, sh_degree: int, knn: int, opacity: float, scale: float = 1.0) -> GaussianParameters:
    """Isotropic Gaussians at ``points`` (scale: ``scale`` x the k-NN distance, colour as SH DC)."""
    n = len(points)
    distance = scale * knn_mean_distance(points.xyz, knn).clamp_min(1e-7)  # [N]
    num_rest = (sh_degree + 1) ** 2 - 1
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    return GaussianParameters.from_tensors(
        means=points.xyz.float(),
        log_scales=distance.log()[:, None].repeat(1, 3),
        quats=quats,
        opacity_logits=torch.full((n,), math.log(opacity / (1 - opacity))),
        sh_dc=((points.rgb.float() - 0.5) / SH_C0)[:, None, :],
        sh_rest=torch.zeros(n, num_rest, 3),
    )


def subsample(points: PointCloud, limit: int, generator: torch.Generator) -> PointCloud:
    if limit <= 0 or len(points) <= limit:
        return points
    keep = torch.randperm(len(points), generator=generator)[:limit].sort().values
    return PointCloud(points.xyz[keep], points.rgb[keep])


def _capped(count: int, cap: int) -> int:
    """``count`` at most ``cap`` when the cap is positive (0: no cap)."""
    return min(count, cap) if cap > 0 else count


def initialise(points: PointCloud | None, views: list[View], cfg, sh_degree: int, generator: torch.Generator,
               max_gaussians: int = 0, images: list[torch.Tensor] | None = None) -> Initialisation:
    """The initial Gaussians for ``cfg`` (an :class:`~lsgsfw.fit.config.InitConfig`), at most
    ``max_gaussians`` of them when it is positive (the densification cap holds from the start).

    ``images`` (``[H, W, 3]`` per view) are needed to triangulate. ``source=points`` without sparse
    points is a ValueError; ``auto`` falls back to triangulated points, and to random points when
    fewer than ``cfg.min_triangulated`` survive.
    """
    if cfg.source == "points" and points is None:
        raise ValueError("fit.init.source=points, but the dataset has no sparse points (use fit.init.source=auto, triangulate or random)")
    if cfg.source == "triangulate" and images is None:
        raise ValueError("fit.init.source=triangulate needs the database images")

    def start_from(chosen: PointCloud, source: str) -> Initialisation:
        return Initialisation(gaussians_from_points(chosen, sh_degree, int(cfg.knn), float(cfg.opacity), float(cfg.scale)), source)

    max_points = int(cfg.max_points) if cfg.max_points > 0 else 0  # 0: every point
    if points is not None and cfg.source in ("auto", "points"):
        return start_from(subsample(points, _capped(max_points or len(points), max_gaussians), generator), "points")
    if cfg.source in ("auto", "triangulate") and images is not None:
        chosen = triangulated_points(views, images, _capped(max_points, max_gaussians), generator)
        enough = 4 if cfg.source == "triangulate" else max(int(cfg.min_triangulated), 4)  # auto: else random points
        if len(chosen) >= enough:
            return start_from(chosen, "triangulated")
        if cfg.source == "triangulate":
            raise ValueError(f"fit.init.source=triangulate: only {len(chosen)} points survived triangulation (use fit.init.source=random)")
    depth = (float(cfg.random_depth[0]), float(cfg.random_depth[1]))
    if not 0 < depth[0] < depth[1]:
        raise ValueError(f"fit.init.random_depth must be 0 < near < far, got {list(cfg.random_depth)}")
    return start_from(random_frustum_points(views, _capped(int(cfg.num_random), max_gaussians), depth, scene_extent(views), generator), "random")


__all__ = ["Initialisation", "camera_centres", "gaussians_from_points", "initialise", "knn_mean_distance", "random_frustum_points", "scene_extent"]
