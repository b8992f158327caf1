"""The map's colours and opacities fitted to the nearest database photos before Phase 3.

A map's colour errors (per-Gaussian colour noise, Gaussians that are missing or too faint, floaters)
bias the photometric loss's minimum; on near-planar ground, along the tilt / lateral-shift valley,
by about the survey threshold of 0.1 deg even when the refinement starts at the true pose. The
database photos nearest to the query were taken at known poses of the same surfaces: a few Adam
steps on the spherical harmonics and opacity logits of a copy of the map, L1 of the render at each
photo's pose against that photo, move the map's colours toward the scene's where the query looks.
Geometry (means, scales, rotations) stays fixed, so the map cannot follow a photo by moving, and the
copy is used for this refinement only. The steps render and update only the Gaussians that may reach
one of the photos (:func:`lsgsfw.view_culling.seen_part`; the same renders), so their cost follows the
part of the map the photos see, not the map's size.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Sequence

import torch

from lsgsfw.interfaces import Renderer
from lsgsfw.types import GaussianScene
from lsgsfw.view_culling import seen_part

from .reference_photos import ReferencePhoto

OPACITY_CLAMP = 1e-4  # opacities are clamped into [c, 1 - c] before the logit, which keeps it finite


def adapt_map(scene: GaussianScene, renderer: Renderer, photos: Sequence[ReferencePhoto], iterations: int,
              sh_lr: float, opacity_lr: float, check_step: int = 0, min_gain: float = 0.0,
              photos_per_step: int = 0) -> tuple[GaussianScene, dict[str, Any]]:
    """A copy of ``scene`` whose ``sh`` ``[N, K, 3]`` and ``opacities`` ``[N]`` took ``iterations`` Adam
    steps on the mean over ``photos`` of the L1 between each photo ``[h, w, 3]`` and the render at its
    pose. Returns the copy and what happened: the first and last loss, the steps taken and, where it
    stopped early, ``stop`` (why). A non-finite loss or gradient, or a renderer without Gaussian
    gradients, returns the map itself: the refinement goes on against the map as it is.

    ``check_step`` > 0: where the loss after that many steps has not fallen by at least ``min_gain``
    (a share of the first loss), the map already reproduces the photos about as well as its colours
    can, and the steps would only fit the few photos' noise: the map itself comes back (``kept_map``).

    ``photos_per_step`` > 0: each step renders only that many of the photos, taken in turn (step ``s``
    the photos ``s k .. s k + k - 1`` modulo their count), as a trainer takes one view per step; the
    losses compared by the check and reported are then the mean over the photos of each one's first
    and latest loss. 0: every photo at every step (the two readings agree)."""
    info: dict[str, Any] = {"steps": 0}
    if iterations <= 0 or not photos:
        return scene, info
    seen = seen_part(scene, [(photo.camera, photo.cam_from_world) for photo in photos])
    part = scene if seen.shape[0] == scene.means.shape[0] else scene.subset(seen)
    info["gaussians"] = int(seen.shape[0])
    sh = part.sh.detach().clone().requires_grad_(True)
    clamped = part.opacities.detach().clamp(OPACITY_CLAMP, 1.0 - OPACITY_CLAMP)
    opacity_logits = torch.logit(clamped).requires_grad_(True)
    optimizer = torch.optim.Adam([{"params": [sh], "lr": sh_lr}, {"params": [opacity_logits], "lr": opacity_lr}])
    per_step = len(photos) if photos_per_step <= 0 else min(photos_per_step, len(photos))
    first: dict[int, float] = {}  # each photo's first and latest loss
    latest: dict[int, float] = {}
    for step in range(iterations):
        candidate = replace(part, sh=sh, opacities=torch.sigmoid(opacity_logits))
        optimizer.zero_grad(set_to_none=True)
        chosen = [(step * per_step + i) % len(photos) for i in range(per_step)]
        losses = torch.stack([photo_l1(candidate, renderer, photos[i]) for i in chosen])
        loss = losses.mean()
        if not math.isfinite(float(loss.detach())):
            return scene, {**info, "stop": f"non-finite loss at step {step}: the map as it is"}
        if not loss.requires_grad:  # a renderer without Gaussian gradients (the interface asks for them, not all give them)
            return scene, {**info, "stop": "the renderer gives no gradient for the Gaussians' colours or opacities"}
        for i, value in zip(chosen, losses.detach().tolist()):
            first.setdefault(i, value)
            latest[i] = value
        info["first_loss"] = sum(first.values()) / len(first)
        value = info["last_loss"] = sum(latest.values()) / len(latest)
        if check_step and step == check_step and value >= (1.0 - min_gain) * info["first_loss"]:
            info.update(kept_map=True, stop=f"the photos' loss fell by {1.0 - value / info['first_loss']:.1%} in {step} steps "
                                            f"(less than {min_gain:.0%}): the map as it is")
            return scene, info
        loss.backward()
        if not all(bool(torch.isfinite(p.grad).all()) for p in (sh, opacity_logits) if p.grad is not None):
            return scene, {**info, "stop": f"non-finite gradient at step {step}: the map as it is"}
        optimizer.step()
        info["steps"] = step + 1
    # the parameters after the last step (never rendered here) are the copy's
    return _with_part(scene, seen, sh.detach(), torch.sigmoid(opacity_logits).detach()), info


def _with_part(scene: GaussianScene, seen: torch.Tensor, sh: torch.Tensor, opacities: torch.Tensor) -> GaussianScene:
    """A copy of ``scene`` whose Gaussians ``seen`` ``[M]`` (indices) take ``sh`` ``[M, K, 3]`` and ``opacities`` ``[M]``."""
    if seen.shape[0] == scene.means.shape[0]:
        return replace(scene, sh=sh, opacities=opacities)
    full_sh, full_opacities = scene.sh.detach().clone(), scene.opacities.detach().clone()
    full_sh[seen], full_opacities[seen] = sh.to(full_sh.dtype), opacities.to(full_opacities.dtype)
    return replace(scene, sh=full_sh, opacities=full_opacities)


def photo_l1(scene: GaussianScene, renderer: Renderer, photo: ReferencePhoto) -> torch.Tensor:
    """Mean |render - photo| over the pixels and channels of the render of ``scene`` at the photo's pose (scalar)."""
    out = renderer.render(scene, photo.camera, photo.cam_from_world.to(scene.dtype))
    return (out.rgb - photo.image.to(out.rgb.dtype)).abs().mean()
