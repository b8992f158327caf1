"""MCMC-style densification (Kheradmand et al., "3D Gaussian Splatting as Markov Chain Monte Carlo", 2024).

Every ``every`` iterations: *dead* Gaussians (opacity below ``dead_opacity``) are moved onto live
ones drawn with probability proportional to opacity, and ``growth`` x N new Gaussians are added the
same way, up to the cap. A Gaussian that receives ``n - 1`` copies has its opacity and scale
adjusted so that the ``n`` overlapping copies render like the original (the paper's eq. 9). After
every optimizer step the means get noise shaped by their covariance and gated by low opacity, and
the loss carries L1 terms on opacities and scales.

It needs nothing from the renderer but the gradients of the loss (no screen-space statistics).
In a short CPU fit it grows more slowly than adaptive density control, which is the default
(see ``DensifyConfig.strategy``).
"""

from __future__ import annotations

import math

import torch

from .optim import GaussianOptimizer
from .params import NAMES, GaussianParameters

MAX_COPIES = 51  # copies per source in one step (the binomial table's size; gsplat's n_max)
NOISE_GATE_K, NOISE_GATE_X0 = 100.0, 0.995  # noise only where 1 - opacity is near 1


def _binomials(n: int) -> torch.Tensor:
    """``[n, n]`` table of C(i, k)."""
    table = torch.zeros(n, n, dtype=torch.float64)
    for i in range(n):
        for k in range(i + 1):
            table[i, k] = math.comb(i, k)
    return table


_BINOMIALS = _binomials(MAX_COPIES)


