"""LaplacianRefiner: Phase-3 photometric 6-DoF refinement (paper Sec. III-D), as the paper's steps.

Given database photos near the query (``references``), a copy of the map whose colours and
opacities were fitted to them comes first (:mod:`.map_adaptation`; not in the paper). Then, for each
pyramid level (one level in the paper):

1. render at the level's initial pose T0 and choose the mask from it (Eqs. laplacian_score and
   binary_mask; :mod:`.masks`);
2. each iteration: render at the current pose, masked L1 against the query (Eq. photo_loss), one
   Adam step on the pose parameters, cosine-annealed learning rate;
3. keep the best-loss pose; stop early when the loss stalls.

Pose parameters (:mod:`.pose_parameters`): by default one *cumulative* increment
``xi = [rho, phi]`` (``[6]``) with the pose ``se3_exp([s rho, phi]) @ T0``, ``s`` the median rendered
depth at ``T0``: ``phi`` is the paper's Lie-algebra update ``R <- exp([phi]x) R`` and ``rho`` a
translation in camera axes in units of the scene depth, so ``lr`` means the same for metres and
arbitrary COLMAP units. ``pose_parameters=absolute`` is the released code's reading instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import torch

from lsgsfw.imaging import scale_image_and_camera
from lsgsfw.interfaces import Refiner, Renderer
from lsgsfw.plugin.schema import to_schema
from lsgsfw.types import Camera, GaussianScene, RefineResult, RenderOutput, View
from lsgsfw.view_culling import ViewNeighbourhood

from .config import LaplacianRefinerConfig
from .local_standardize import LocalStandardizedL1, standardize_locally
from .map_adaptation import adapt_map
from .masks import MASKS, PixelMask, PixelWeights
from .pose_adam import CosineSchedule, PoseAdam
from .pose_parameters import POSE_PARAMETERS, PoseParameters, median_depth
from .reference_photos import MIN_OVERLAP, ReferencePhotos, warp_reference
from .residual_loss import RESIDUAL_LOSSES, residual_loss, residual_scale
from .standardized_l1 import STD_EPS, MaskedPixels


def standardize(image: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``image`` ``[h, w, 3]`` with zero weighted mean and unit weighted std per channel (``weights`` ``[h, w]`` sum to 1)."""
    w = weights[..., None]
    mean = (image * w).sum((0, 1))
    std = (((image - mean) ** 2) * w).sum((0, 1)).add(STD_EPS).sqrt()
    return (image - mean) / std


VIEW_SETBACK = 0.25  # the view neighbourhood's apex this share of the median depth behind the camera


@dataclass
class Level:
    """One pyramid level: the query and camera at its resolution and the iterations it runs."""

    query: torch.Tensor  # [h, w, 3]
    camera: Camera
    iterations: int


@dataclass
class LevelStart:
    """What a level's first render fixes: the loss weights and the query as the loss compares it."""

    weights: PixelWeights
    query: torch.Tensor  # [h, w, 3], standardised when the mask says so
    info: dict[str, Any]
    window: int = 0  # the neighbourhood of the level's standardisation (0: the whole mask)
    residual_scale: float = math.inf  # c of the log_l1 residual loss (inf: plain L1)
    # the compiled loss of the level (standardized_l1.py or local_standardize.py), where one computes it
    pixels: MaskedPixels | LocalStandardizedL1 | None = None
    # [h, w] bool: the pixels the loss reads, handed to a renderer that renders only those (None: all)
    wanted: torch.Tensor | None = None


@dataclass
class Track:
    """Best pose seen at one level (losses are only comparable within a level)."""

    loss: float = math.inf
    pose: torch.Tensor | None = None  # [4, 4]
    iteration: int = -1


