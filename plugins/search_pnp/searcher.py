"""The `pnp` searcher: match the query with the candidate's render, lift with rendered depth, PnP."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from lsgsfw.features import gray_uint8, match_descriptors, rootsift
from lsgsfw.interfaces import Renderer, Searcher
from lsgsfw.pose_check import PoseCheck
from lsgsfw.types import Camera, GaussianScene, RenderOutput, SearchProblem, SearchResult

from .config import PnPSearchConfig
from .pnp import PnPSolution, lift_to_world, solve_pnp


def standardized_l1(render_rgb: torch.Tensor, render_alpha: torch.Tensor, query: torch.Tensor, min_alpha: float) -> float:
    """Mean |a - b| of per-channel standardised images over the pixels rendered with alpha >= min_alpha.

    Standardising removes an exposure / white-balance change between the photo and the map, so
    the loss compares structure and can rank candidates from different places.
    """
    keep = render_alpha >= min_alpha  # [H, W]
    if int(keep.sum()) < 16:
        return float("inf")

    def standardize(image: torch.Tensor) -> torch.Tensor:
        values = image[keep]  # [P, 3]
        return (values - values.mean(0)) / values.std(0).clamp_min(1e-3)

    return float((standardize(render_rgb.float()) - standardize(query.float())).abs().mean())


class PnPSearcher(Searcher):
    """Phase 2 from structure: ignores the relative rotation and the anchor, uses the render's depth."""

    uses_relative_pose = False
    accepts_reference_photo = True  # matched with the photo whenever the problem carries one

    def __init__(self, cfg: PnPSearchConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else PnPSearchConfig()
        if self.cfg.reference not in ("render", "photo"):
            raise ValueError(f"searcher.reference must be 'render' or 'photo', got {self.cfg.reference!r}")
        self._query_features: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None

    @property
    def uses_reference_photo(self) -> bool:
        """Ask the pipeline for the candidate's database photo (``SearchProblem.ref_image``)."""
        return self.cfg.reference == "photo"

    def _features_of_query(self, query: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """RootSIFT of the query, computed once for all its candidates."""
        gray = gray_uint8(query)
        key = hashlib.blake2b(gray.tobytes(), digest_size=16).digest() + repr(gray.shape).encode()
        if self._query_features is None or self._query_features[0] != key:
            self._query_features = (key, rootsift(gray, self.cfg.max_keypoints, self.cfg.contrast_threshold))
        return self._query_features[1]

    def _solve(self, query: torch.Tensor, camera: Camera, render: RenderOutput, render_camera: Camera,
               render_cam_from_world: torch.Tensor, photo: torch.Tensor | None = None) -> tuple[PnPSolution | None, dict[str, Any]]:
        """PnP from matches of the query with ``photo`` ``[H, W, 3]`` (when given) or the render, both
        at ``render_cam_from_world``, lifted with the render's depth."""
        cfg = self.cfg
        query_xy, query_desc = self._features_of_query(query)
        reference = photo if photo is not None else render.rgb
        ref_xy, ref_desc = rootsift(gray_uint8(reference.clamp(0, 1)), cfg.max_keypoints, cfg.contrast_threshold)
        pairs = match_descriptors(query_desc, ref_desc, cfg.ratio, cfg.mutual)  # [M, 2] (query, ref)
        info: dict[str, Any] = {"num_matches": int(len(pairs)), "reference": "photo" if photo is not None else "render"}
        if len(pairs) < cfg.min_inliers:
            return None, info
        points_world, valid = lift_to_world(ref_xy[pairs[:, 1]], render.depth, render.alpha, render_camera, render_cam_from_world, cfg.min_alpha,
                                             cfg.max_depth_step)
        info["num_lifted"] = int(valid.sum())
        threshold = cfg.ransac_threshold_px * camera.width / 320.0
        solution = solve_pnp(points_world, query_xy[pairs[valid, 0]], camera, threshold, cfg.ransac_iterations, cfg.ransac_confidence, cfg.seed)
        info["num_inliers"] = 0 if solution is None else solution.num_inliers
        if solution is None or solution.num_inliers < cfg.min_inliers:
            return None, info
        return solution, info

    def pose_check(self, query: torch.Tensor, camera: Camera, cam_from_world: torch.Tensor, scene: GaussianScene,
                   renderer: Renderer) -> PoseCheck | None:
        """The query matched with the render at ``cam_from_world`` (the Phase-2 pose) and solved again:
        its inlier correspondences and their best pose; None when PnP finds too few inliers."""
        pose = cam_from_world.detach().double()
        with torch.no_grad():
            render = renderer.render(scene, camera, pose.to(device=scene.means.device, dtype=scene.dtype))
        render = RenderOutput(render.rgb.detach().cpu(), render.depth.detach().cpu(), render.alpha.detach().cpu())
        solution, _ = self._solve(query.detach().cpu(), camera, render, camera, pose.cpu())
        if solution is None:
            return None
        keep = solution.inliers
        return PoseCheck(torch.from_numpy(solution.points_world[keep]).double(), torch.from_numpy(solution.pixels[keep]).double(),
                         camera, solution.cam_from_world)

    def _photometric_loss(self, query: torch.Tensor, camera: Camera, cam_from_world: torch.Tensor, scene: GaussianScene, renderer: Renderer) -> float:
        small = camera.scaled(self.cfg.loss_scale)
        query_small = F.interpolate(query.permute(2, 0, 1)[None].float(), size=(small.height, small.width), mode="area")[0].permute(1, 2, 0)
        with torch.no_grad():
            render = renderer.render(scene, small, cam_from_world.to(scene.dtype))
        return standardized_l1(render.rgb.clamp(0, 1), render.alpha, query_small, self.cfg.min_alpha)

    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        """Raises ValueError when too few correspondences support a pose (the candidate gives none)."""
        cfg = self.cfg
        photo = problem.ref_image  # given on every candidate with reference=photo, or on the pipeline's retry
        solution, info = self._solve(problem.query, problem.camera, problem.ref_render, problem.ref_camera,
                                     problem.ref_cam_from_world.double(), photo)
        if solution is None:
            raise ValueError(f"PnP: too few correspondences ({info}) for at least {cfg.min_inliers} inliers")
        rounds = [info]
        for _ in range(cfg.rounds - 1):  # re-render where the query is and match again
            with torch.no_grad():
                render = renderer.render(scene, problem.camera, solution.cam_from_world.to(scene.dtype))
            better, info = self._solve(problem.query, problem.camera, render, problem.camera, solution.cam_from_world)
            rounds.append(info)
            if better is None or better.num_inliers < solution.num_inliers // 2:
                break
            solution = better
        loss = self._photometric_loss(problem.query, problem.camera, solution.cam_from_world, scene, renderer)
        pose = solution.cam_from_world
        center = -(pose[:3, :3].T @ pose[:3, 3])
        return SearchResult(
            cam_from_world=pose, loss=loss, candidate_centers=center[None].float(), candidate_losses=torch.tensor([loss]),
            diagnostics={"num_inliers": solution.num_inliers, "rounds": rounds, "confidence": float(min(1.0, solution.num_inliers / 100.0))},
        )
