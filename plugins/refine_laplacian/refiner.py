"""LaplacianRefiner: Phase-3 photometric 6-DoF refinement (paper Sec. III-D).

Parametrisation (a choice, documented here): one *cumulative* increment
``xi = [rho, phi]`` (``[6]``) is optimised, and the pose is ``se3_exp([s rho, phi]) @ T0`` with
``T0`` the initial pose and ``s`` the median rendered depth at ``T0``. No re-basing is needed:
the increments stay far below the range where the left-multiplied exponential loses accuracy,
and Adam's moments keep referring to the same parameters throughout. ``phi`` is the paper's
Lie-algebra rotation update ``R <- exp([phi]x) R``; ``rho`` is a translation in camera axes in
units of the scene depth, so ``lr`` means the same for metres and arbitrary COLMAP units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import torch

from lsgsfw.geometry import apply_increment, make_pose, so3_exp
from lsgsfw.imaging import scale_image_and_camera
from lsgsfw.plugin.schema import to_schema
from lsgsfw.interfaces import Refiner, Renderer
from lsgsfw.types import Camera, GaussianScene, RefineResult

from .config import LaplacianRefinerConfig
from .masks import authors_variance_mask, laplacian_patch_mask

MASKS = ("laplacian", "none", "authors_variance")


def standardize(image: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``image`` ``[h, w, 3]`` with zero weighted mean and unit weighted std per channel (``weights`` ``[h, w]`` sum to 1)."""
    w = weights[..., None]
    mean = (image * w).sum((0, 1))
    std = (((image - mean) ** 2) * w).sum((0, 1)).add(1e-6).sqrt()
    return (image - mean) / std


@dataclass
class Level:
    """One pyramid level: the query and camera at its resolution and the iterations it runs."""

    query: torch.Tensor  # [h, w, 3]
    camera: Camera
    iterations: int


@dataclass
class Track:
    """Best pose seen at one level (losses are only comparable within a level)."""

    loss: float = math.inf
    pose: torch.Tensor | None = None  # [4, 4]
    iteration: int = -1


