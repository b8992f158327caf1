"""Adam over the Gaussians' raw tensors, one parameter group per tensor, and the schedules.

Densification changes the number of Gaussians; :class:`GaussianOptimizer` swaps the tensors and
carries Adam's moments along (kept rows keep theirs, new or relocated rows start from zero), as the
Inria trainer and gsplat do.
"""

from __future__ import annotations

import math
from typing import Callable

import torch

from .params import NAMES, GaussianParameters

ADAM_EPS = 1e-15  # the Inria trainer's: the moments of tiny raw values stay meaningful


def exponential_lr(start: float, end: float, progress: float) -> float:
    """Log-linear interpolation from ``start`` (progress 0) to ``end`` (progress 1)."""
    p = min(max(progress, 0.0), 1.0)
    return math.exp((1 - p) * math.log(start) + p * math.log(end))


def fast_adam(groups: list[dict]) -> torch.optim.Adam:
    """Adam as one fused kernel per tensor where torch has one for these tensors (on the CPU since torch
    2.4), else the multi-tensor version; the same update as the plain loop up to rounding. One step on
    100k Gaussians of SH degree 3, one thread: 3.9 / 14.0 / 38.8 ms fused / multi-tensor / plain
    (``benchmarks/adam_step.py``)."""
    try:
        return torch.optim.Adam(groups, lr=0.0, eps=ADAM_EPS, fused=True)
    except RuntimeError:  # fused=True is refused for these tensors' device or dtype
        return torch.optim.Adam(groups, lr=0.0, eps=ADAM_EPS, foreach=True)


class GaussianOptimizer:
    """Adam on a :class:`GaussianParameters` with per-tensor learning rates (``lr`` config).

    ``extent`` scales the means' learning rate (positions are in scene units).
    """

    def __init__(self, params: GaussianParameters, lr, extent: float, iterations: int) -> None:
        self.params = params
        self.lr, self.extent, self.iterations = lr, extent, iterations
        rates = self.base_rates()
        groups = [{"params": [getattr(params, name)], "lr": rates[name], "name": name} for name in NAMES]
        self.adam = fast_adam(groups)

    def base_rates(self) -> dict[str, float]:
        lr = self.lr
        return {"means": lr.means * self.extent, "log_scales": lr.scales, "quats": lr.quats,
                "opacity_logits": lr.opacities, "sh_dc": lr.sh_dc, "sh_rest": lr.sh_rest}

    def means_lr(self, iteration: int) -> float:
        """The means' learning rate at ``iteration``: exponential decay over the run, times the extent."""
        return exponential_lr(self.lr.means, self.lr.means_final, iteration / max(self.iterations, 1)) * self.extent

    def set_iteration(self, iteration: int) -> None:
        for group in self.adam.param_groups:
            if group["name"] == "means":
                group["lr"] = self.means_lr(iteration)

    def zero_grad(self) -> None:
        self.adam.zero_grad(set_to_none=True)

    def step(self) -> None:
        self.adam.step()

    # --- changing the set of Gaussians -----------------------------------------------------------

    def _swap(self, name: str, make: Callable[[torch.Tensor, bool], torch.Tensor]) -> None:
        """Replace tensor ``name`` by ``make(old, is_param)``, applied to it and to its Adam moments."""
        group = next(g for g in self.adam.param_groups if g["name"] == name)
        old = group["params"][0]
        state = self.adam.state.pop(old, None)
        new = make(old.detach(), True).contiguous().requires_grad_(True)
        group["params"][0] = new
        if state:
            for key in ("exp_avg", "exp_avg_sq"):
                state[key] = make(state[key], False).contiguous()
            self.adam.state[new] = state
        setattr(self.params, name, new)

    def keep(self, mask: torch.Tensor) -> None:
        """Keep only the Gaussians where ``mask [N]`` is true."""
        for name in NAMES:
            self._swap(name, lambda t, _p: t[mask])

    def append(self, values: dict[str, torch.Tensor]) -> None:
        """Add Gaussians with raw ``values`` (one ``[M, ...]`` tensor per name); moments start at 0."""
        for name in NAMES:
            extra = values[name].to(getattr(self.params, name).dtype)
            self._swap(name, lambda t, is_param, extra=extra: torch.cat([t, extra if is_param else torch.zeros_like(extra)]))

    def assign(self, index: torch.Tensor, values: dict[str, torch.Tensor]) -> None:
        """Overwrite the Gaussians at ``index [M]`` with raw ``values`` (only the names given);
        their moments restart from 0."""
        for name, value in values.items():
            def make(t, is_param, value=value):
                out = t.clone()
                out[index] = value.to(t.dtype) if is_param else 0.0
                return out
            self._swap(name, make)

    def reset_moments(self, name: str) -> None:
        """Zero Adam's moments of one tensor (after its values were reset)."""
        group = next(g for g in self.adam.param_groups if g["name"] == name)
        state = self.adam.state.get(group["params"][0])
        if state:
            state["exp_avg"].zero_()
            state["exp_avg_sq"].zero_()

    def state_dict(self) -> dict:
        return self.adam.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.adam.load_state_dict(state)


__all__ = ["ADAM_EPS", "GaussianOptimizer", "exponential_lr"]
