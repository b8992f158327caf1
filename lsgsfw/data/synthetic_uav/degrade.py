"""What goes wrong between the world and what the localizer gets.

* :func:`degrade_map`: the map is a degraded copy of the ground-truth scene, as a real 3DGS
  reconstruction would be: Gaussians missing everywhere, "bad regions" (poorly reconstructed
  discs: more Gaussians missing, scales inflated, opacities lowered, colours low-passed), floaters
  in the air (mostly above the bad regions), colour and position noise.
* :func:`photometric_variation`: a query photo is not a render: exposure, gamma, white balance
  and vignetting change, the sensor adds noise (JPEG compression is applied when it is written).
* :func:`flag_challenging`: the queries that see most of the bad regions (the paper's
  "challenging subset" for the mask ablation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from ...types import Camera, GaussianScene
from .city import LABEL_FLOATER, SH_C0, City
from .flight import ground_footprint
from .presets import SyntheticUAVParams


@dataclass
class DegradedMap:
    """The localizer's map and how it differs from the ground truth.

    Attributes:
        scene: the degraded map.
        labels: ``[M]`` LABEL_* of the map's Gaussians (floaters included).
        gt_badness: ``[N]`` in [0, 1] per ground-truth Gaussian: how strongly its bad region
            degraded it (0 outside all bad regions).
        gt_kept: ``[N]`` bool, the ground-truth Gaussian is in the map (``map_index`` gives where).
        region_centres: ``[R, 2]`` ground centres of the bad regions; ``region_radius`` metres.
    """

    scene: GaussianScene
    labels: np.ndarray
    gt_badness: np.ndarray
    gt_kept: np.ndarray
    region_centres: np.ndarray
    region_radius: float
    stats: dict = field(default_factory=dict)


def view_centres_on_ground(camera: Camera, cam_from_world: torch.Tensor, max_range: float) -> np.ndarray:
    """``[F, 2]`` where the optical axis of each pose meets the ground z = 0."""
    return ground_footprint(camera, cam_from_world, max_range).reshape(-1, 9, 2)[:, 4]


def place_bad_regions(
    params: SyntheticUAVParams, camera: Camera, query_poses: torch.Tensor, bounds: tuple[float, float, float, float], rng: np.random.Generator
) -> np.ndarray:
    """``[R, 2]`` centres of the bad regions: three quarters near the view centres of distinct random
    queries (so that some queries certainly look at them), the rest anywhere on the ground."""
    count = params.num_bad_regions
    if count <= 0:
        return np.zeros((0, 2))
    targets = view_centres_on_ground(camera, query_poses, 4 * params.altitude)
    near_queries = min(len(targets), math.ceil(0.75 * count))
    chosen = targets[rng.permutation(len(targets))[:near_queries]]
    chosen = chosen + rng.uniform(-0.35, 0.35, chosen.shape) * params.bad_region_radius
    x0, y0, x1, y1 = bounds
    anywhere = np.column_stack([rng.uniform(x0, x1, count - near_queries), rng.uniform(y0, y1, count - near_queries)])
    return np.concatenate([chosen, anywhere])


def region_badness(means: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """``[N]`` in [0, 1]: 1 - (d / radius)^2 for the horizontal distance d to the nearest centre."""
    if len(centres) == 0:
        return np.zeros(len(means))
    d2 = ((means[:, None, :2] - centres[None, :, :]) ** 2).sum(-1).min(1)  # [N]
    return np.clip(1.0 - d2 / (radius * radius), 0.0, 1.0)


def _low_pass_colours(means: np.ndarray, colours: np.ndarray, cell: float) -> np.ndarray:
    """``[N, 3]`` mean colour of each Gaussian's 3D grid cell of size ``cell``: a crude blur."""
    if len(means) == 0:
        return colours.copy()
    keys = np.floor(means / cell).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((inverse.max() + 1, 3))
    np.add.at(sums, inverse, colours)
    counts = np.bincount(inverse).astype(np.float64)
    return sums[inverse] / counts[inverse, None]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions ``[n, 4]``."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def degrade_map(city: City, params: SyntheticUAVParams, region_centres: np.ndarray, rng: np.random.Generator) -> DegradedMap:
    """The degraded copy of ``city.scene`` that the localizer gets as its map (see module doc)."""
    gt = city.scene
    means = gt.means.double().numpy().copy()  # [N, 3]
    quats = gt.quats.double().numpy().copy()
    scales = gt.scales.double().numpy().copy()
    opacities = gt.opacities.double().numpy().copy()
    colours = gt.sh[:, 0].double().numpy() * SH_C0 + 0.5  # [N, 3]
    n = len(means)

    badness = region_badness(means, region_centres, params.bad_region_radius)  # [N]
    bad = badness > 0
    # Blur: inflate scales (flat splats also get thicker), lower opacity, low-pass the colours,
    # tilt the splats off their surface a little.
    grow = 1.0 + (params.blur_scale_factor - 1.0) * badness
    scales[bad] *= grow[bad, None]
    scales[bad, 2] = np.maximum(scales[bad, 2], 0.25 * scales[bad, :2].min(1))
    opacities[bad] *= 1.0 - (1.0 - params.blur_opacity_factor) * badness[bad]
    blurred = _low_pass_colours(means[bad], colours[bad], max(4.0 * city.spacing, 1.5))
    mix = params.blur_colour_mix * badness[bad, None]
    colours[bad] = colours[bad] * (1.0 - mix) + blurred * mix
    wobble = rng.normal(0.0, 0.25, (int(bad.sum()), 3)) * badness[bad, None]
    half = np.linalg.norm(wobble, axis=1, keepdims=True) / 2
    delta = np.column_stack([np.cos(half[:, 0]), np.sinc(half[:, 0] / np.pi)[:, None] * wobble / 2])
    quats[bad] = _quat_mul(delta, quats[bad])

    # Everywhere: noise a reconstruction would have.
    colours = colours + rng.normal(0.0, params.colour_noise, colours.shape)
    means = means + rng.normal(0.0, params.position_noise, means.shape)

    drop_probability = params.drop_fraction + (1.0 - params.drop_fraction) * params.bad_region_drop * badness
    kept = rng.uniform(size=n) >= drop_probability

    floaters = _floaters(city, params, region_centres, colours, rng)
    num_floaters = len(floaters["means"])
    map_scene = GaussianScene(
        means=torch.from_numpy(np.concatenate([means[kept], floaters["means"]])),
        quats=torch.from_numpy(np.concatenate([quats[kept], floaters["quats"]])),
        scales=torch.from_numpy(np.concatenate([scales[kept], floaters["scales"]])),
        opacities=torch.from_numpy(np.clip(np.concatenate([opacities[kept], floaters["opacities"]]), 0.0, 1.0)),
        sh=torch.from_numpy((np.clip(np.concatenate([colours[kept], floaters["colours"]]), 0.0, 1.0) - 0.5) / SH_C0)[:, None, :],
    ).to(dtype=torch.float32)
    labels = np.concatenate([city.labels[kept], np.full(num_floaters, LABEL_FLOATER, dtype=np.uint8)])
    stats = {
        "gt_gaussians": n,
        "map_gaussians": len(map_scene),
        "dropped": int(n - kept.sum()),
        "in_bad_regions": int(bad.sum()),
        "floaters": num_floaters,
    }
    return DegradedMap(map_scene, labels, badness, kept, region_centres, params.bad_region_radius, stats)


