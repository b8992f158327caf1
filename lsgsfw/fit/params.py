"""The trainable Gaussians: raw (unactivated) leaf tensors, and the activated scene they give.

Adam works on the raw values, as the Inria trainer does: log scales, opacity logits, unnormalised
quaternions, SH split into the DC band and the rest (they get different learning rates).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..types import GaussianScene

#: names of the raw tensors, in the order of the optimizer's parameter groups
NAMES = ("means", "log_scales", "quats", "opacity_logits", "sh_dc", "sh_rest")


@dataclass
class GaussianParameters:
    """Raw parameters of ``N`` Gaussians (leaf tensors with ``requires_grad``).

    Attributes:
        means: ``[N, 3]``.
        log_scales: ``[N, 3]`` log of the standard deviations.
        quats: ``[N, 4]`` wxyz, normalised only when activated.
        opacity_logits: ``[N]``.
        sh_dc: ``[N, 1, 3]`` the degree-0 SH coefficient.
        sh_rest: ``[N, (d+1)^2 - 1, 3]`` the higher bands (``d`` the final degree).
    """

    means: torch.Tensor
    log_scales: torch.Tensor
    quats: torch.Tensor
    opacity_logits: torch.Tensor
    sh_dc: torch.Tensor
    sh_rest: torch.Tensor

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def tensors(self) -> dict[str, torch.Tensor]:
        return {name: getattr(self, name) for name in NAMES}

    def scene(self, sh_degree: int | None = None) -> GaussianScene:
        """The activated scene (differentiable), using the SH bands up to ``sh_degree`` (None: all)."""
        keep = self.sh_rest.shape[1] if sh_degree is None else min((sh_degree + 1) ** 2 - 1, self.sh_rest.shape[1])
        return GaussianScene(
            means=self.means,
            quats=torch.nn.functional.normalize(self.quats, dim=-1),
            scales=torch.exp(self.log_scales),
            opacities=torch.sigmoid(self.opacity_logits),
            sh=torch.cat([self.sh_dc, self.sh_rest[:, :keep]], dim=1),
        )

    def detached_scene(self) -> GaussianScene:
        with torch.no_grad():
            scene = self.scene()
        return GaussianScene(*(t.detach().clone() for t in (scene.means, scene.quats, scene.scales, scene.opacities, scene.sh)))

    @classmethod
    def from_scene(cls, scene: GaussianScene, sh_degree: int) -> "GaussianParameters":
        """Raw parameters of an activated scene, padded (zeros) or cut to ``sh_degree``."""
        num_coeffs = (sh_degree + 1) ** 2
        sh = scene.sh.float()
        if sh.shape[1] < num_coeffs:
            sh = torch.cat([sh, sh.new_zeros(len(scene), num_coeffs - sh.shape[1], 3)], dim=1)
        sh = sh[:, :num_coeffs]
        opacities = scene.opacities.float().clamp(1e-6, 1 - 1e-6)
        return cls.from_tensors(
            means=scene.means.float(),
            log_scales=scene.scales.float().clamp_min(1e-12).log(),
            quats=scene.quats.float(),
            opacity_logits=torch.logit(opacities),
            sh_dc=sh[:, :1],
            sh_rest=sh[:, 1:],
        )

    @classmethod
    def from_tensors(cls, **tensors: torch.Tensor) -> "GaussianParameters":
        """Parameters from raw tensors (copied into new leaves that require gradients)."""
        return cls(**{name: tensors[name].detach().clone().contiguous().requires_grad_(True) for name in NAMES})


def is_finite(params: GaussianParameters) -> bool:
    """Every raw value is finite."""
    return all(bool(torch.isfinite(t).all()) for t in params.tensors().values())


__all__ = ["GaussianParameters", "NAMES", "is_finite"]
