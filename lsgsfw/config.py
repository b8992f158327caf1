"""Structured-config schemas (Hydra) of the framework itself: the run, the pipeline, datasets.

Stage options (renderer, retriever, relpose, searcher, refiner) get their schemas from the plugins
that register them (see :mod:`lsgsfw.plugin.registry`); so do the datasets, whose schemas are
defined here (loaders in :mod:`lsgsfw.data`) and registered by the ``dataset_builtin`` plugin. The
rest is stored in Hydra's ConfigStore by :func:`store_framework_configs`; either way a typo in a
key or a wrong type fails at composition.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

from .config_checks import choice


def _synthetic_presets() -> list[str]:
    from .data.synthetic_uav.presets import PRESETS  # the presets live with the generator

    return sorted(PRESETS)


@dataclass
class QueryConfig:
    """Which queries of the dataset a run localizes."""

    shard: int = 0  # this run handles queries with index % num_shards == shard
    num_shards: int = 1
    limit: Optional[int] = None  # at most this many queries (after sharding), for quick runs
    names: list[str] = field(default_factory=list)  # only these query names (empty: all)
    retry_failed: bool = True  # a resumed run localizes queries that failed before again


@dataclass
class PipelineConfig:
    """Settings of the three-phase pipeline that are not owned by one stage."""

    phases: int = choice(3, (1, 2, 3))  # 1: retrieval only, 2: + relpose and search, 3: + refinement
    # where the map, the query images, the renderer and the refiner run (lsgsfw/devices.py): cuda
    # needs CUDA here and a renderer that runs on it (renderer=gsplat; renderer=torch is CPU only)
    device: str = choice("cpu", ("cpu", "cuda"))
    # torch intra-op threads per process. 1 by default: the hot path is many small ops, where
    # extra threads cost more than they give, and an oversubscribed machine makes spinning threads
    # 10-50x slower. Parallelise over queries/jobs instead (joblib launcher, sharding). 0: torch default.
    num_threads: int = 1
    # keep: glibc keeps freed memory for reuse instead of page-faulting it back in every render
    # (lsgsfw/runtime.py; ~25 % of a 160x120 forward+backward); default: the C library's behaviour
    allocator: str = choice("keep", ("keep", "default"))
    # morton: the map's Gaussians sorted along a Morton curve when loaded, so that those one view sees
    # lie close in memory (lsgsfw/map_order.py; a 1M-Gaussian map renders 1.4x faster here, a 100k one
    # ~1.05x); the poses do not change. file: as the PLY stores them
    map_order: str = choice("morton", ("morton", "file"))
    relpose_min_confidence: float = 0.2  # below this the reference rotation is kept
    # A query whose final pose has a lower confidence (lsgsfw/verification.py: structure NCC of the
    # map rendered there against the query) is flagged as believed failed in results and report.
    # 0.22: midway between the highest confidence of a wrong pose (0.186) and the lowest of a right one
    # (0.272, a photo-world query on another day) over the dev poses of both worlds, rounded down
    # (benchmarks/confidence_check.py; README, "Where the defaults differ")
    min_confidence: float = 0.22
    # The refined pose checked against the searcher's correspondences at the Phase-2 pose (searcher=pnp;
    # lsgsfw/pose_check.py): where their chi2 (6 dof) exceeds this, the pose is pulled back towards their
    # best pose until it does not. 16.8: the test's 1 % level. inf: off (the paper)
    refine_check_chi2: float = 16.8
    # Where the searcher matches the query for that check: at the refined pose (its correspondences then
    # come from the view the pose claims; a Phase 2 that was wrong does not pull back a refinement that
    # fixed it) or at the Phase-2 pose (before 2026-12-22). Dev seeds (benchmarks/refine_check_from_run.py):
    # Gaussian 138 = 138 of 140 within 0.1 deg / 0.2 m; photo fields_high median 0.201 -> 0.169 deg
    refine_check_at: str = choice("refined", ("refined", "search"))
    # A Phase-2 candidate whose search reports at least this confidence (SearchResult.diagnostics
    # ["confidence"]; searcher=pnp: inliers / 100) is taken without searching the remaining
    # candidates (retrieval puts the best-verified one first). inf: search every candidate.
    accept_search_confidence: float = 1.0
    # When no candidate gives a Phase-2 result from its render, search the real candidates once more
    # with their database photos, for a searcher that can use one (searcher=pnp): a render of a
    # degraded map can leave too few feature matches where the photo still has them. Queries that
    # succeed from the renders never reach the retry. Dev seeds 4 and 5 of survey_city_low (every second
    # query): 3 of 10 queries had no result from the renders; the retry localized all 3 (0.22-0.60 deg,
    # 0.16-0.40 m after Phase 3).
    retry_search_with_photo: bool = True
    # Database photos nearest to the Phase-2 pose (centre distance, optical axes within 20 deg) handed
    # to a refiner that takes them (refine(..., references=)). refiner=laplacian drops from its mask the
    # pixels where the map, rendered at the query's pose, disagrees most with them warped in through the
    # map's depth (refiner.reference_mask_share; chosen on the dev seeds of both worlds, README "Where the
    # defaults differ"); it can also compare the query with them (refiner.reference_weight, off).
    # 0: the paper's render-only Phase 3
    refine_photos: int = 3
    anchor_min_alpha: float = 0.5  # rendered pixels with lower alpha are not used for the anchor
    anchor_radius: int = 2  # the anchor depth averages a (2r+1)^2 neighbourhood


@dataclass
class EvalConfig:
    """Thresholds of the recall table: pairs (degrees, scene units)."""

    thresholds: list[list[float]] = field(default_factory=lambda: [[2.0, 20.0], [1.0, 10.0], [0.1, 0.2]])
    pass_threshold: list[float] = field(default_factory=lambda: [0.1, 0.2])
    num_split_images: int = 4  # diagonal split images written to the report
    # with ground truth, each phase's reprojection-equivalent error in pixels (one render of the map
    # at the true pose per query; lsgsfw/eval/reprojection.py)
    reprojection_error: bool = True


@dataclass
class DatasetConfig:
    """Common fields of every dataset option."""

    name: str = MISSING
    query_every: int = 3  # paper's split: names sorted, every third image is a query
    query_offset: int = 0  # which image of each group of `query_every` is the query
    # length unit of the poses, for reports and plots; null: what the dataset says (synthetic_uav:
    # m), else m. A COLMAP model has the scale of its reconstruction: set it when that is not metres
    unit: Optional[str] = None
    # false: a dataset without a map loads all the same (lsgsfw fit sets it: it makes the map)
    map_required: bool = True


@dataclass
class ColmapDatasetConfig(DatasetConfig):
    """A folder laid out as the paper's data: images/, sparse/0 (or sparse/), map.ply."""

    name: str = "colmap"
    root: str = MISSING
    map: Optional[str] = None  # overrides DIR/map.ply and DIR/point_cloud/iteration_*/point_cloud.ply
    images: str = "images"
    query_list: Optional[str] = None  # hloc query_list_with_intrinsics.txt: queries without poses
    # long side: larger photos are downscaled on load, K with them (hloc's resize_max). A CPU render costs
    # per pixel: a 12 MP photo would take an hour per query. 0 keeps the original size
    max_image_size: int = 1024
    # at load, render 3 database views at 64 px and warn (with the PSNR) when the map does not line
    # up with their photos: a map outside the model's frame (lsgsfw/data/map_check.py)
    map_check: bool = True


