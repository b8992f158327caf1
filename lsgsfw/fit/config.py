"""Config schema of ``lsgsfw fit`` (Hydra structured configs; conf/fit.yaml composes them).

Learning rates, schedules and densification constants are those of the Inria 3DGS trainer and
gsplat (``MCMCStrategy`` / ``DefaultStrategy``); iteration counts are scaled down for a CPU.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from ..config_checks import choice


@dataclass
class InitConfig:
    """Where the first Gaussians come from."""

    # auto: the dataset's sparse points; without them points triangulated from the database photos
    # (triangulate.py), and random points when fewer than min_triangulated survive
    source: str = choice("auto", ("auto", "points", "triangulate", "random"))
    max_points: int = 50_000  # sparse (or triangulated) points beyond this are subsampled
    min_triangulated: int = 500
    num_random: int = 20_000  # random points in the database cameras' frusta (no sparse points)
    random_depth: list[float] = field(default_factory=lambda: [0.05, 2.0])  # depth range x scene extent
    knn: int = 3  # initial scale: mean distance to this many nearest neighbours ...
    scale: float = 1.0  # ... times this
    # initial opacity (gsplat's MCMC setting; Inria's 0.1 left the 320x240 stand-in at 13 dB for the
    # first 200 iterations: a Gaussian of a survey is in few views, so its opacity rises slowly)
    opacity: float = 0.5


@dataclass
class LearningRateConfig:
    """Adam learning rates per parameter (means: times the scene extent, decayed exponentially)."""

    means: float = 1.6e-4
    means_final: float = 1.6e-6
    sh_dc: float = 2.5e-3
    sh_rest: float = 1.25e-4  # sh_dc / 20
    opacities: float = 5e-2
    scales: float = 5e-3
    quats: float = 1e-3
    exposure: float = 1e-3


@dataclass
class DensifyConfig:
    """How the Gaussian count changes (strategy) and its cap."""

    # adc: on the 320x240 stand-in (benchmarks/fit.py, 1000 iterations, one core) 26.4 dB held-out
    # in 502 s of CPU, mcmc 24.6 dB in 441 s (both at the 100k cap)
    strategy: str = choice("adc", ("adc", "mcmc", "none"))
    max_gaussians: int = 100_000  # cap on the count (both strategies)
    # Inria / gsplat densify from 500 every 100 over 30k iterations; a CPU fit has ~1-2k
    start: int = 100  # first iteration that densifies
    stop_fraction: float = 0.8  # no densification after this share of the iterations
    every: int = 50  # iterations between densification steps
    # mcmc (Kheradmand et al. 2024): relocate dead Gaussians, grow by `growth`, perturb means
    growth: float = 0.25  # new Gaussians per step, as a share of the current count (gsplat: 0.05 per 100 of 25k)
    dead_opacity: float = 0.005  # below it a Gaussian is dead and relocated
    noise_lr: float = 5e5  # scale of the position noise (times the means' learning rate)
    opacity_reg: float = 0.01  # L1 on the opacities
    scale_reg: float = 0.01  # L1 on the scales
    # adc (Kerbl et al. 2023): clone / split by screen-space gradient, prune, opacity reset
    grad_threshold: float = 2e-4  # mean NDC-space gradient norm of the projected mean
    dense_fraction: float = 0.01  # split above, clone below this share of the scene extent
    prune_opacity: float = 0.005
    prune_large: float = 0.1  # after the first opacity reset, prune Gaussians wider than this x extent; 0: never
    opacity_reset_every: int = 3000  # 0: never


@dataclass
class FitOptions:
    """The optimisation: iterations, loss, SH ramp, exposure, checkpoints."""

    # 334 s of CPU on one core for 40 views at 320x240 (the stand-in of benchmarks/fit.py), 29.4 dB held out; 1200 (the
    # default before) gave 1.0-1.2 dB less held out on the 28-view small photo world, the same on the 10-view tiny one
    iterations: int = 3600
    sh_degree: int = choice(3, (0, 1, 2, 3))  # the map's final SH degree
    sh_degree_every: int = 400  # one more SH band every this many iterations
    ssim_weight: float = 0.2  # loss = (1 - w) L1 + w (1 - SSIM)
    # + w x the mean relative error of the rendered depth at the initial sparse / triangulated points
    # (sparse_depth.py); 0: off (also when the fit starts from random points)
    depth_weight: float = 0.0
    exposure: bool = False  # per-database-image affine colour correction (not applied to the map)
    background: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    checkpoint_every: int = 500
    log_every: int = 10  # loss / PSNR / count are recorded for the curves every this many iterations
    init: InitConfig = field(default_factory=InitConfig)
    lr: LearningRateConfig = field(default_factory=LearningRateConfig)
    densify: DensifyConfig = field(default_factory=DensifyConfig)


@dataclass
class FitAppConfig:
    """Top-level config of ``lsgsfw fit``."""

    dataset: Any = MISSING
    renderer: Any = MISSING
    fit: FitOptions = field(default_factory=FitOptions)
    output_dir: str = "${hydra:runtime.output_dir}"
    cache_dir: str = "${oc.env:LSGSFW_CACHE,${oc.env:HOME}/.cache/lsgsfw}"
    seed: int = 0
    progress: bool = True
    num_threads: int = 1  # torch intra-op threads; 0: torch's default


def store_fit_configs() -> None:
    """Store the ``lsgsfw fit`` schema in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="lsgsfw_fit_base", node=FitAppConfig)


__all__ = ["DensifyConfig", "FitAppConfig", "FitOptions", "InitConfig", "LearningRateConfig", "store_fit_configs"]
