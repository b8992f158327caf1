"""Config schema of the Phase-3 refiner (`refiner=laplacian`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LaplacianRefinerConfig:
    """Adam on a se(3) increment of cam_from_world with a Laplacian reliability mask (paper Sec. III-D)."""

    name: str = "laplacian"
    iterations: int = 200
    lr: float = 0.018  # Adam learning rate of both rotation (radians) and translation (units of depth_scale)
    cosine_annealing: bool = True  # lr follows a cosine from lr to lr_min over all iterations
    lr_min: float = 0.0
    refine_scale: float = 0.5  # query and camera are downscaled together before refinement
    # Scale-aware translation: the translation increment is parametrised in units of the median
    # rendered depth at the initial pose, so one lr works for metres and arbitrary COLMAP units.
    translation_scale: str = "median_depth"  # median_depth | none
    # Reliability mask, computed once at the first iteration of each pyramid level.
    mask: str = "laplacian"  # laplacian | none | authors_variance
    patch_size: int = 8  # pixels (at the refinement resolution) per side of a mask patch
    tau_mode: str = "quantile"  # quantile: tau is a quantile of the patch scores; absolute: a score
    tau: float = 0.3
    min_mask_fraction: float = 0.05  # a mask keeping fewer pixels than this falls back to the full image
    min_alpha: float = 0.5  # pixels whose initial render has lower alpha are ignored (0: keep all)
    # Standardise query and render per channel (mean, std over the masked pixels) before the L1,
    # so an exposure / white-balance change between the query and the map does not bias the pose.
    normalize_photometry: bool = True
    # authors_variance: 10x10 blocks, var(3x3 Laplacian) * 255^2 >= threshold; dropped when >= drop_ratio pass
    authors_grid: int = 10
    authors_threshold: float = 0.02
    authors_drop_ratio: float = 0.5
    pyramid_levels: int = 1  # coarse-to-fine levels, each halving the resolution; iterations split evenly
    early_stopping: bool = False
    patience: int = 50  # iterations without an improvement of at least min_delta (relative)
    min_delta: float = 1e-4
