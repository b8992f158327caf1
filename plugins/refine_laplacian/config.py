"""Config schema of the Phase-3 refiner (`refiner=laplacian`).

The measurements behind the defaults are in the README ("Where the defaults differ from the paper").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

#: keys that moved into the mask's own config (``refiner/mask=<name>``); the old ones fail naming these
MOVED_TO_MASK = {
    "patch_size": "refiner.mask.patch_size (refiner/mask=laplacian)",
    "tau_mode": "refiner.mask.tau_mode (refiner/mask=laplacian)",
    "tau": "refiner.mask.tau (refiner/mask=laplacian)",
    "min_mask_fraction": "refiner.mask.min_mask_fraction (refiner/mask=laplacian)",
    "min_alpha": "refiner.mask.min_alpha (refiner/mask=laplacian or alpha_valid)",
    "normalize_photometry": "refiner.mask.standardize (refiner/mask=laplacian or alpha_valid)",
    "authors_grid": "refiner.mask.grid (refiner/mask=authors_variance)",
    "authors_threshold": "refiner.mask.threshold (refiner/mask=authors_variance)",
    "authors_drop_ratio": "refiner.mask.drop_ratio (refiner/mask=authors_variance)",
}


@dataclass
class LaplacianRefinerConfig:
    """Adam on the camera pose against a masked L1 (paper Sec. III-D)."""

    moved_keys: ClassVar[dict[str, str]] = MOVED_TO_MASK

    name: str = "laplacian"
    iterations: int = 140  # Adam steps over all pyramid levels (the paper: 200)
    lr: float = 0.018  # Adam learning rate of both pose parameters
    cosine_annealing: bool = True  # lr follows a cosine from lr to lr_min
    lr_min: float = 0.0
    scheduler_t_max: int = 0  # the cosine's half period in steps; 0: the iteration count (the released code: 300)
    refine_scale: float = 1.0  # query and camera are downscaled together before refinement
    # increment: a se(3) increment left-multiplied onto the initial pose (the paper's R <- exp([phi]x) R);
    # absolute: the so(3) vector of the world-from-camera rotation and the camera centre (the released code)
    pose_parameters: str = "increment"
    # increment only: median_depth measures the translation in units of the median rendered depth at the
    # initial pose, so one lr works for metres and arbitrary COLMAP units; none: scene units
    translation_scale: str = "median_depth"
    # increment only: camera turns about the camera centre (the paper); scene about the point at the
    # median depth on the optical axis
    rotation_pivot: str = "scene"
    # the pixels of the loss and how they are compared: a name (refiner.mask=none) or the node of the
    # config group refiner/mask (laplacian | none | alpha_valid | authors_variance, see masks/)
    mask: Any = "laplacian"
    # with a standardising mask: 0 standardises over the whole mask; k > 0 over each k x k neighbourhood
    # (odd), which also absorbs a query's and a map's local colour and contrast changes (local_standardize.py;
    # 9 chosen on the survey dev seeds, README)
    standardize_window: int = 9
    # the neighbourhood's std is at least this share of the image's std over the mask (per channel): flat
    # neighbourhoods stay flat instead of amplified noise, and a brighter or darker image standardises alike
    standardize_floor: float = 0.3
    # the pyramid levels that standardise per neighbourhood: all, or the finest only (the coarser ones
    # standardise over the whole mask: the local standardisation's basin of convergence is narrower)
    standardize_window_levels: str = "finest"
    # how a pixel's residual enters the loss: l1 (the paper) or log_l1 (L1 for small residuals, a falling
    # pull beyond residual_scale x the median residual of the level's first render; residual_loss.py)
    residual_loss: str = "l1"
    residual_scale: float = 3.0
    # weight of the term against the database photos the pipeline hands over (pipeline.refine_photos
    # nearest to the Phase-2 pose), each warped into the query through the map's depth
    # (reference_photos.py); 0: no such term (measured and kept off: README, "Options measured and kept off")
    reference_weight: float = 0.0
    # the share of the pixels seen by two or more of those photos that enters the term: those where the
    # photos' warps agree best (where they disagree, the map's depth is wrong there); 1: every pixel
    reference_consistent_share: float = 1.0
    # the share of the mask's pixels, among those the nearest database photos see, that leaves the loss at each
    # level's start: where the render there disagrees most with those photos warped in through the map's depth
    # (both at the same pose, so the disagreement is the map's error there, not the pose's); 0 keeps them all.
    # 0.15: chosen on the dev seeds of both worlds, held on their report seeds (README, "Where the defaults differ")
    reference_mask_share: float = 0.15
    # the pyramid levels whose mask drops them: all, coarse (all but the finest) or finest
    reference_mask_levels: str = "all"
    # Adam steps on a copy of the map's colours (SH) and opacities against those database photos before the
    # refinement (map_adaptation.py): the loss's minimum moves with the map's colour errors, most along the
    # tilt / shift valley of flat ground. Geometry stays fixed. 0: the map as it is. Chosen on the dev seeds of both
    # worlds (README, "Where the defaults differ"): 40 steps of all three photos took the Gaussian family's damaged
    # maps from 25 to 38 of 40 dev queries within 0.1 deg / 0.2 m on flat fields and the low city; 60 steps of one
    # photo each (adapt_map_photos_per_step=1, a third fewer renders) 67 -> 72 of 80 there, 60 of 60 kept on hills,
    # second flight and VGA; a map fitted to its photos fails the check and is refined as it is
    adapt_map_iterations: int = 60
    adapt_map_sh_lr: float = 0.01
    adapt_map_opacity_lr: float = 0.05
    adapt_map_scale: float = 1.0  # the photos' resolution there, relative to the finest level's (the query's)
    # after this many steps the photos' loss must have fallen by adapt_map_min_gain (a share), else the map is kept as
    # it is: a map fitted to its photos gains little and would only fit their noise (0: no check)
    adapt_map_check_step: int = 10
    adapt_map_min_gain: float = 0.1
    # photos rendered per adaptation step, taken in turn (a trainer's one view per step); 0: all of them every step
    adapt_map_photos_per_step: int = 1
    # render only the part of the map that may reach the refined views (lsgsfw/view_culling.py: the same pixels; a
    # neighbourhood about the pose, built again when a pose leaves it): on a large map the renderer's per-Gaussian
    # work follows the part the query sees. widen: the neighbourhood's frustum is wider by this share of the image's
    # larger side on each side (0.25: ~13 deg at 60 deg field of view)
    view_culling: bool = True
    view_culling_widen: float = 0.25
    # the standardised L1 in numba kernels (standardized_l1.py over the whole mask, local_standardize.py per
    # neighbourhood; the same value and gradient in less time); false: the tensor version
    compiled_loss: bool = True
    # hand the renderer the mask's pixels at every iteration: one that declares renders_pixel_subsets
    # (renderer=compiled) composites only the tiles with one of them; the same poses. false: every pixel
    render_mask_only: bool = True
    pyramid_levels: int = 2  # coarse-to-fine levels, each halving the resolution; the mask is chosen anew per level
    # relative share of the iterations per level, coarse to fine (one weight per level; the finest
    # level takes the rounding remainder); empty: the even split
    level_split: list[float] = field(default_factory=lambda: [3.0, 4.0])
    early_stopping: bool = True
    patience: int = 30  # iterations without an improvement of at least min_delta (relative)
    # last: only the finest pyramid level stops early; all: a stalled coarse level hands over to the next
    early_stopping_levels: str = "last"
    min_delta: float = 1e-4
