"""Adaptive density control (Kerbl et al. 2023): clone, split and prune by screen-space gradient.

The Renderer interface returns images, not the projected means, so the screen-space gradient of
a mean is taken from its 3D gradient: with camera-frame position ``(x, y, z)`` the pixel is
``u = fx x / z + cx``, so ``dL/du = (dL/dx) z / fx`` (and ``v`` alike), the image-plane part of
``R dL/dX``. That drops the gradient that reaches the mean through its 2D covariance and its
depth, small next to the one through its pixel position. The norm is taken in NDC units
(x ``W/2``, ``H/2``) so that the Inria threshold 2e-4 applies. A Gaussian counts as seen in a view
when its mean's gradient is not zero.
"""

from __future__ import annotations

import math

import torch

from .densify_mcmc import _rotations
from .optim import GaussianOptimizer
from .params import NAMES, GaussianParameters

SPLIT_CHILDREN = 2
SPLIT_SCALE_DIVISOR = 1.6  # 0.8 x 2, the Inria trainer's
RESET_OPACITY = 0.01


class AdaptiveDensityControl:
    """Clone / split / prune / opacity reset on ``params`` through ``optimizer`` (``cfg``: DensifyConfig)."""

    def __init__(self, cfg, iterations: int, extent: float, generator: torch.Generator) -> None:
        self.cfg = cfg
        self.stop = int(cfg.stop_fraction * iterations)
        self.extent = extent
        self.generator = generator
        self.grad_sum = torch.zeros(0)
        self.seen = torch.zeros(0)

    def regularisation(self, params: GaussianParameters) -> torch.Tensor:
        return torch.zeros(())

    def _grow_accumulators(self, n: int) -> None:
        if len(self.grad_sum) != n:
            self.grad_sum = torch.zeros(n)
            self.seen = torch.zeros(n)

    def after_backward(self, params: GaussianParameters, view_info: dict) -> None:
        """Accumulate the screen-space gradient norm of each mean for the view just rendered."""
        grad = params.means.grad
        if grad is None:
            return
        self._grow_accumulators(len(params))
        pose, camera = view_info["cam_from_world"].float(), view_info["camera"]
        with torch.no_grad():
            in_camera = params.means @ pose[:3, :3].T + pose[:3, 3]  # [N, 3]
            grad_camera = grad @ pose[:3, :3].T  # R dL/dX, [N, 3]
            z = in_camera[:, 2].clamp_min(1e-6)
            du = grad_camera[:, 0] * z / camera.fx * (0.5 * camera.width)
            dv = grad_camera[:, 1] * z / camera.fy * (0.5 * camera.height)
            seen = (grad != 0).any(-1) & (in_camera[:, 2] > 0)
            self.grad_sum += torch.where(seen, torch.sqrt(du * du + dv * dv), torch.zeros_like(du))
            self.seen += seen.float()

    def after_step(self, iteration: int, optimizer: GaussianOptimizer) -> dict[str, int]:
        counts: dict[str, int] = {}
        cfg = self.cfg
        if iteration < self.stop and iteration >= cfg.start and iteration % cfg.every == 0:
            after_reset = cfg.opacity_reset_every > 0 and iteration > cfg.opacity_reset_every
            counts = self.densify_and_prune(optimizer, prune_large=after_reset and cfg.prune_large > 0)
        if cfg.opacity_reset_every > 0 and iteration < self.stop and iteration > 0 and iteration % cfg.opacity_reset_every == 0:
            self.reset_opacity(optimizer)
            counts["opacity_reset"] = 1
        return counts

    def densify_and_prune(self, optimizer: GaussianOptimizer, prune_large: bool) -> dict[str, int]:
        params = optimizer.params
        n = len(params)
        self._grow_accumulators(n)
        mean_grad = self.grad_sum / self.seen.clamp_min(1.0)
        candidates = mean_grad >= self.cfg.grad_threshold
        room = self.cfg.max_gaussians - n
        if int(candidates.sum()) > max(room, 0):  # the cap: densify the strongest gradients first
            candidates = torch.zeros_like(candidates)
            if room > 0:
                candidates[mean_grad.topk(room).indices] = True
        largest = torch.exp(params.log_scales.detach()).amax(-1)
        split = candidates & (largest > self.cfg.dense_fraction * self.extent)
        clone = candidates & ~split
        values = {name: getattr(params, name).detach() for name in NAMES}
        children = self._children(values, split)
        new = {name: torch.cat([values[name][clone], children[name]]) for name in NAMES}
        optimizer.append(new)
        keep = torch.ones(len(optimizer.params), dtype=torch.bool)
        keep[:n][split] = False  # the split parents go
        opacity = torch.sigmoid(optimizer.params.opacity_logits.detach())
        prune = opacity < self.cfg.prune_opacity
        if prune_large:
            prune |= torch.exp(optimizer.params.log_scales.detach()).amax(-1) > self.cfg.prune_large * self.extent
        keep &= ~prune
        optimizer.keep(keep)
        self.grad_sum = torch.zeros(len(optimizer.params))
        self.seen = torch.zeros(len(optimizer.params))
        return {"cloned": int(clone.sum()), "split": int(split.sum()), "pruned": int((~keep).sum()) - int(split.sum())}

    def _children(self, values: dict[str, torch.Tensor], split: torch.Tensor) -> dict[str, torch.Tensor]:
        """Raw values of the children of the ``split`` Gaussians: positions drawn from the parent's
        Gaussian, scales divided by 1.6, everything else copied."""
        scales = torch.exp(values["log_scales"][split])  # [S, 3]
        rotation = _rotations(values["quats"][split])  # [S, 3, 3]
        offsets = torch.randn(SPLIT_CHILDREN, len(scales), 3, generator=self.generator) * scales  # [C, S, 3]
        children = {name: values[name][split].repeat(SPLIT_CHILDREN, *([1] * (values[name].dim() - 1))) for name in NAMES}
        children["means"] = (values["means"][split][None] + (rotation[None] @ offsets[..., None])[..., 0]).reshape(-1, 3)
        children["log_scales"] = (scales / SPLIT_SCALE_DIVISOR).log().repeat(SPLIT_CHILDREN, 1)
        return children

    def reset_opacity(self, optimizer: GaussianOptimizer) -> None:
        params = optimizer.params
        with torch.no_grad():
            params.opacity_logits.clamp_(max=math.log(RESET_OPACITY / (1 - RESET_OPACITY)))
        optimizer.reset_moments("opacity_logits")

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state(), "grad_sum": self.grad_sum, "seen": self.seen}

    def load_state_dict(self, state: dict) -> None:
        self.generator.set_state(state["generator"])
        self.grad_sum, self.seen = state["grad_sum"], state["seen"]


__all__ = ["AdaptiveDensityControl"]
