"""Light: a sun with cast shadows, sky light, and Fresnel reflections on glass and water.

Radiance is scaled so that sunlit flat ground shows its albedo (as the Gaussian world bakes its
colours), then the camera (:mod:`.camera`) applies exposure and white balance. A :class:`Day` is
one lighting: the database flight has the presets' sun; the query flight gets "another day"
(sun moved, another sky and ambient share, another white balance and exposure).

Reflections trace one bounce against the terrain and the buildings within 150 m (what glass and
water mirror over the survey's distances); trees, cars and poles are left out of reflections, and reflected
surfaces are lit without shadows. Terrain does not shadow itself (gentle hills).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..synthetic_uav.noise import value_noise
from ..synthetic_uav.presets import SyntheticUAVParams
from . import materials as mat
from . import scene as sc
from . import trace
from .params import PhotoWorldParams


REFLECTION_REACH = 150.0  # metres: glass and water mirror buildings up to this far (beyond: terrain, sky)


@dataclass(frozen=True)
class Day:
    """Lighting and the camera's colour response for one flight (or one query photo)."""

    sun_azimuth_deg: float = 135.0  # from +x towards +y
    sun_elevation_deg: float = 50.0
    ambient: float = 0.42  # share of sky light in the irradiance of flat lit ground
    sun_colour: tuple[float, float, float] = (1.0, 0.98, 0.94)
    sky_zenith: tuple[float, float, float] = (0.32, 0.48, 0.78)
    sky_horizon: tuple[float, float, float] = (0.78, 0.84, 0.9)
    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gamma: float = 1.0  # the camera's response: out = in ** gamma
    haze: float = 0.0  # share blended towards the horizon colour
    extra: dict = field(default_factory=dict, compare=False)  # provenance (JPEG quality, ...)

    @property
    def sun(self) -> np.ndarray:
        """``[3]`` unit vector towards the sun."""
        az, el = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "extra"}
        return {**{k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}, **self.extra}


def database_day(params: SyntheticUAVParams) -> Day:
    """The database flight's lighting: the presets' sun, a neutral camera."""
    return Day(sun_azimuth_deg=params.sun_azimuth_deg, sun_elevation_deg=params.sun_elevation_deg)


def other_day(params: SyntheticUAVParams, photo: PhotoWorldParams, rng: np.random.Generator) -> Day:
    """The query flight's day: the sun moved in azimuth and elevation, another ambient share and sky."""
    lo, hi = photo.other_day_sun_azimuth_shift_deg
    shift = rng.uniform(lo, hi) * (1.0 if rng.uniform() < 0.5 else -1.0)
    tint = np.exp(rng.normal(0.0, 0.08, 3))
    return Day(
        sun_azimuth_deg=(params.sun_azimuth_deg + shift) % 360.0,
        sun_elevation_deg=float(rng.uniform(*photo.other_day_sun_elevation_deg)),
        ambient=float(rng.uniform(*photo.other_day_ambient)),
        sun_colour=tuple(np.clip(np.array([1.0, 0.95, 0.86]) * np.exp(rng.normal(0.0, 0.04, 3)), 0.5, 1.2).tolist()),
        sky_zenith=tuple(np.clip(np.array(Day.sky_zenith) * tint, 0.0, 1.0).tolist()),
        sky_horizon=tuple(np.clip(np.array(Day.sky_horizon) * tint, 0.0, 1.0).tolist()),
    )


def query_photo_day(day: Day, params: SyntheticUAVParams, rng: np.random.Generator) -> Day:
    """One query photo of ``day``: exposure, gamma, white balance and haze drawn from the preset's
    query photometry ranges (the same ranges as the Gaussian world's queries)."""
    exposure = math.exp(rng.uniform(math.log(params.exposure_min), math.log(params.exposure_max)))
    gamma = rng.uniform(params.gamma_min, params.gamma_max)
    balance = np.exp(rng.normal(0.0, params.white_balance_std, 3))
    haze = rng.uniform(0.0, params.haze_max) if params.haze_max > 0 else 0.0
    quality = int(rng.integers(params.jpeg_quality_min, params.jpeg_quality_max + 1))
    return replace(day, exposure=float(exposure), gamma=float(gamma), white_balance=tuple(balance.tolist()), haze=float(haze), extra={"jpeg_quality": quality})