def relocated_opacity_and_scale(opacities: torch.Tensor, scales: torch.Tensor, copies: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Opacity ``[M]`` and scales ``[M, 3]`` of each of ``copies [M]`` (>= 1) Gaussians that replace one
    of opacity ``opacities [M]`` and ``scales [M, 3]`` (eq. 9 of the MCMC paper)."""
    n = copies.clamp(1, MAX_COPIES).long()
    o = opacities.double()
    new_o = 1.0 - (1.0 - o) ** (1.0 / n.double())  # [M]
    # denominator: sum_{i=1..n} sum_{k=0..i-1} C(i-1, k) (-1)^k new_o^(k+1) / sqrt(k+1)
    k = torch.arange(MAX_COPIES, dtype=torch.float64)
    terms = (-1.0) ** k * new_o[:, None] ** (k + 1) / torch.sqrt(k + 1)  # [M, K]
    per_i = (_BINOMIALS[None] * terms[:, None, :]).sum(-1)  # [M, I]: row i holds sum_k C(i, k) ...
    use = torch.arange(MAX_COPIES)[None] < n[:, None]  # i - 1 in 0..n-1
    denom = (per_i * use).sum(-1)
    coeff = o / denom.clamp_min(1e-12)
    return new_o.to(opacities.dtype).clamp(1e-6, 1 - 1e-6), scales * coeff.to(scales.dtype)[:, None]


class MCMCDensifier:
    """Relocation, growth and position noise on ``params`` through ``optimizer`` (``cfg``: DensifyConfig)."""

    def __init__(self, cfg, iterations: int, generator: torch.Generator) -> None:
        self.cfg = cfg
        self.stop = int(cfg.stop_fraction * iterations)
        self.generator = generator

    def regularisation(self, params: GaussianParameters) -> torch.Tensor:
        """The loss terms that push unneeded Gaussians to vanish (and be relocated)."""
        return (self.cfg.opacity_reg * torch.sigmoid(params.opacity_logits).mean()
                + self.cfg.scale_reg * torch.exp(params.log_scales).mean())

    def after_backward(self, params: GaussianParameters, view_info: dict) -> None:
        """Nothing to accumulate: relocation needs no screen-space statistics."""

    def after_step(self, iteration: int, optimizer: GaussianOptimizer) -> dict[str, int]:
        """Densify at the scheduled iterations, then perturb the means; returns the step's counts."""
        counts: dict[str, int] = {}
        cfg = self.cfg
        if cfg.start <= iteration < self.stop and iteration % cfg.every == 0:
            counts["relocated"] = self.relocate(optimizer)
            counts["added"] = self.grow(optimizer)
        if iteration < self.stop:
            self.add_noise(optimizer, optimizer.means_lr(iteration))
        return counts

    def _sample_sources(self, opacities: torch.Tensor, count: int) -> torch.Tensor:
        """``count`` indices drawn with replacement, with probability proportional to ``opacities`` (zero: never)."""
        return torch.multinomial(opacities.double().clamp_min(0), count, replacement=True, generator=self.generator)

    def _copies_of(self, sources: torch.Tensor, optimizer: GaussianOptimizer) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Sources' unique indices, and the raw values that each copy (and the source itself) gets."""
        params = optimizer.params
        unique, times = sources.unique(return_counts=True)
        opacity = torch.sigmoid(params.opacity_logits.detach())
        scales = torch.exp(params.log_scales.detach())
        new_o, new_s = relocated_opacity_and_scale(opacity[unique], scales[unique], times + 1)
        per_unique = {"opacity_logits": torch.logit(new_o), "log_scales": new_s.clamp_min(1e-12).log()}
        return unique, per_unique

    def relocate(self, optimizer: GaussianOptimizer) -> int:
        params = optimizer.params
        opacity = torch.sigmoid(params.opacity_logits.detach())
        dead = torch.nonzero(opacity <= self.cfg.dead_opacity)[:, 0]
        live = opacity > self.cfg.dead_opacity
        if len(dead) == 0 or not bool(live.any()):
            return 0
        sources = self._sample_sources(torch.where(live, opacity, torch.zeros_like(opacity)), len(dead))
        unique, adjusted = self._copies_of(sources, optimizer)
        lookup = torch.empty(len(params), dtype=torch.long)
        lookup[unique] = torch.arange(len(unique))
        moved = {name: getattr(params, name).detach()[sources] for name in NAMES}
        for name, values in adjusted.items():
            moved[name] = values[lookup[sources]]
        optimizer.assign(unique, adjusted)  # the sources share their opacity with the copies
        optimizer.assign(dead, moved)
        return int(len(dead))

    def grow(self, optimizer: GaussianOptimizer) -> int:
        params = optimizer.params
        target = min(self.cfg.max_gaussians, int(math.floor((1.0 + self.cfg.growth) * len(params))))
        count = max(0, target - len(params))
        if count == 0:
            return 0
        opacity = torch.sigmoid(params.opacity_logits.detach())
        sources = self._sample_sources(opacity, count)
        unique, adjusted = self._copies_of(sources, optimizer)
        lookup = torch.empty(len(params), dtype=torch.long)
        lookup[unique] = torch.arange(len(unique))
        new = {name: getattr(params, name).detach()[sources] for name in NAMES}
        for name, values in adjusted.items():
            new[name] = values[lookup[sources]]
        optimizer.assign(unique, adjusted)
        optimizer.append(new)
        return count

    def add_noise(self, optimizer: GaussianOptimizer, means_lr: float) -> None:
        """means += Sigma (noise) gated by low opacity, scaled by ``noise_lr x means_lr``."""
        params = optimizer.params
        with torch.no_grad():
            opacity = torch.sigmoid(params.opacity_logits)
            gate = torch.sigmoid(NOISE_GATE_K * ((1.0 - opacity) - NOISE_GATE_X0))  # [N]
            rotation = _rotations(params.quats)  # [N, 3, 3]
            variance = torch.exp(2.0 * params.log_scales)  # [N, 3]
            covariance = rotation @ (variance[:, :, None] * rotation.transpose(1, 2))  # R S^2 R^T
            noise = torch.randn(len(params), 3, generator=self.generator) * (gate * self.cfg.noise_lr * means_lr)[:, None]
            params.means.add_((covariance @ noise[:, :, None])[..., 0])

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.generator.set_state(state["generator"])


def _rotations(quats: torch.Tensor) -> torch.Tensor:
    """``[N, 3, 3]`` rotation matrices of ``[N, 4]`` wxyz quaternions (normalised here)."""
    w, x, y, z = torch.nn.functional.normalize(quats, dim=-1).unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], -1).reshape(-1, 3, 3)


__all__ = ["MCMCDensifier", "relocated_opacity_and_scale"]
