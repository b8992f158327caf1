"""The authors' released search: optical-axis candidates scored by point-cloud reprojection.

Facts from the released code (see DESIGN.md): centres ``P - d f`` with ``f`` the optical axis of
the estimated rotation, 50 distances in ``[0.2 d0, 4 d0]`` with ``d0 = 1.15 * quantile_0.75 |X - P|``
over the reference point cloud, MSE of the reprojected coloured points against the query, a
sliding-window vote for interior minima. Our differences: the cloud uses expected depth and
pixel centres at +0.5 and drops low-alpha pixels; the distances have no absolute floor.
"""

from __future__ import annotations

import torch

from lsgsfw.geometry import pose_from_rotation_center
from lsgsfw.interfaces import Renderer
from lsgsfw.types import GaussianScene, SearchProblem, SearchResult

from .config import AuthorsReprojectionSearchConfig
from .point_cloud import backproject_render, reprojection_mse
from .rendering import render_losses, search_resolution
from .selection import window_vote


def authors_search(cfg: AuthorsReprojectionSearchConfig, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
    """Search without re-rendering the candidates; one render at the selected pose gives the comparable loss."""
    R = problem.query_rotation.to(torch.float64)
    anchor = problem.anchor_world.to(torch.float64)
    axis = R[2] / R[2].norm()  # optical axis in world coordinates (third row of world-to-camera R)

    points, colours = backproject_render(problem.ref_render, problem.ref_camera, problem.ref_cam_from_world, cfg.min_alpha)
    if points.shape[0] == 0:
        raise RuntimeError("authors search: the reference render has no pixel with enough alpha to back-project")
    if points.shape[0] > cfg.max_points:
        keep = torch.randperm(points.shape[0], generator=torch.Generator().manual_seed(cfg.seed))[: cfg.max_points]
        points, colours = points[keep], colours[keep]
    radius = torch.quantile((points - anchor).norm(dim=1), cfg.radius_quantile)
    d0 = float(cfg.radius_scale * radius)
    if not d0 > 0:
        d0 = float(problem.anchor_depth)
    distances = torch.linspace(cfg.min_factor * d0, cfg.max_factor * d0, cfg.num_candidates, dtype=torch.float64)
    centers = anchor[None] - distances[:, None] * axis[None]  # [S, 3]

    query, camera = search_resolution(cfg, problem)
    mse, counts = reprojection_mse(points, colours, R, centers, camera, query, cfg.batch_size)
    valid = torch.isfinite(mse) & (counts >= cfg.min_valid_fraction * points.shape[0])
    if valid.any():
        valid_index = torch.nonzero(valid)[:, 0]
        chosen, how = window_vote(mse[valid_index], cfg.window)
        best = int(valid_index[chosen])
    else:  # the authors' fallback: keep the initial distance d0
        best, how = -1, "no_valid_candidate"
    center = centers[best] if best >= 0 else anchor - d0 * axis
    pose = pose_from_rotation_center(R, center)
    _, plain = render_losses(renderer, scene, camera, pose[None], query, batch_size=1)
    return SearchResult(
        cam_from_world=pose,
        loss=float(plain[0]),
        candidate_centers=centers,
        candidate_losses=mse,
        diagnostics={
            "searcher": "authors_reprojection",
            "selected_index": best,
            "selection": how,
            "d0": d0,
            "distances": distances.tolist(),
            "valid_points": counts.tolist(),
            "num_cloud_points": int(points.shape[0]),
            "search_size": [camera.width, camera.height],
        },
    )
