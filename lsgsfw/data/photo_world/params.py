"""Parameters of the photo world that the survey presets do not have (camera effects, extras).

The layout, flight and query photometry ranges come from :class:`SyntheticUAVParams` (the same
presets as the Gaussian world); :class:`PhotoWorldParams` adds what only a photo has. Both, with
:data:`PHOTO_WORLD_VERSION`, make the cache key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from ..synthetic_uav.presets import GENERATOR_VERSION, SyntheticUAVParams

# Bump whenever the rendered photos would change for the same parameters.
PHOTO_WORLD_VERSION = "2"


@dataclass(frozen=True)
class PhotoWorldParams:
    """Camera and world extras of the photo renderer. Lengths in metres, angles in degrees."""

    supersample: int = 2  # s x s rays per pixel (box filter)
    motion_blur_px: float = 0.6  # camera travel during the exposure, in pixels at the ground
    vignetting: float = 0.18  # corners darker by this share (cos^4-like radial falloff)
    read_noise: float = 0.006  # sensor noise std at black ...
    shot_noise: float = 0.012  # ... plus this times sqrt(intensity)
    # the query flight's "other day": sun moved, another sky, another white balance
    other_day_sun_azimuth_shift_deg: tuple[float, float] = (50.0, 130.0)  # |shift| range, sign random
    other_day_sun_elevation_deg: tuple[float, float] = (28.0, 65.0)
    other_day_ambient: tuple[float, float] = (0.3, 0.6)  # share of sky light (low: hard shadows)
    # extras the Gaussian layout has no surfels for
    pond_probability: float = 0.5  # a park block gets a pond
    pole_spacing: float = 32.0  # utility poles along north-south roads (0: none)
    pole_height: float = 9.0
    wire_radius: float = 0.015  # thinner than a pixel: only supersampling sees them
    # sparse SfM-like points written as COLMAP points3D
    points_stride_px: int = 6  # one point per stride x stride pixels of each database photo
    points_voxel: float = 0.4  # at most one point per voxel (SfM sees a surface point once)

    def validate(self) -> None:
        """Raise ValueError naming the parameter when a value cannot produce photos."""
        checks = [
            (1 <= self.supersample <= 4, "supersample must be in 1..4"),
            (0.0 <= self.motion_blur_px <= 3.0, "motion_blur_px must be in [0, 3]"),
            (0.0 <= self.vignetting < 1.0, "vignetting must be in [0, 1)"),
            (self.read_noise >= 0 and self.shot_noise >= 0, "noise levels must be >= 0"),
            (0.0 <= self.pond_probability <= 1.0, "pond_probability must be in [0, 1]"),
            (self.pole_spacing == 0 or self.pole_spacing >= 10.0, "pole_spacing must be 0 or >= 10 m"),
            (self.points_stride_px >= 1 and self.points_voxel > 0, "points_stride_px >= 1, points_voxel > 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(f"photo_world parameters: {message}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: parameters of the Gaussian world only: the photo world neither reads them nor changes with them
GAUSSIAN_WORLD_ONLY = ("surface_roughness",)


def photo_cache_hash(params: SyntheticUAVParams, photo: PhotoWorldParams) -> str:
    """12 hex digits identifying a photo world: layout parameters, photo parameters, both versions."""
    layout = {key: value for key, value in params.to_dict().items() if key not in GAUSSIAN_WORLD_ONLY}
    payload = json.dumps(
        {"params": layout, "photo": photo.to_dict(), "version": GENERATOR_VERSION, "photo_version": PHOTO_WORLD_VERSION},
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:12]