def _floaters(city: City, params: SyntheticUAVParams, centres: np.ndarray, colours: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Blobs in the air: 70 % above the bad regions, the rest anywhere, below half the altitude."""
    count = int(round(params.floater_fraction * len(city.scene)))
    x0, y0, x1, y1 = city.layout.bounds
    in_regions = int(0.7 * count) if len(centres) else 0
    angle = rng.uniform(0, 2 * math.pi, in_regions)
    radius = params.bad_region_radius * np.sqrt(rng.uniform(size=in_regions))
    which = centres[rng.integers(len(centres), size=in_regions)] if in_regions else np.zeros((0, 2))
    xy = np.concatenate([which + np.column_stack([np.cos(angle), np.sin(angle)]) * radius[:, None], np.column_stack([rng.uniform(x0, x1, count - in_regions), rng.uniform(y0, y1, count - in_regions)])])
    z = rng.uniform(1.0, 0.5 * params.altitude, count)
    quats = rng.normal(size=(count, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    size = np.exp(rng.normal(math.log(max(0.35, 1.2 * city.spacing)), 0.5, (count, 1)))
    scales = size * rng.uniform(0.3, 1.0, (count, 3))
    source = colours[rng.integers(len(colours), size=count)]  # floaters take colours seen elsewhere
    return {
        "means": np.column_stack([xy, z]),
        "quats": quats,
        "scales": scales,
        "opacities": rng.uniform(0.15, 0.6, count),
        "colours": np.clip(source + rng.normal(0.0, 0.08, (count, 3)), 0.0, 1.0),
    }


@dataclass
class PhotometricChange:
    """What was done to one query image (kept in the dataset's metadata)."""

    exposure: float
    gamma: float
    white_balance: list[float]
    vignetting: float
    noise_std: float
    jpeg_quality: int


def photometric_variation(image: np.ndarray, params: SyntheticUAVParams, rng: np.random.Generator) -> tuple[np.ndarray, PhotometricChange]:
    """``[H, W, 3]`` float32 query image from a clean render ``[H, W, 3]`` in [0, 1] (JPEG comes later)."""
    h, w, _ = image.shape
    exposure = float(math.exp(rng.uniform(math.log(params.exposure_min), math.log(params.exposure_max))))
    gamma = float(rng.uniform(params.gamma_min, params.gamma_max))
    balance = np.exp(rng.normal(0.0, params.white_balance_std, 3))
    vignetting = float(rng.uniform(0.0, 0.25))
    ys, xs = np.meshgrid((np.arange(h) + 0.5) / h - 0.5, (np.arange(w) + 0.5) / w - 0.5, indexing="ij")
    falloff = 1.0 - vignetting * (xs * xs + ys * ys) / 0.5  # [H, W]; corners darker by `vignetting`
    out = np.clip(image * exposure * balance[None, None, :] * falloff[..., None], 0.0, 1.0) ** gamma
    if params.haze_max > 0:  # drawn only then, so that presets without haze keep their random stream
        haze = float(rng.uniform(0.0, params.haze_max))
        out = (1.0 - haze) * out + haze * np.array([0.78, 0.8, 0.84])
    out = out + rng.normal(0.0, params.sensor_noise, out.shape)
    quality = int(rng.integers(params.jpeg_quality_min, params.jpeg_quality_max + 1))
    change = PhotometricChange(exposure, gamma, balance.tolist(), vignetting, params.sensor_noise, quality)
    return np.clip(out, 0.0, 1.0).astype(np.float32), change


def flag_challenging(degraded_fractions: np.ndarray, fraction: float, min_degraded: float = 0.05) -> np.ndarray:
    """Boolean ``[Q]``: the ``ceil(fraction * Q)`` queries whose images show most bad-region
    pixels (``degraded_fractions`` ``[Q]`` in [0, 1]), among those showing at least ``min_degraded``."""
    count = math.ceil(fraction * len(degraded_fractions))
    order = np.argsort(-degraded_fractions, kind="stable")
    flags = np.zeros(len(degraded_fractions), dtype=bool)
    flags[order[:count]] = True
    return flags & (degraded_fractions >= min_degraded)
