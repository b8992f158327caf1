"""Does the map line up with the model? A few database views rendered at low resolution against
their photos, at load (``dataset.map_check``).

The map must be in the frame of the poses (the COLMAP model, the transforms.json matrices). A
trainer that re-centres or rescales the scene (gsplat's ``normalize_world_space``, nerfstudio's
re-centring) writes a map in another frame, and localization then fails silently on every query.

Each checked view is compared in grey at :data:`CHECK_LONG_SIDE` pixels, after the render's
brightness and contrast are matched to the photo's (least squares gain and offset), with the PSNR of
what remains. A blank render matched the same way scores ``-10 log10(var(photo))``; the map is
reported as not lining up when its median PSNR is less than :data:`MIN_GAIN_DB` above that, i.e.
when the renders explain less than a quarter of the photos' grey variance. Exposure differences do
not matter; a trained map seen from its own training views explains far more.
"""

from __future__ import annotations

import logging
import math
import statistics
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..types import View

log = logging.getLogger("lsgsfw")

NUM_CHECK_VIEWS = 3
CHECK_LONG_SIDE = 64  # pixels
#: 10 log10(1 / (1 - 0.25)): a render that explains a quarter of the photo's grey variance
MIN_GAIN_DB = 1.25
CHECK_RENDERER = "torch"  # built through the registry with its defaults; the core imports no plugin
GREY_WEIGHTS = (0.299, 0.587, 0.114)


@dataclass
class ViewMatch:
    """How one rendered database view matches its photo.

    Attributes:
        name: the view.
        psnr_db: PSNR (dB) of the brightness-matched grey render against the grey photo.
        blank_psnr_db: the same for a blank render (``-10 log10(var(photo))``).
    """

    name: str
    psnr_db: float
    blank_psnr_db: float

    @property
    def gain_db(self) -> float:
        return self.psnr_db - self.blank_psnr_db


def grey_small(image: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """``[height, width]`` float64 grey of an ``[H, W, 3]`` image, area-averaged down."""
    grey = image.double() @ torch.tensor(GREY_WEIGHTS, dtype=torch.float64)  # [H, W]
    if tuple(grey.shape) == (height, width):
        return grey
    return F.interpolate(grey[None, None], size=(height, width), mode="area")[0, 0]


def matched_psnr(render: torch.Tensor, photo: torch.Tensor) -> tuple[float, float]:
    """``(PSNR of the gain/offset-matched render, PSNR of a blank render)`` in dB, both ``[h, w]`` grey.

    The least-squares fit ``a·render + b`` leaves ``var(photo)·(1 − ρ²)`` (ρ: their correlation); a
    blank render leaves ``var(photo)``. A flat photo scores infinity for both.
    """
    photo_var = float(photo.var(unbiased=False))
    render_var = float(render.var(unbiased=False))
    if photo_var <= 1e-12:
        return math.inf, math.inf
    if render_var <= 1e-12:
        rho2 = 0.0
    else:
        covariance = float(((render - render.mean()) * (photo - photo.mean())).mean())
        rho2 = min(covariance * covariance / (photo_var * render_var), 1.0)
    residual = max(photo_var * (1.0 - rho2), 1e-12)
    return -10.0 * math.log10(residual), -10.0 * math.log10(photo_var)


def check_views(database: list[View], count: int = NUM_CHECK_VIEWS) -> list[View]:
    """``count`` database views spread evenly over the list (all of them when there are fewer)."""
    if len(database) <= count:
        return list(database)
    step = (len(database) - 1) / (count - 1) if count > 1 else 0
    return [database[round(i * step)] for i in range(count)]


def match_views(scene, views: list[View], renderer) -> list[ViewMatch]:
    """One :class:`ViewMatch` per view whose photo can be read (an unreadable one is left to the
    database check of the run, which names it)."""
    matches = []
    for view in views:
        try:
            photo = view.load_image()
        except (OSError, ValueError):
            continue
        camera = view.camera
        scale = min(1.0, CHECK_LONG_SIDE / max(camera.width, camera.height))
        small = camera.scaled(scale)
        with torch.no_grad():
            rgb = renderer.render(scene, small, view.cam_from_world.to(scene.dtype)).rgb.clamp(0, 1)
        psnr, blank = matched_psnr(grey_small(rgb, small.width, small.height), grey_small(photo, small.width, small.height))
        matches.append(ViewMatch(view.name, psnr, blank))
    return matches


def misalignment_message(matches: list[ViewMatch], map_path, model: str) -> str | None:
    """The warning for ``matches`` when the map does not line up, else None."""
    if not matches or statistics.median(m.gain_db for m in matches) >= MIN_GAIN_DB:
        return None
    psnr = statistics.median(m.psnr_db for m in matches)
    blank = statistics.median(m.blank_psnr_db for m in matches)
    return (
        f"the map {map_path} does not line up with {model}: {len(matches)} database views rendered from it "
        f"match their photos at a median PSNR of {psnr:.1f} dB (grey, brightness matched), no better than a "
        f"blank image ({blank:.1f} dB). The map must be in the frame of the model's poses: a trainer that "
        f"re-centres or rescales the scene (gsplat normalize_world_space, nerfstudio) moves it. "
        f"dataset.map_check=false turns this check off"
    )


def _check_renderer():
    """The renderer of the check, built through the registry; None when it is not available."""
    from ..plugin import get_registry  # not at import time: the registry imports the data package
    from ..plugin.registry import StageNotAvailableError, UnknownComponentError

    registry = get_registry()
    try:
        return registry.create("renderer", registry.default_config("renderer", CHECK_RENDERER))
    except (UnknownComponentError, StageNotAvailableError) as error:
        log.info("map check skipped: renderer %r is not available (%s)", CHECK_RENDERER, error)
        return None


def check_map_alignment(dataset, model: str = "the model") -> list[ViewMatch]:
    """Render a few database views of ``dataset`` and log a warning, naming the PSNR, when its map
    does not line up with their photos; returns the matches (empty when nothing could be checked)."""
    renderer = _check_renderer()
    if renderer is None or not dataset.database:
        return []
    matches = match_views(dataset.load_scene(), check_views(dataset.database), renderer)
    message = misalignment_message(matches, dataset.map_path, model)
    if message is not None:
        log.warning(message)
    return matches


__all__ = ["check_map_alignment", "matched_psnr", "misalignment_message", "ViewMatch", "check_views", "MIN_GAIN_DB"]