@dataclass
class SyntheticUAVConfig(DatasetConfig):
    """The built-in procedural UAV benchmark (generated into a cache on first use)."""

    name: str = "synthetic_uav"
    preset: str = choice("small", _synthetic_presets)  # tiny | small | large | ...
    # gaussian: photos and map drawn by the Gaussian renderer; photo: ray-cast photos of the same
    # layout and flight, the map fitted to them with lsgsfw fit (lsgsfw/data/photo_world/)
    world: str = choice("gaussian", ("gaussian", "photo"))
    map: Optional[str] = None  # this map instead of the world's (gaussian: its degraded map; photo: the fitted one)
    fit_iterations: Optional[int] = None  # world=photo: iterations of the fit (null: lsgsfw fit's default)
    seed: int = 0
    cache_dir: str = "${cache_dir}/synthetic_uav"
    # Optional overrides of preset parameters (null keeps the preset's value).
    num_gaussians: Optional[int] = None
    image_width: Optional[int] = None
    image_height: Optional[int] = None
    num_frames: Optional[int] = None
    pattern: Optional[str] = choice(None, ("lawnmower", "orbit"))
    altitude: Optional[float] = None  # metres above ground
    tilt_deg: Optional[float] = None  # 0: nadir
    surface_roughness: Optional[float] = None  # offsets off the surfaces, in Gaussian spacings (0: coplanar splats)


@dataclass
class TransformsJsonDatasetConfig(DatasetConfig):
    """A NeRF / instant-ngp / nerfstudio capture: ``transforms.json`` with its images, and a map."""

    name: str = "transforms_json"
    root: str = MISSING
    transforms: str = "transforms.json"  # relative to root; file_path entries are relative to its folder
    map: Optional[str] = None  # default: root/map.ply or root/point_cloud/iteration_*/point_cloud.ply
    max_image_size: int = 1024  # long side, as dataset=colmap's; 0 keeps the original size
    map_check: bool = True  # warn when the map does not line up with the frames' poses (as dataset=colmap)


@dataclass
class LocalizeConfig:
    """Top-level config of `lsgsfw localize`."""

    dataset: Any = MISSING
    renderer: Any = MISSING
    retriever: Any = MISSING
    relpose: Any = MISSING
    searcher: Any = MISSING
    refiner: Any = MISSING
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    query: QueryConfig = field(default_factory=QueryConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    experiment_name: str = "default"
    output_dir: str = "${hydra:runtime.output_dir}"
    cache_dir: str = "${oc.env:LSGSFW_CACHE,${oc.env:HOME}/.cache/lsgsfw}"
    seed: int = 0
    progress: bool = True


def store_framework_configs() -> None:
    """Store the framework's schemas in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    from .run_names import register_run_name_resolver

    register_run_name_resolver()  # conf/config.yaml names run folders with it
    cs = ConfigStore.instance()
    cs.store(name="lsgsfw_base", node=LocalizeConfig)
    # the dataset schemas are stored by the registry, as the dataset_builtin plugin adds them
