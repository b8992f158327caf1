"""Config schema of the Phase-3 refiner (`refiner=laplacian`)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class LaplacianRefinerConfig:
    """Adam on a se(3) increment of cam_from_world with a Laplacian reliability mask (paper Sec. III-D)."""

    name: str = "laplacian"
    # 140 iterations, 60 at half and 80 at full resolution, by default (the paper: 200, split evenly
    # here; `experiment=paper`). Re-refining the 14 Phase-2 poses of a default run of synthetic
    # `small` (benchmarks/bench_phase3_from_run.py RUN --variant '' --variant
    # 'iterations=140,level_split=[3,4]'; the even split of 200 plateaus at half resolution after
    # about 60 iterations, and the full-resolution level converges within about 60): median
    # 0.0365 deg / 0.027 m against 0.0415 deg / 0.029 m, the same recall (85.7 % at (0.1 deg, 0.2 m)
    # in that re-run), 15.1 s against 19.0 s per query; 120 iterations (50 + 70) lost one more query.
    iterations: int = 140
    lr: float = 0.018  # Adam learning rate of both rotation (radians) and translation (units of depth_scale)
    cosine_annealing: bool = True  # lr follows a cosine from lr to lr_min over all iterations
    lr_min: float = 0.0
    # Query and camera are downscaled together before refinement. Full resolution with a 2-level
    # pyramid is the default: on the synthetic `small` benchmark (6 queries, 200 iterations) it gave
    # 100 % at (0.1 deg, 0.2 m) and 0.037 deg / 0.027 m median, against 33 % and 0.17 deg / 0.10 m at
    # scale 0.5 (1 level), and is cheaper than one full-resolution level (half the iterations at 1/4
    # of the pixels). Measured with `lsgsfw localize -m query.limit=6 refiner.refine_scale=0.5,1.0
    # refiner.pyramid_levels=1,2`.
    refine_scale: float = 1.0
    # Scale-aware translation: the translation increment is parametrised in units of the median
    # rendered depth at the initial pose, so one lr works for metres and arbitrary COLMAP units.
    translation_scale: str = "median_depth"  # median_depth | none
    # camera: the rotation increment turns the camera about its centre (the paper's update); scene:
    # about the point at the median depth on the optical axis (with translation_scale=none: at depth
    # 1). The last centimetres lie along the tilt / lateral-shift ambiguity (rotation error x depth
    # ~ translation error), which the scene pivot makes one parameter instead of two that must
    # cancel. Re-refining the 14 Phase-2 poses of a default run (benchmarks/bench_phase3_from_run.py
    # RUN --variant '' --variant rotation_pivot=scene): 92.9 % against 85.7 % at (0.1 deg, 0.2 m),
    # challenging subset 0.064 deg / 0.046 m against 0.078 deg / 0.070 m, 13.3 s against 14.6 s per
    # query, but the all-query median slightly worse (0.041 deg / 0.033 m against 0.038 / 0.029).
    rotation_pivot: str = "scene"
    # Reliability mask, computed once at the first iteration of each pyramid level. The paper's
    # default; on synthetic `small` it does not lower the challenging-subset median (5 queries):
    # laplacian 0.065 deg / 0.048 m, none 0.034 deg / 0.030 m (`lsgsfw localize -m
    # query.names='[frame_0021.jpg,frame_0030.jpg,frame_0033.jpg,frame_0036.jpg,frame_0039.jpg]'
    # refiner.mask=laplacian,none`), although it is better on 3 of the 5 queries (the median is
    # decided by the two it loses by ~5 cm). It drops most of the blurred ground and about half of
    # the floater pixels, but also intact flat surfaces (mean |Laplacian| measures texture, not
    # reconstruction quality). An oracle mask of the pixels the generator degraded does no better
    # (0.051 m): the remaining errors are 0.03-0.1 px of reprojection along the tilt / lateral-shift
    # ambiguity, and any change of the pixel set moves them by 1-5 cm per query; the perfect map
    # gives 0.023 m. In the image the mask does help: median reprojection displacement 0.070 px
    # against 0.079 px without (better on 4 of the 5), 0.045 against 0.058 px over all 14 queries
    # (Phase 3 alone from the Phase-2 poses). Details and commands: benchmarks/mask_ablation.py.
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
    pyramid_levels: int = 2  # coarse-to-fine levels, each halving the resolution
    # relative share of the iterations per level, coarse to fine (one weight per level; the finest
    # level takes the rounding remainder); empty: the even split
    level_split: list[float] = field(default_factory=lambda: [3.0, 4.0])
    # On by default with patience 30: on synthetic `small` (14 queries, 2 jobs in parallel) it kept
    # 100 % at (0.1 deg, 0.2 m) and the same medians (0.0394 deg / 0.0295 m) while cutting the median
    # refinement time from 22.5 s to 18.9 s (patience 15: 85.7 %, 14.8 s). `experiment=paper` turns it off.
    early_stopping: bool = True
    patience: int = 30  # iterations without an improvement of at least min_delta (relative)
    # last: only the finest pyramid level stops early; all: a coarse level that stalls for `patience`
    # iterations also hands over to the next level (its remaining iterations are not run). On
    # synthetic `small` with 3 levels `all` never triggered (the coarse losses keep improving by
    # more than min_delta), so `last` stays the default.
    early_stopping_levels: str = "last"
    min_delta: float = 1e-4
