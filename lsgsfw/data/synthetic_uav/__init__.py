"""Built-in procedural UAV benchmark (synthetic_uav dataset).

A city block made of Gaussians on textured surfaces, a UAV flight over it, a degraded copy of the
scene as the localizer's map, and photometrically changed query photos; written in the standard
colmap layout and cached (see :mod:`.loader`).
"""

from .generate import generate_synthetic_uav
from .loader import ensure_generated, load_synthetic_uav, params_from_config
from .presets import GENERATOR_VERSION, PRESETS, SyntheticUAVParams, preset_params

__all__ = [
    "generate_synthetic_uav", "load_synthetic_uav", "ensure_generated", "params_from_config",
    "GENERATOR_VERSION", "PRESETS", "SyntheticUAVParams", "preset_params",
]
