"""The photo world: the survey scenes ray-cast as textured geometry, not drawn by Gaussians.

The same layouts and flights as :mod:`lsgsfw.data.synthetic_uav` (``plan_city``, the flight plans,
the presets' parameters), rendered by a CPU ray caster (numpy): terrain heightfield, textured
roads, parks and parking lots, box buildings with facades and reflective glass, tree crowns,
cars, ponds with a Fresnel sky reflection, poles and wires; supersampled, with motion blur,
vignetting and sensor noise, the queries on "another day". The map is fitted to the database
photos with ``lsgsfw fit``. Modules: :mod:`.scene` (geometry), :mod:`.intersect` and
:mod:`.trace` (ray casting), :mod:`.materials`, :mod:`.shading`, :mod:`.camera`, :mod:`.render`,
:mod:`.generate`, :mod:`.map_source`, :mod:`.map_errors`, :mod:`.loader`.
"""

from .loader import ensure_photo_world, load_photo_world
from .params import PHOTO_WORLD_VERSION, PhotoWorldParams

__all__ = ["ensure_photo_world", "load_photo_world", "PHOTO_WORLD_VERSION", "PhotoWorldParams"]
