"""The paper's 1D photometric search (Sec. III-C): render candidates along the anchor ray."""

from __future__ import annotations

import torch

from lsgsfw.geometry import pose_from_rotation_center
from lsgsfw.interfaces import Renderer
from lsgsfw.types import Camera, GaussianScene, SearchProblem, SearchResult

from .config import PhotometricSearchConfig
from .rendering import render_losses, search_resolution
from .selection import discrete_gradient, paper_scores


def pixel_ray_world(camera: Camera, pixel: torch.Tensor, world_from_cam_rotation: torch.Tensor) -> torch.Tensor:
    """Unit world direction ``[3]`` of the ray through ``pixel`` (x, y) in continuous image coordinates.

    ``world_from_cam_rotation`` is ``R^T`` of the world-to-camera rotation.
    """
    K_inv = torch.linalg.inv(camera.K)
    pixel = pixel.to(torch.float64)
    ray_cam = K_inv @ torch.stack([pixel[0], pixel[1], torch.ones((), dtype=torch.float64)])  # [3]
    ray_world = world_from_cam_rotation.to(torch.float64) @ ray_cam
    return ray_world / ray_world.norm()


def paper_search(cfg: PhotometricSearchConfig, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
    """Candidate centres ``t_k = P - (d_min + k dd) v``, ``k = 0..Ns``; pick ``argmin alpha L + beta / (grad L + eps)``."""
    R = problem.query_rotation.to(torch.float64)  # [3, 3] world-to-camera
    anchor = problem.anchor_world.to(torch.float64)  # [3]
    direction = pixel_ray_world(problem.camera, problem.query_pixel, R.T)  # v: [3]
    d_min, d_max = cfg.gamma_min * problem.anchor_depth, cfg.gamma_max * problem.anchor_depth
    distances = torch.linspace(d_min, d_max, cfg.num_steps + 1, dtype=torch.float64)  # [S]
    centers = anchor[None] - distances[:, None] * direction[None]  # [S, 3]
    poses = pose_from_rotation_center(R.expand(len(centers), 3, 3), centers)  # [S, 4, 4]

    query, camera = search_resolution(cfg, problem)
    losses, plain = render_losses(renderer, scene, camera, poses, query, cfg.batch_size, cfg.min_alpha)
    finite = torch.isfinite(losses)
    if not finite.any():
        raise RuntimeError(f"paper search: all {len(losses)} candidate renders gave a non-finite loss")
    filled = torch.where(finite, losses, losses[finite].max())  # a broken render counts as the worst seen
    scores = paper_scores(filled, cfg.alpha, cfg.beta, cfg.eps, cfg.normalize)
    scores = torch.where(finite, scores, torch.full_like(scores, float("inf")))
    best = int(torch.argmin(scores))
    return SearchResult(
        cam_from_world=poses[best],
        loss=float(plain[best]),
        candidate_centers=centers,
        candidate_losses=losses,
        diagnostics={
            "selected_index": best,
            "selected_distance": float(distances[best]),
            "argmin_loss_index": int(torch.argmin(filled)),
            "distances": distances.tolist(),
            "scores": scores.tolist(),
            "gradients": discrete_gradient(filled).tolist(),
            "direction": direction.tolist(),
            "search_size": [camera.width, camera.height],
        },
    )