class LaplacianRefiner(Refiner):
    """Adam on a se(3) increment with the Laplacian reliability mask; see the module doc."""

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(LaplacianRefinerConfig, cfg)
        if self.cfg.mask not in MASKS:
            raise ValueError(f"refiner.mask must be one of {', '.join(MASKS)}, got {self.cfg.mask!r}")
        if self.cfg.translation_scale not in ("median_depth", "none"):
            raise ValueError(f"refiner.translation_scale must be 'median_depth' or 'none', got {self.cfg.translation_scale!r}")
        if self.cfg.rotation_pivot not in ("camera", "scene"):
            raise ValueError(f"refiner.rotation_pivot must be 'camera' or 'scene', got {self.cfg.rotation_pivot!r}")
        if self.cfg.early_stopping_levels not in ("last", "all"):
            raise ValueError(f"refiner.early_stopping_levels must be 'last' or 'all', got {self.cfg.early_stopping_levels!r}")
        if self.cfg.iterations < 1 or self.cfg.pyramid_levels < 1:
            raise ValueError("refiner.iterations and refiner.pyramid_levels must be >= 1")
        split = list(self.cfg.level_split)
        if split and (len(split) != self.cfg.pyramid_levels or min(split) <= 0):
            raise ValueError(
                f"refiner.level_split={split} needs one positive weight per pyramid level ({self.cfg.pyramid_levels}); "
                f"refiner.level_split=[] splits evenly"
            )

    # ------------------------------------------------------------------ setup
    def _levels(self, query: torch.Tensor, camera: Camera) -> list[Level]:
        """Coarse to fine; each coarser level halves the resolution; iterations by ``level_split`` (even
        when empty), the rounding remainder to the finest."""
        count = self.cfg.pyramid_levels
        weights = list(self.cfg.level_split) or [1.0] * count
        coarse = [int(self.cfg.iterations * w / sum(weights)) for w in weights[:-1]]
        split = [*coarse, self.cfg.iterations - sum(coarse)]
        levels = []
        for index in range(count):
            scale = self.cfg.refine_scale / 2 ** (count - 1 - index)
            level_query, level_camera = scale_image_and_camera(query, camera, min(1.0, scale))
            levels.append(Level(level_query, level_camera, split[index]))
        return levels

    def _pixel_weights(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[torch.Tensor, dict[str, Any]]:
        """Loss weights ``[h, w]`` (summing to 1) from the render at the start of a level."""
        cfg = self.cfg
        valid = alpha >= cfg.min_alpha if cfg.min_alpha > 0 else torch.ones_like(alpha, dtype=torch.bool)
        info: dict[str, Any] = {"valid_fraction": float(valid.float().mean())}
        if not valid.any():  # nothing rendered: use every pixel rather than none
            valid = torch.ones_like(valid)
            info["fallback"] = "no pixel with enough alpha"
        mask = valid
        if cfg.mask == "laplacian":
            mask, details = laplacian_patch_mask(rgb, valid, cfg.patch_size, cfg.tau, cfg.tau_mode)
            info.update(threshold=details["threshold"], kept_patches=details["kept_patches"], total_patches=details["total_patches"])
        elif cfg.mask == "authors_variance":
            mask, details = authors_variance_mask(rgb, valid, cfg.authors_grid, cfg.authors_threshold, cfg.authors_drop_ratio)
            info.update(details)
        if float(mask.float().mean()) < cfg.min_mask_fraction:
            info["fallback"] = f"mask kept {float(mask.float().mean()):.3f} < min_mask_fraction; using the valid pixels"
            mask = valid
        info["mask_fraction"] = float(mask.float().mean())
        weights = mask.to(rgb.dtype)
        return weights / weights.sum(), info

    @staticmethod
    def _depth_scale(depth: torch.Tensor, alpha: torch.Tensor) -> float:
        seen = (alpha >= 0.5) & (depth > 0) & torch.isfinite(depth)
        return float(depth[seen].median()) if seen.any() else 1.0

    # ------------------------------------------------------------------ refine
    def refine(
        self,
        query: torch.Tensor,
        camera: Camera,
        init_cam_from_world: torch.Tensor,
        scene: GaussianScene,
        renderer: Renderer,
    ) -> RefineResult:
        """Refine ``init_cam_from_world`` ``[4, 4]`` for ``query`` ``[H, W, 3]``.

        ``pose_history[i]`` is the pose rendered at iteration i (``[0]`` the initial pose) and
        ``loss_history[i]`` its loss at that iteration's resolution. The returned pose is the
        best-loss pose of the finest pyramid level.
        """
        cfg = self.cfg
        start_time = time.perf_counter()
        render_dtype = scene.dtype if scene is not None else torch.float32
        init = init_cam_from_world.detach().to(torch.float64)
        levels = self._levels(query.detach(), camera)

        increment = torch.zeros(6, dtype=torch.float64, requires_grad=True)  # [rho (depth units), phi (rad)]
        optimizer = torch.optim.Adam([increment], lr=cfg.lr)
        scheduler = (
            torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=cfg.iterations, eta_min=cfg.lr_min)
            if cfg.cosine_annealing else None
        )
        depth_scale: float | None = None
        poses: list[torch.Tensor] = []
        losses: list[float] = []
        tracks: list[Track] = []
        level_info: list[dict[str, Any]] = []
        stop_reason, stop_details = "max_iterations", ""
        loop_seconds = 0.0

        def current_pose() -> torch.Tensor:
            if cfg.rotation_pivot == "scene":
                # rotate about the point at the median depth on the optical axis: moving along the
                # tilt / lateral-shift ambiguity is then one parameter, not two that must cancel
                rotation = so3_exp(increment[3:])
                pivot = torch.tensor([0.0, 0.0, depth_scale], dtype=torch.float64)
                translation = pivot - rotation @ pivot + increment[:3] * depth_scale
                return make_pose(rotation, translation) @ init  # [4, 4] float64
            step = torch.cat([increment[:3] * depth_scale, increment[3:]])
            return apply_increment(step, init)  # [4, 4] float64

        for level_index, level in enumerate(levels):
            query_level = level.query.to(render_dtype)
            with torch.no_grad():  # the first-iteration render: mask (and the translation unit)
                if depth_scale is None:
                    depth_scale = 1.0
                first = renderer.render(scene, level.camera, current_pose().to(render_dtype))
                if not (torch.isfinite(first.rgb).all() and torch.isfinite(first.alpha).all()):
                    stop_reason, stop_details = "non_finite_render", f"initial render of level {level_index} is not finite"
                    tracks.append(Track())
                    break
                if level_index == 0 and cfg.translation_scale == "median_depth":
                    depth_scale = self._depth_scale(first.depth, first.alpha)
                weights, info = self._pixel_weights(first.rgb, first.alpha)
            info.update(size=[level.camera.width, level.camera.height], iterations=level.iterations)
            if cfg.normalize_photometry:
                query_level = standardize(query_level, weights)
            level_info.append(info)
            track = Track()
            tracks.append(track)
            stale = 0
            loop_start = time.perf_counter()
            for _ in range(level.iterations):
                iteration = len(losses)
                optimizer.zero_grad(set_to_none=True)
                pose = current_pose()
                out = renderer.render(scene, level.camera, pose.to(render_dtype))
                rendered = standardize(out.rgb, weights) if cfg.normalize_photometry else out.rgb
                loss = ((rendered - query_level).abs().mean(-1) * weights).sum()
                value = float(loss.detach())
                if not math.isfinite(value):
                    stop_reason, stop_details = "non_finite_loss", f"loss {value} at iteration {iteration}"
                    break
                poses.append(pose.detach())
                losses.append(value)
                improved = value < track.loss * (1.0 - cfg.min_delta) if math.isfinite(track.loss) else True
                if value < track.loss:
                    track.loss, track.pose, track.iteration = value, pose.detach(), iteration
                loss.backward()
                if increment.grad is None or not torch.isfinite(increment.grad).all():
                    stop_reason, stop_details = "non_finite_gradient", f"gradient {increment.grad} at iteration {iteration}"
                    break
                optimizer.step()
                if scheduler is not None:
                    scheduler.step()
                stale = 0 if improved else stale + 1
                if cfg.early_stopping and stale >= cfg.patience:
                    if level_index == len(levels) - 1:
                        stop_reason, stop_details = "early_stop", f"no relative improvement >= {cfg.min_delta} for {stale} iterations"
                        break
                    if cfg.early_stopping_levels == "all":  # a stalled coarse level hands over to the next one
                        info["handed_over_at"] = iteration
                        break
            loop_seconds += time.perf_counter() - loop_start
            if stop_reason.startswith("non_finite"):
                break

        best = next((t for t in reversed(tracks) if t.pose is not None), None)
        best_pose = best.pose if best is not None else init
        history = torch.stack(poses) if poses else torch.empty(0, 4, 4, dtype=torch.float64)
        return RefineResult(
            cam_from_world=best_pose.to(init_cam_from_world.dtype),
            best_loss=best.loss if best is not None else math.inf,
            pose_history=history,
            loss_history=torch.tensor(losses, dtype=torch.float64),
            stop_reason=stop_reason,
            diagnostics={
                "stop_details": stop_details,
                "iterations_run": len(losses),
                "best_iteration": best.iteration if best is not None else -1,
                "depth_scale": depth_scale,
                "levels": level_info,
                "ms_per_iteration": 1000.0 * loop_seconds / max(1, len(losses)),
                "seconds": time.perf_counter() - start_time,
            },
        )
