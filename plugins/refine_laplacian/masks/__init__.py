"""Masks of the refinement loss, registered by name (``refiner/mask=<name>`` or ``refiner.mask=<name>``).

A new mask is one module (a config dataclass with ``name``, a :class:`~.base.PixelMask`) and one
``MASKS.add(Config, Mask)`` line; the refiner selects it by name, and the plugin stores every mask's
schema as an option of the nested config group ``refiner/mask``.
"""

from lsgsfw.plugin.variants import Variants

from .alpha_valid import AlphaValidMask, AlphaValidMaskConfig
from .authors_variance import AuthorsVarianceMask, AuthorsVarianceMaskConfig, authors_variance_mask
from .base import PixelMask, PixelWeights
from .full_image import FullImageMask, FullImageMaskConfig
from .laplacian import LaplacianMaskConfig, LaplacianPatchMask, laplacian_patch_mask

MASKS: Variants[PixelMask] = Variants("refiner.mask")
MASKS.add(LaplacianMaskConfig, LaplacianPatchMask)
MASKS.add(FullImageMaskConfig, FullImageMask)
MASKS.add(AuthorsVarianceMaskConfig, AuthorsVarianceMask)
MASKS.add(AlphaValidMaskConfig, AlphaValidMask)

__all__ = [
    "MASKS", "PixelMask", "PixelWeights", "LaplacianMaskConfig", "LaplacianPatchMask", "laplacian_patch_mask",
    "FullImageMaskConfig", "FullImageMask", "AuthorsVarianceMaskConfig", "AuthorsVarianceMask", "authors_variance_mask",
    "AlphaValidMaskConfig", "AlphaValidMask",
]
