"""Scores of a fitted map: PSNR and SSIM of the map rendered at views with known poses."""

from __future__ import annotations

import math
import statistics
from typing import Any

import torch

from ..interfaces import Renderer
from ..types import GaussianScene, View
from .losses import psnr, ssim


def score_views(scene: GaussianScene, renderer: Renderer, views: list[View], background: torch.Tensor,
                images: list[torch.Tensor] | None = None) -> list[dict[str, Any]]:
    """One ``{"name", "psnr", "ssim"}`` per view with a pose (views without one are skipped);
    ``images`` are the views' images when already loaded."""
    rows = []
    with torch.no_grad():
        for i, view in enumerate(views):
            if view.cam_from_world is None:
                continue
            target = images[i] if images is not None else view.load_image()
            rendered = renderer.render(scene, view.camera, view.cam_from_world.float(), background).rgb.clamp(0, 1)
            rows.append({"name": view.name, "psnr": round(psnr(rendered, target), 4), "ssim": round(float(ssim(rendered, target)), 5)})
    return rows


def mean_scores(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean PSNR / SSIM of :func:`score_views` rows (None for no rows); the PSNR of the mean MSE too."""
    if not rows:
        return {"count": 0, "psnr": None, "ssim": None, "psnr_of_mean_mse": None}
    finite = [r["psnr"] for r in rows if math.isfinite(r["psnr"])]
    mse = statistics.fmean(10 ** (-r["psnr"] / 10) for r in rows)
    return {
        "count": len(rows),
        "psnr": round(statistics.fmean(finite), 4) if finite else math.inf,
        "ssim": round(statistics.fmean(r["ssim"] for r in rows), 5),
        "psnr_of_mean_mse": round(-10 * math.log10(mse), 4) if mse > 0 else math.inf,
    }


__all__ = ["mean_scores", "score_views"]
