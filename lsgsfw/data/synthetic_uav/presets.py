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
    terrain_amplitude: float = 0.0  # hills: ground (and everything on it) raised by up to +- this
    terrain_wavelength: float = 150.0  # horizontal size of the hills

    # --- flight ---
    pattern: str = "lawnmower"  # lawnmower | orbit
    altitude: float = 45.0  # above ground
    tilt_deg: float = 15.0  # camera pitch away from nadir (0: nadir), towards the heading
    heading_deg: float = 90.0  # world direction (from +x towards +y) that is "up" in the images
    alternate_heading: bool = False  # lawnmower: the camera turns with the drone (odd strips +180 deg)
    odd_strip_tilt_deg: float = -1.0  # lawnmower: tilt of the odd strips (< 0: tilt_deg for all)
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
    # Queries from a second flight: every query frame turned about the vertical and raised.
    query_heading_offset_deg: float = 0.0
    query_altitude_offset: float = 0.0

    # --- split (the loader uses the same rule: names sorted, every `query_every`-th is a query) ---
    query_every: int = 3
    query_offset: int = 0

    # --- the ground-truth world ---
    # Each surface Gaussian sits this far off its surface along the normal (std, in units of the
    # Gaussian spacing: an attitude change moves the depths of neighbours apart in proportion to it).
    # Real surfaces are not exact planes; overlapping coplanar splats would composite in an order set
    # by the camera's attitude, shifting the rendered texture by a fraction of a pixel with the pose
    # (a shift no photo has, which any position noise in the map turns into a pose bias).
    surface_roughness: float = 0.1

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
    white_balance_std: float = 0.03  # log-std of the per-channel gains
    haze_max: float = 0.0  # "other day": up to this share of the image blended towards a bright haze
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
            (self.surface_roughness >= 0.0, "surface_roughness must be >= 0"),
            (self.position_noise >= 0.0, "position_noise must be >= 0"),
            (0.0 <= self.tilt_deg < 60.0, "tilt_deg must be in [0, 60)"),
            (self.odd_strip_tilt_deg < 60.0, "odd_strip_tilt_deg must be < 60"),
            (0.0 <= self.terrain_amplitude < 0.5 * self.altitude and self.terrain_wavelength > 0, "terrain_amplitude must be in [0, altitude / 2)"),
            (0.0 <= self.haze_max < 1.0 and self.white_balance_std >= 0.0, "haze_max must be in [0, 1), white_balance_std >= 0"),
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
        top_ray_deg = max(self.tilt_deg, self.odd_strip_tilt_deg) + 3 * self.tilt_jitter_deg + math.degrees(math.atan(0.5 * self.image_height / focal))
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


# --- the survey family: what real UAV surveys vary, beyond the one city of `small` -----------------
# Shared by every survey preset: a large survey map that a real reconstruction gets wrong in the
# usual ways (a quarter of the Gaussians missing, big blurred discs, floaters, colour jitter), and
# queries taken on another day with another camera pipeline.
_SURVEY = SyntheticUAVParams(
    num_gaussians=150_000,
    yaw_jitter_deg=10.0,
    tilt_jitter_deg=1.4,  # roll / pitch sigma 0.7 deg
    position_jitter=1.5,
    altitude_jitter=2.0,
    alternate_heading=True,
    drop_fraction=0.25,
    num_bad_regions=3,
    bad_region_radius=25.0,
    floater_fraction=0.013,
    colour_noise=0.04,
    exposure_min=0.6,
    exposure_max=1.5,
    white_balance_std=0.06,
    jpeg_quality_min=85,
    jpeg_quality_max=85,
)

SURVEY_PRESETS: dict[str, SyntheticUAVParams] = {
    # Gently hilly fields with sparse buildings; strips alternately nadir and 25 deg oblique.
    "survey_hills": _SURVEY.replace(
        altitude=90.0, terrain_amplitude=5.0, block_size=70.0, road_width=9.0, max_building_height=14.0,
        park_probability=0.6, parking_probability=0.15, trees_per_100m2=0.25, car_density=0.3,
        tilt_deg=0.0, odd_strip_tilt_deg=25.0, focal_px=300.0, num_strips=4, num_frames=36,
        frame_spacing=25.0, side_overlap=0.7,
    ),
    # A dense city flown low with a wide lens, nadir.
    "survey_city_low": _SURVEY.replace(
        altitude=40.0, tilt_deg=0.0, fov_deg=75.0, num_strips=3, num_frames=30, forward_overlap=0.75,
    ),
    # High-rises seen from high up with a narrower lens, forward-oblique.
    "survey_highrise": _SURVEY.replace(
        altitude=150.0, block_size=55.0, min_building_height=20.0, max_building_height=80.0, park_probability=0.1,
        parking_probability=0.1, tilt_deg=15.0, fov_deg=50.0, num_strips=3, num_frames=30, forward_overlap=0.75,
    ),
    # Flat fields from high altitude with a telephoto lens: little structure, little parallax.
    "survey_fields_high": _SURVEY.replace(
        altitude=130.0, block_size=90.0, road_width=8.0, max_building_height=10.0, park_probability=0.7,
        parking_probability=0.1, trees_per_100m2=0.15, tilt_deg=0.0, fov_deg=40.0, num_strips=3, num_frames=30,
        forward_overlap=0.75,
    ),
    # An orbit around a city, strongly oblique.
    "survey_orbit": _SURVEY.replace(pattern="orbit", altitude=70.0, tilt_deg=35.0, num_frames=30),
    # Queries from a second flight at another heading and altitude.
    "survey_second_flight": _SURVEY.replace(
        altitude=80.0, tilt_deg=10.0, num_strips=3, num_frames=30, forward_overlap=0.75,
        query_heading_offset_deg=40.0, query_altitude_offset=15.0,
    ),
    # VGA camera on another day: strong exposure, white balance and haze changes.
    "survey_vga_otherday": _SURVEY.replace(
        altitude=60.0, tilt_deg=10.0, fov_deg=70.0, image_width=640, image_height=480, num_strips=3, num_frames=24,
        forward_overlap=0.75, exposure_min=0.45, exposure_max=1.9, gamma_min=0.75, gamma_max=1.3,
        white_balance_std=0.12, haze_max=0.25,
    ),
}
PRESETS.update(SURVEY_PRESETS)

#: Seeds of the survey family. Defaults are chosen on the dev seeds; only the report seeds are
#: published, and no setting may be tuned on them.
DEV_SEEDS: tuple[int, ...] = (0, 3, 4, 5)  # 3 was added for the PnP keypoint setting (plugins/search_pnp/config.py), 4 and 5 when the dev set was easier than the report set
REPORT_SEEDS: tuple[int, ...] = (1, 2)


def preset_params(preset: str, **overrides: Any) -> SyntheticUAVParams:
    """The parameters of ``preset`` with ``overrides`` applied (None values are ignored)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown synthetic_uav preset {preset!r}; available: {sorted(PRESETS)}")
    return PRESETS[preset].replace(**{k: v for k, v in overrides.items() if v is not None})
