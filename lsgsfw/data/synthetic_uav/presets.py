"""Parameters of the synthetic UAV benchmark and its presets (tiny, small, large).

:class:`SyntheticUAVParams` is everything the generator reads; its JSON form (plus
:data:`GENERATOR_VERSION`) is hashed into the cache key, so any change of a parameter or of the
generator produces a new dataset folder.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

# Bump whenever the generated data would change for the same parameters.
GENERATOR_VERSION = "3"


@dataclass(frozen=True)
class SyntheticUAVParams:
    """All parameters of one synthetic dataset. Lengths in metres, angles in degrees."""

    seed: int = 0

    # --- scene (city block) ---
    num_gaussians: int = 150_000  # about this many Gaussians in the ground-truth scene
    block_size: float = 46.0  # distance between parallel road centre lines
    road_width: float = 11.0  # two lanes each way plus shoulders
    sidewalk_width: float = 2.5
    min_building_height: float = 6.0
    max_building_height: float = 26.0  # kept below the flight altitude by the generator
    park_probability: float = 0.25  # a city block is a park ...
    parking_probability: float = 0.2  # ... or a parking lot; otherwise it holds buildings
    trees_per_100m2: float = 1.2  # in parks; streets get a tree every ~12 m
    car_density: float = 0.55  # occupied fraction of parking stalls
    sun_azimuth_deg: float = 135.0  # from +x towards +y
    sun_elevation_deg: float = 50.0
    wall_density: float = 0.7  # Gaussians per m^2 of wall relative to the ground (walls are seen obliquely)
    margin: float = 4.0  # ground beyond the flight's footprint

    # --- flight ---
    pattern: str = "lawnmower"  # lawnmower | orbit
    altitude: float = 45.0  # above ground
    tilt_deg: float = 15.0  # camera pitch away from nadir (0: nadir), towards the heading
    heading_deg: float = 90.0  # world direction (from +x towards +y) that is "up" in the images
    num_frames: int = 42
    num_strips: int = 3  # lawnmower strips (orbit: ignored)
    forward_overlap: float = 0.8  # between consecutive frames along a strip
    side_overlap: float = 0.6  # between neighbouring strips
    frame_spacing: float = 0.0  # metres along a strip; 0 derives it from forward_overlap
    orbit_radius: float = 0.0  # 0: 1.2 x altitude
    image_width: int = 320
    image_height: int = 240
    focal_px: float = 0.0  # 0 derives it from fov_deg
    fov_deg: float = 62.0  # horizontal field of view
    yaw_jitter_deg: float = 3.0
    tilt_jitter_deg: float = 1.5
    position_jitter: float = 0.6  # horizontal
    altitude_jitter: float = 1.0

    # --- split (the loader uses the same rule: names sorted, every `query_every`-th is a query) ---
    query_every: int = 3
    query_offset: int = 0

    # --- map degradation (what a real reconstruction gets wrong) ---
    drop_fraction: float = 0.05  # Gaussians missing everywhere
    num_bad_regions: int = 4  # poorly reconstructed discs on the ground
    bad_region_radius: float = 12.0
    bad_region_drop: float = 0.35  # extra Gaussians missing inside a bad region
    blur_scale_factor: float = 2.5  # scales inflated inside a bad region ...
    blur_opacity_factor: float = 0.6  # ... and opacities lowered
    blur_colour_mix: float = 0.6  # colours pulled towards the region's mean colour
    floater_fraction: float = 0.01  # extra Gaussians floating in the air (relative to the scene)
    colour_noise: float = 0.03  # per-Gaussian RGB noise (std)
    position_noise: float = 0.02  # per-Gaussian position noise (std, metres)

    # --- query photometry (a different flight on a different day, a different camera pipeline) ---
    exposure_min: float = 0.75
    exposure_max: float = 1.3
    gamma_min: float = 0.85
    gamma_max: float = 1.18
    sensor_noise: float = 0.015  # std of additive Gaussian noise
    jpeg_quality_min: int = 70
    jpeg_quality_max: int = 92
    challenging_fraction: float = 0.3  # of the queries: those that see most of the bad regions

    def replace(self, **changes: Any) -> "SyntheticUAVParams":
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown synthetic_uav parameter(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def cache_hash(self) -> str:
        """12 hex digits identifying these parameters and the generator version."""
        payload = json.dumps({"params": self.to_dict(), "version": GENERATOR_VERSION}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:12]

    def validate(self) -> None:
        """Raise ValueError naming the parameter when a value cannot produce a dataset."""
        checks = [
            (self.num_gaussians >= 1000, "num_gaussians must be >= 1000"),
            (self.num_frames >= 2 * self.query_every, "num_frames must leave database frames around the queries"),
            (self.pattern in ("lawnmower", "orbit"), f"pattern must be 'lawnmower' or 'orbit', got {self.pattern!r}"),
            (self.num_strips >= 1, "num_strips must be >= 1"),
            (0.0 <= self.tilt_deg < 60.0, "tilt_deg must be in [0, 60)"),
            (self.altitude > self.min_building_height + 5.0, "altitude must clear the buildings by > 5 m"),
            (0.0 < self.forward_overlap < 1.0 and 0.0 <= self.side_overlap < 1.0, "overlaps must be in [0, 1)"),
            (self.image_width >= 16 and self.image_height >= 16, "image size must be >= 16 px"),
            (self.query_every >= 2 and 0 <= self.query_offset < self.query_every, "query_offset must be in [0, query_every)"),
            (0.0 <= self.drop_fraction < 1.0 and 0.0 <= self.bad_region_drop < 1.0, "drop fractions must be in [0, 1)"),
            (0.0 <= self.challenging_fraction <= 1.0, "challenging_fraction must be in [0, 1]"),
            (self.exposure_min <= self.exposure_max and self.gamma_min <= self.gamma_max, "photometric ranges must be ordered"),
            (1 <= self.jpeg_quality_min <= self.jpeg_quality_max <= 100, "jpeg qualities must be ordered within 1..100"),
        ]
        focal = self.focal_px if self.focal_px > 0 else 0.5 * self.image_width / math.tan(math.radians(self.fov_deg) / 2)
        top_ray_deg = self.tilt_deg + 3 * self.tilt_jitter_deg + math.degrees(math.atan(0.5 * self.image_height / focal))
        checks.append((top_ray_deg < 80.0, f"tilt_deg {self.tilt_deg} with this field of view sees (nearly) the horizon; lower the tilt"))
        for ok, message in checks:
            if not ok:
                raise ValueError(f"synthetic_uav parameters: {message}")


PRESETS: dict[str, SyntheticUAVParams] = {
    # Generated in a few seconds: for tests.
    "tiny": SyntheticUAVParams(
        num_gaussians=15_000,
        altitude=35.0,
        max_building_height=18.0,
        num_frames=15,
        num_strips=2,
        forward_overlap=0.8,
        image_width=160,
        image_height=120,
        num_bad_regions=2,
        bad_region_radius=9.0,
        block_size=40.0,
    ),
    # The default demo: the whole localization runs in a few minutes on 2 cores.
    "small": SyntheticUAVParams(),
    # Scale tests: >= 1M Gaussians over a larger area.
    "large": SyntheticUAVParams(
        num_gaussians=1_100_000,
        altitude=60.0,
        max_building_height=40.0,
        num_frames=60,
        num_strips=4,
        image_width=640,
        image_height=480,
        num_bad_regions=10,
        bad_region_radius=15.0,
    ),
}


def preset_params(preset: str, **overrides: Any) -> SyntheticUAVParams:
    """The parameters of ``preset`` with ``overrides`` applied (None values are ignored)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown synthetic_uav preset {preset!r}; available: {sorted(PRESETS)}")
    return PRESETS[preset].replace(**{k: v for k, v in overrides.items() if v is not None})