def sky_radiance(day: Day, d: np.ndarray) -> np.ndarray:
    """``[n, 3]`` sky seen along directions ``d [n, 3]``: horizon-to-zenith gradient, sun glow and disc
    (the disc is much brighter than anything lit: its mirror image on water is a glint)."""
    unit = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    up = np.clip(unit[:, 2], 0.0, 1.0) ** 0.5
    sky = np.array(day.sky_horizon)[None] * (1.0 - up[:, None]) + np.array(day.sky_zenith)[None] * up[:, None]
    cos_sun = np.clip(unit @ day.sun, -1.0, 1.0)
    glow = 0.35 * np.exp((cos_sun - 1.0) / 0.03) + 30.0 * np.exp((cos_sun - 1.0) / 2e-4)
    below = unit[:, 2] < 0  # under the horizon (off the terrain's edge): a dull ground colour
    sky = sky + glow[:, None] * np.array(day.sun_colour)[None]
    return np.where(below[:, None], np.array(day.sky_horizon)[None] * 0.5, sky)


def diffuse_radiance(day: Day, surface: mat.Surface, lit: np.ndarray) -> np.ndarray:
    """``[n, 3]`` sky light (less on walls) plus sun where ``lit [n]``; lit flat ground shows its albedo."""
    sun = day.sun
    lambert = np.clip(surface.normal @ sun, 0.0, 1.0)
    lambert = np.where(surface.leafy, 0.5 + 0.5 * lambert, lambert)  # leaves scatter: no hard terminator
    sky_view = 0.7 + 0.3 * surface.normal[:, 2]
    norm = day.ambient + (1.0 - day.ambient) * sun[2]
    irradiance = (day.ambient * sky_view)[:, None] * np.array(day.sky_horizon)[None] / np.mean(day.sky_horizon)
    irradiance = irradiance + ((1.0 - day.ambient) * lambert * lit)[:, None] * np.array(day.sun_colour)[None]
    radiance = surface.albedo * irradiance / norm
    return np.where(surface.emissive[:, None], surface.albedo, radiance)


def _water_normal(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Ripples: the pond's normal tilted by a few degrees of smooth noise."""
    x, y = points[:, 0], points[:, 1]
    tilt = 0.06 * np.column_stack([value_noise(x, y, 0.7, 91) - 0.5, value_noise(x, y, 0.7, 92) - 0.5])
    out = normal.copy()
    out[:, :2] += tilt
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _reflected_radiance(scene: sc.PhotoScene, day: Day, points: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``[n, 3]`` what mirror rays from ``points`` along ``r`` see: terrain, buildings, else the sky."""
    bounds = trace.primitive_bounds(scene)
    buildings = np.flatnonzero(scene.boxes.role == sc.ROLE_BUILDING)
    lo, hi = bounds[trace.KIND_BOX]
    rays, prims = trace.grid_pairs(points, r, lo[buildings], hi[buildings], max_distance=REFLECTION_REACH)
    pairs = {trace.KIND_BOX: (rays, buildings[prims])}
    hits = trace.closest_hits(scene, points, r, pairs, t_min=0.05)
    out = sky_radiance(day, r)
    seen = hits.kind != trace.KIND_SKY
    if seen.any():
        sub = trace.Hits(hits.t[seen], hits.kind[seen], hits.prim[seen])
        surface = mat.surfaces(scene, sub, sub.points(points[seen], r[seen]), r[seen])
        out[seen] = diffuse_radiance(day, surface, np.ones(int(seen.sum()), dtype=bool))
    return out


def shade(scene: sc.PhotoScene, day: Day, hits: trace.Hits, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radiance ``[n, 3]`` of rays ``o, d [n, 3]`` with first hits ``hits``, and their semantic class ``[n]``."""
    radiance = sky_radiance(day, d)
    seen = np.flatnonzero(hits.kind != trace.KIND_SKY)
    semantic = np.full(len(o), mat.SKY, dtype=np.uint8)
    if len(seen) == 0:
        return radiance, semantic
    sub = trace.Hits(hits.t[seen], hits.kind[seen], hits.prim[seen])
    points = sub.points(o[seen], d[seen])
    surface = mat.surfaces(scene, sub, points, d[seen])
    semantic[seen] = surface.semantic
    lit = ~trace.occluded(scene, points + 0.02 * surface.normal, day.sun)
    colour = diffuse_radiance(day, surface, lit)
    shiny = np.flatnonzero(surface.f0 > 0)
    if len(shiny):
        n = surface.normal[shiny]
        water = surface.semantic[shiny] == mat.WATER
        n[water] = _water_normal(points[shiny][water], n[water])
        view = d[seen][shiny]
        view = view / np.linalg.norm(view, axis=1, keepdims=True)
        cos = np.clip(-(view * n).sum(1), 0.0, 1.0)
        fresnel = surface.f0[shiny] + (1.0 - surface.f0[shiny]) * (1.0 - cos) ** 5  # Schlick
        mirror = view + 2.0 * cos[:, None] * n
        reflected = _reflected_radiance(scene, day, points[shiny] + 0.03 * n, mirror)
        colour[shiny] = (1.0 - fresnel[:, None]) * colour[shiny] + fresnel[:, None] * reflected
    radiance[seen] = colour
    return radiance, semantic