@dataclass
class Progress:
    """Everything a refinement records, across levels."""

    poses: list[torch.Tensor] = field(default_factory=list)  # [4, 4] rendered at each iteration
    losses: list[float] = field(default_factory=list)
    tracks: list[Track] = field(default_factory=list)
    levels: list[dict[str, Any]] = field(default_factory=list)
    stop_reason: str = "max_iterations"
    stop_details: str = ""
    loop_seconds: float = 0.0
    map_adaptation: dict[str, Any] | None = None  # what adapt_map did, where it ran
    view_setback: float | None = None  # the view neighbourhood's apex set back by this (scene units), once known
    view_neighbourhood: ViewNeighbourhood | None = None  # the map's part the recent renders read (refiner.view_culling)
    view_culling: dict[str, Any] = field(default_factory=dict)  # neighbourhoods built, the last one's size

    def stop(self, reason: str, details: str) -> None:
        self.stop_reason, self.stop_details = reason, details

    @property
    def broken(self) -> bool:
        """A non-finite render, loss or gradient ended the run."""
        return self.stop_reason.startswith("non_finite")


class LaplacianRefiner(Refiner):
    """Adam on the camera pose with a reliability mask; see the module doc."""

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(LaplacianRefinerConfig, cfg)
        self.mask: PixelMask = MASKS.build(self.cfg.mask)
        if self.cfg.pose_parameters not in POSE_PARAMETERS:
            raise ValueError(f"refiner.pose_parameters must be one of {', '.join(POSE_PARAMETERS)}, got {self.cfg.pose_parameters!r}")
        if self.cfg.translation_scale not in ("median_depth", "none"):
            raise ValueError(f"refiner.translation_scale must be 'median_depth' or 'none', got {self.cfg.translation_scale!r}")
        if self.cfg.rotation_pivot not in ("camera", "scene"):
            raise ValueError(f"refiner.rotation_pivot must be 'camera' or 'scene', got {self.cfg.rotation_pivot!r}")
        if self.cfg.residual_loss not in RESIDUAL_LOSSES:
            raise ValueError(f"refiner.residual_loss must be one of {', '.join(RESIDUAL_LOSSES)}, got {self.cfg.residual_loss!r}")
        if self.cfg.standardize_window < 0 or (self.cfg.standardize_window > 0 and self.cfg.standardize_window % 2 == 0):
            raise ValueError(f"refiner.standardize_window must be 0 (whole mask) or an odd size, got {self.cfg.standardize_window}")
        if self.cfg.standardize_window_levels not in ("all", "finest"):
            raise ValueError(f"refiner.standardize_window_levels must be 'all' or 'finest', got {self.cfg.standardize_window_levels!r}")
        if not self.cfg.standardize_floor >= 0:
            raise ValueError(f"refiner.standardize_floor must be >= 0, got {self.cfg.standardize_floor}")
        if not self.cfg.reference_weight >= 0:
            raise ValueError(f"refiner.reference_weight must be >= 0, got {self.cfg.reference_weight}")
        if self.cfg.reference_mask_levels not in ("all", "coarse", "finest"):
            raise ValueError(f"refiner.reference_mask_levels must be 'all', 'coarse' or 'finest', got {self.cfg.reference_mask_levels!r}")
        if not 0.0 <= self.cfg.reference_mask_share < 1.0:
            raise ValueError(f"refiner.reference_mask_share must be in [0, 1), got {self.cfg.reference_mask_share}")
        if not 0.0 < self.cfg.reference_consistent_share <= 1.0:
            raise ValueError(f"refiner.reference_consistent_share must be in (0, 1], got {self.cfg.reference_consistent_share}")
        numeric_rules = {  # key: (valid, what it must be); NaN fails every comparison, so it is refused too
            "lr": (0.0 < self.cfg.lr < float("inf"), "finite and > 0"),
            "lr_min": (0.0 <= self.cfg.lr_min <= self.cfg.lr, f"in [0, refiner.lr={self.cfg.lr}]"),
            "refine_scale": (0.0 < self.cfg.refine_scale < float("inf"), "finite and > 0"),
            "min_delta": (self.cfg.min_delta >= 0, ">= 0"),
            "adapt_map_iterations": (self.cfg.adapt_map_iterations >= 0, ">= 0"),
            "adapt_map_sh_lr": (self.cfg.adapt_map_sh_lr >= 0, ">= 0"),
            "adapt_map_opacity_lr": (self.cfg.adapt_map_opacity_lr >= 0, ">= 0"),
            "adapt_map_scale": (self.cfg.adapt_map_scale > 0, "> 0"),
            "adapt_map_check_step": (self.cfg.adapt_map_check_step >= 0, ">= 0"),
            "adapt_map_min_gain": (0.0 <= self.cfg.adapt_map_min_gain < 1.0, "in [0, 1)"),
            "adapt_map_photos_per_step": (self.cfg.adapt_map_photos_per_step >= 0, ">= 0"),
            "view_culling_widen": (self.cfg.view_culling_widen >= 0, ">= 0"),
        }
        for key, (valid, rule) in numeric_rules.items():
            if not valid:
                raise ValueError(f"refiner.{key} must be {rule}, got {getattr(self.cfg, key)}")
        if not self.cfg.residual_scale > 0:
            raise ValueError(f"refiner.residual_scale must be > 0, got {self.cfg.residual_scale}")
        if self.cfg.early_stopping_levels not in ("last", "all"):
            raise ValueError(f"refiner.early_stopping_levels must be 'last' or 'all', got {self.cfg.early_stopping_levels!r}")
        if self.cfg.iterations < 1 or self.cfg.pyramid_levels < 1 or self.cfg.scheduler_t_max < 0:
            raise ValueError("refiner.iterations and refiner.pyramid_levels must be >= 1, refiner.scheduler_t_max >= 0")
        split = list(self.cfg.level_split)
        if split and (len(split) != self.cfg.pyramid_levels or min(split) <= 0):
            raise ValueError(
                f"refiner.level_split={split} needs one positive weight per pyramid level ({self.cfg.pyramid_levels}); "
                f"refiner.level_split=[] splits evenly"
            )

    # ------------------------------------------------------------------ the steps
    def refine(
        self,
        query: torch.Tensor,
        camera: Camera,
        init_cam_from_world: torch.Tensor,
        scene: GaussianScene,
        renderer: Renderer,
        references: Sequence[View] = (),
    ) -> RefineResult:
        """Refine ``init_cam_from_world`` ``[4, 4]`` for ``query`` ``[H, W, 3]``.

        ``references``: database photos with poses near the query; with ``refiner.adapt_map_iterations``
        > 0 a copy of the map's colours and opacities is first fitted to them (:mod:`.map_adaptation`)
        and refined against; with ``refiner.reference_mask_share`` > 0 the pixels where the render
        disagrees most with them leave the mask; with ``refiner.reference_weight`` > 0 the loss adds
        the query against each of them warped through the map's depth (:mod:`.reference_photos`). ``pose_history[i]`` is the pose rendered at iteration i (``[0]`` the initial pose) and
        ``loss_history[i]`` its loss at that iteration's resolution. The returned pose is the
        best-loss pose of the finest pyramid level reached.
        """
        start_time = time.perf_counter()
        render_dtype = scene.dtype if scene is not None else torch.float32
        init = init_cam_from_world.detach().to(torch.float64)
        pose = POSE_PARAMETERS[self.cfg.pose_parameters](init, self.cfg)
        optimizer, scheduler = self._optimizer(pose)
        progress = Progress()
        levels = self._levels(query.detach(), camera)
        uses_photos = self.cfg.reference_weight > 0 or self.cfg.reference_mask_share > 0 or self.cfg.adapt_map_iterations > 0
        photos = ReferencePhotos(list(references)) if references and uses_photos else None
        if photos is not None and self.cfg.adapt_map_iterations > 0 and scene is not None:
            scene = self._adapted_map(scene, renderer, levels[-1].camera, render_dtype, photos, progress)
        for index, level in enumerate(levels):
            start = self._start_level(level, index, pose, scene, renderer, render_dtype, progress, photos)
            if start is None:
                break
            self._optimize_level(level, start, index == len(levels) - 1, pose, optimizer, scheduler, scene, renderer, render_dtype,
                                 progress, photos if self.cfg.reference_weight > 0 else None)
            if progress.broken:
                break
        return self._result(init, init_cam_from_world.dtype, pose, progress, start_time)

    def _adapted_map(self, scene: GaussianScene, renderer: Renderer, camera: Camera, render_dtype: torch.dtype,
                     photos: ReferencePhotos, progress: Progress) -> GaussianScene:
        """A copy of the map with its colours and opacities fitted to the photos at the finest level's
        resolution (:mod:`.map_adaptation`); records ``map_adaptation`` and its seconds."""
        cfg, started = self.cfg, time.perf_counter()
        _, scaled = photos.at(camera.scaled(min(1.0, cfg.adapt_map_scale)), render_dtype, scene.means.device)
        adapted, info = adapt_map(scene, renderer, scaled, cfg.adapt_map_iterations, cfg.adapt_map_sh_lr, cfg.adapt_map_opacity_lr,
                                  cfg.adapt_map_check_step, cfg.adapt_map_min_gain, cfg.adapt_map_photos_per_step)
        info["seconds"] = time.perf_counter() - started
        progress.map_adaptation = info
        return adapted

    def _view_part(self, scene: GaussianScene | None, camera: Camera, cam_from_world: torch.Tensor, progress: Progress):
        """The part of the map that may reach the view (``refiner.view_culling``; the same renders, see
        :class:`lsgsfw.view_culling.ViewNeighbourhood`): a neighbourhood about the pose, widened by
        ``view_culling_widen`` of the image's larger side and set back by a quarter of the median depth
        (once the level-0 render has measured it), kept while the poses stay in it, built again where one
        leaves it. The map itself with culling off, or before the depth is known."""
        if not self.cfg.view_culling or scene is None or progress.view_setback is None:
            return scene
        hood = progress.view_neighbourhood
        if hood is None or not hood.covers(camera, cam_from_world):
            widen = self.cfg.view_culling_widen * max(camera.width, camera.height)
            hood = ViewNeighbourhood(scene, camera, cam_from_world, widen, progress.view_setback)
            progress.view_neighbourhood = hood
            progress.view_culling["built"] = progress.view_culling.get("built", 0) + 1
            progress.view_culling.update(gaussians=int(hood.indices.shape[0]), of=hood.total)
        return hood.part

    def _optimizer(self, pose: PoseParameters):
        """Adam with the cosine schedule (paper Sec. IV-A); the schedule's period is ``scheduler_t_max``
        steps, or the iteration count."""
        optimizer = PoseAdam(pose.parameters(), lr=self.cfg.lr)
        if not self.cfg.cosine_annealing:
            return optimizer, None
        t_max = self.cfg.scheduler_t_max or self.cfg.iterations
        return optimizer, CosineSchedule(optimizer, t_max=t_max, eta_min=self.cfg.lr_min)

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

    def _start_level(self, level: Level, index: int, pose: PoseParameters, scene, renderer, render_dtype, progress: Progress,
                     photos: ReferencePhotos | None = None) -> LevelStart | None:
        """Step 1: render at the level's initial pose; the mask (and, at the first level, the
        translation unit) come from it. None when that render is not finite."""
        with torch.no_grad():
            at = pose.pose()
            first = renderer.render(self._view_part(scene, level.camera, at, progress), level.camera, at.to(render_dtype))
            if not (torch.isfinite(first.rgb).all() and torch.isfinite(first.alpha).all()):
                progress.stop("non_finite_render", f"initial render of level {index} is not finite")
                progress.tracks.append(Track())
                return None
            if index == 0:
                pose.calibrate(first.depth, first.alpha)
                progress.view_setback = VIEW_SETBACK * median_depth(first.depth, first.alpha)
            weights, info = self.mask.select(first.rgb, first.alpha)
            finest = index == self.cfg.pyramid_levels - 1
            masks_level = {"all": True, "coarse": not finest, "finest": finest}[self.cfg.reference_mask_levels]
            if photos is not None and self.cfg.reference_mask_share > 0 and weights.fixed and masks_level:
                weights = self._agreeing_pixels(first, pose.pose(), level, weights, info, photos, scene, renderer)
        info.update(size=[level.camera.width, level.camera.height], iterations=level.iterations)
        progress.levels.append(info)
        query = level.query.to(render_dtype)
        window = self._window(index)
        start = LevelStart(weights, self._standardize(query, weights.weights, window), info, window)
        if window:
            info["standardize_window"] = window
        if self.cfg.residual_loss != "l1":
            first_weights = start.weights.weights
            start.residual_scale = residual_scale(self._residual(first.rgb, start, first_weights), first_weights, self.cfg.residual_scale)
            info["residual_scale"] = start.residual_scale
        if self.cfg.render_mask_only and start.weights.fixed and getattr(renderer, "renders_pixel_subsets", False):
            start.wanted = start.weights.weights > 0
        if self._compiled_loss_applies(start, query):
            start.pixels = (MaskedPixels(start.weights.weights, start.query) if window == 0 else
                            LocalStandardizedL1(start.weights.weights, start.query, window, self.cfg.standardize_floor))
        return start

    def _agreeing_pixels(self, first: RenderOutput, cam_from_world: torch.Tensor, level: Level, weights: PixelWeights,
                         info: dict, photos: ReferencePhotos, scene=None, renderer: Renderer | None = None) -> PixelWeights:
        """``weights`` without the ``refiner.reference_mask_share`` of its pixels seen by the reference
        photos where the level's first render ``first`` disagrees most with them, each photo warped in
        through the rendered depth at the same pose ``cam_from_world`` ``[4, 4]`` and both standardised
        over the pixels they share: what differs there is the map (its colours, blur, holes or depth),
        not the pose. With a ``renderer``, the map is rendered at each photo's pose and the points it
        hides there are left out of that photo's comparison (an occluder's colour is no map error).
        Pixels no photo sees keep their weight. Records ``reference_mask_dropped``."""
        rgb, dtype = first.rgb, first.rgb.dtype
        rays, references = photos.at(level.camera, dtype, rgb.device)
        selected = weights.weights > 0
        total = torch.zeros_like(weights.weights)
        seen = torch.zeros_like(weights.weights)
        query_pose = cam_from_world.to(rays.dtype)
        for reference in references:
            reference_depth = (None if renderer is None else
                               renderer.render(scene, reference.camera, reference.cam_from_world.to(dtype)).depth)
            warped, inside = warp_reference(reference, rays, first.depth, query_pose, reference_depth)
            overlap = (selected & inside).to(dtype)
            if float(overlap.sum()) < MIN_OVERLAP * float(selected.sum()):
                continue
            overlap = overlap / overlap.sum()
            difference = (standardize(rgb, overlap) - standardize(warped.to(dtype), overlap)).abs().mean(-1)
            total += difference * (overlap > 0)
            seen += (overlap > 0).to(dtype)
        covered = seen > 0
        if not bool(covered.any()):
            info["reference_mask_dropped"] = 0.0
            return weights
        disagreement = total / seen.clamp_min(1.0)
        threshold = torch.quantile(disagreement[covered].float(), 1.0 - self.cfg.reference_mask_share)
        drop = covered & (disagreement > threshold.to(dtype))
        kept = weights.weights * (~drop).to(dtype)
        info["reference_mask_dropped"] = float(drop.sum()) / float(selected.sum())
        return PixelWeights(kept / kept.sum())

    def _compiled_loss_applies(self, start: LevelStart, query: torch.Tensor) -> bool:
        """Does a compiled loss compute this level's loss (:mod:`.standardized_l1` with the whole mask's
        standardisation, :class:`.local_standardize.LocalStandardizedL1` per neighbourhood)? Only what
        they implement: plain L1 of standardised images, weights fixed for the level, CPU tensors."""
        cfg = self.cfg
        return (cfg.compiled_loss and cfg.residual_loss == "l1" and self.mask.standardize
                and start.weights.fixed and query.device.type == "cpu")

    def _residual(self, rendered: torch.Tensor, start: LevelStart, weights: torch.Tensor) -> torch.Tensor:
        """Channel-mean |query - render| ``[h, w]`` (both standardised over ``weights`` ``[h, w]`` when the mask says so)."""
        rendered = self._standardize(rendered, weights, start.window)
        return (rendered - start.query).abs().mean(-1)

    def _window(self, index: int) -> int:
        """The standardisation's neighbourhood at pyramid level ``index`` (0: the whole mask): the local
        one narrows the basin of convergence, so with ``standardize_window_levels=finest`` the coarser
        levels, which bring the pose into it, standardise globally."""
        cfg = self.cfg
        return cfg.standardize_window if cfg.standardize_window_levels == "all" or index == cfg.pyramid_levels - 1 else 0

    def _standardize(self, image: torch.Tensor, weights: torch.Tensor, window: int) -> torch.Tensor:
        """The image as the loss compares it: as it is, standardised over the weights (the mask's
        ``standardize``), or per ``window`` x ``window`` neighbourhood (``window`` > 0)."""
        if not self.mask.standardize:
            return image
        if window > 0:
            return standardize_locally(image, weights, window, self.cfg.standardize_floor)
        return standardize(image, weights)

    def _loss(self, rendered: torch.Tensor, start: LevelStart) -> torch.Tensor:
        """Eq. photo_loss: the weighted mean over pixels of the channel-mean |query - render| (each
        pixel's residual through ``refiner.residual_loss``); computed by :mod:`.standardized_l1` where
        the level gathered its pixels for it (same value and gradient)."""
        if start.pixels is not None:
            return start.pixels.loss(rendered)
        weights = start.weights.at(rendered)
        return self._weighted_loss(self._residual(rendered, start, weights), weights, start)

    def _weighted_loss(self, residual: torch.Tensor, weights: torch.Tensor, start: LevelStart) -> torch.Tensor:
        """The ``weights``-weighted sum of the per-pixel residual ``[h, w]`` through ``refiner.residual_loss``."""
        return (residual_loss(residual, self.cfg.residual_loss, start.residual_scale) * weights).sum()

    def _reference_loss(self, render: RenderOutput, cam_from_world: torch.Tensor, level: Level, start: LevelStart,
                        photos: ReferencePhotos) -> torch.Tensor | None:
        """``refiner.reference_weight`` x the mean over the reference photos of the weighted mean
        residual between the query and the photo warped through the rendered depth (detached: the
        map gives geometry, the photo colour), each over the mask's pixels it covers; None when no
        photo covers ``MIN_OVERLAP`` of them. With ``refiner.reference_consistent_share`` < 1 only
        that share of the pixels seen by two or more photos enters, those where the photos' warps
        agree best: where they disagree, the map's depth there is wrong (or a photo sees an occluder)."""
        rays, references = photos.at(level.camera, render.rgb.dtype, render.rgb.device)
        weights = start.weights.at(render.rgb)
        depth = render.depth.detach()
        query = level.query.to(render.rgb.dtype)
        warps = []  # (standardised warp [h, w, 3], standardised query [h, w, 3], overlap [h, w])
        for reference in references:
            warped, inside = warp_reference(reference, rays, depth, cam_from_world)
            overlap = weights * inside
            total = float(overlap.sum())
            if total < MIN_OVERLAP * float(weights.sum()):
                continue
            overlap = overlap / total
            warps.append((self._standardize(warped, overlap, start.window), self._standardize(query, overlap, start.window), overlap))
        if not warps:
            return None
        keep = self._consistent_pixels(warps)
        terms = []
        for warped, standardized_query, overlap in warps:
            pixel_weights = overlap  # sums to 1
            if keep is not None:
                pixel_weights = overlap * keep
                if float(pixel_weights.sum()) <= 0:
                    continue
                pixel_weights = pixel_weights / pixel_weights.sum()
            residual = (warped - standardized_query).abs().mean(-1)
            terms.append(self._weighted_loss(residual, pixel_weights, start))
        if not terms:
            return None
        return self.cfg.reference_weight * torch.stack(terms).mean()

    def _consistent_pixels(self, warps: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]) -> torch.Tensor | None:
        """``[h, w]`` 1 where two or more photos' warps agree best (their mean absolute deviation
        within the ``reference_consistent_share`` quantile), else 0; None when the share is 1."""
        share = self.cfg.reference_consistent_share
        if share >= 1.0:
            return None
        with torch.no_grad():
            covered = torch.stack([overlap > 0 for _, _, overlap in warps]).to(warps[0][0].dtype)  # [n, h, w]
            count = covered.sum(0)
            stacked = torch.stack([warped for warped, _, _ in warps])  # [n, h, w, 3]
            mean = (stacked * covered[..., None]).sum(0) / count.clamp_min(1)[..., None]
            spread = (((stacked - mean).abs().mean(-1)) * covered).sum(0) / count.clamp_min(1)  # [h, w]
            seen_twice = count >= 2
            if int(seen_twice.sum()) == 0:
                return torch.zeros_like(spread)
            threshold = torch.quantile(spread[seen_twice].float(), share)
            return (seen_twice & (spread <= threshold)).to(spread.dtype)

    def _optimize_level(self, level: Level, start: LevelStart, finest: bool, pose: PoseParameters, optimizer, scheduler,
                        scene, renderer, render_dtype, progress: Progress, photos: ReferencePhotos | None = None) -> None:
        """Step 2 and 3: ``level.iterations`` Adam steps, the best pose tracked, early stopping."""
        cfg = self.cfg
        track = Track()
        progress.tracks.append(track)
        stale = 0
        loop_start = time.perf_counter()
        for _ in range(level.iterations):
            iteration = len(progress.losses)
            optimizer.zero_grad()
            current = pose.pose()
            seen = self._view_part(scene, level.camera, current, progress)
            if start.wanted is None:
                render = renderer.render(seen, level.camera, current.to(render_dtype))
            else:
                render = renderer.render(seen, level.camera, current.to(render_dtype), pixels=start.wanted)
            loss = self._loss(render.rgb, start)
            if photos is not None:
                reference_loss = self._reference_loss(render, current, level, start, photos)
                loss = loss if reference_loss is None else loss + reference_loss
            value = float(loss.detach())
            if not math.isfinite(value):
                progress.stop("non_finite_loss", f"loss {value} at iteration {iteration}")
                break
            progress.poses.append(current.detach())
            progress.losses.append(value)
            improved = value < track.loss * (1.0 - cfg.min_delta) if math.isfinite(track.loss) else True
            if value < track.loss:
                track.loss, track.pose, track.iteration = value, current.detach(), iteration
            loss.backward()
            if not pose.gradients_finite():
                progress.stop("non_finite_gradient", f"gradient {pose.gradients()} at iteration {iteration}")
                break
            optimizer.step()
            if scheduler is not None:
                scheduler.step()
            stale = 0 if improved else stale + 1
            if cfg.early_stopping and stale >= cfg.patience:
                if finest:
                    progress.stop("early_stop", f"no relative improvement >= {cfg.min_delta} for {stale} iterations")
                    break
                if cfg.early_stopping_levels == "all":  # a stalled coarse level hands over to the next one
                    start.info["handed_over_at"] = iteration
                    break
        progress.loop_seconds += time.perf_counter() - loop_start

    def _result(self, init: torch.Tensor, dtype: torch.dtype, pose: PoseParameters, progress: Progress, start_time: float) -> RefineResult:
        """The best pose of the finest level that has one (the initial pose when none has)."""
        best = next((t for t in reversed(progress.tracks) if t.pose is not None), None)
        best_pose = best.pose if best is not None else init
        history = torch.stack(progress.poses) if progress.poses else torch.empty(0, 4, 4, dtype=torch.float64)
        return RefineResult(
            cam_from_world=best_pose.to(dtype),
            best_loss=best.loss if best is not None else math.inf,
            pose_history=history,
            loss_history=torch.tensor(progress.losses, dtype=torch.float64),
            stop_reason=progress.stop_reason,
            diagnostics={
                "stop_details": progress.stop_details,
                "iterations_run": len(progress.losses),
                "best_iteration": best.iteration if best is not None else -1,
                "depth_scale": pose.depth_scale,
                "levels": progress.levels,
                "ms_per_iteration": 1000.0 * progress.loop_seconds / max(1, len(progress.losses)),
                "seconds": time.perf_counter() - start_time,
                **({"map_adaptation": progress.map_adaptation} if progress.map_adaptation is not None else {}),
                **({"view_culling": progress.view_culling} if progress.view_culling else {}),
            },
        )
