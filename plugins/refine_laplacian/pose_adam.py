"""Adam and its cosine learning-rate schedule for the refinement's few pose parameters.

The arithmetic of ``torch.optim.Adam`` (its single-tensor path, as on the CPU: no weight decay, no
amsgrad) and of ``torch.optim.lr_scheduler.CosineAnnealingLR`` (its recursive form), step for step,
so a refinement follows the library's trajectory (``tests/plugins/refine_laplacian/test_pose_adam.py``
compares them). Why not the library itself: building a process's first ``torch.optim`` optimizer
imports ``torch._dynamo``, 4-5 s on a 2-core machine, which every localization process would pay for
six numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class _Moments:
    exp_avg: torch.Tensor
    exp_avg_sq: torch.Tensor
    step: int = 0


class PoseAdam:
    """Adam (Kingma & Ba) on ``params``; ``lr`` may be changed between steps (the schedule does)."""

    def __init__(self, params: list[torch.Tensor], lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = list(params)
        self.lr = float(lr)
        self.betas = betas
        self.eps = eps
        self._moments = [_Moments(torch.zeros_like(p), torch.zeros_like(p)) for p in self.params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        beta1, beta2 = self.betas
        for p, moments in zip(self.params, self._moments):
            if p.grad is None:
                continue
            grad = p.grad
            moments.step += 1
            moments.exp_avg.lerp_(grad, 1 - beta1)
            moments.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            step = float(moments.step)
            step_size = self.lr / (1 - beta1**step)
            denom = (moments.exp_avg_sq.sqrt() / (1 - beta2**step) ** 0.5).add_(self.eps)
            p.addcdiv_(moments.exp_avg, denom, value=-step_size)


class CosineSchedule:
    """The learning rate of ``optimizer`` along a cosine from its initial value to ``eta_min`` over
    ``t_max`` steps (and back up after, periodically), updated by :meth:`step` after each Adam step."""

    def __init__(self, optimizer: PoseAdam, t_max: int, eta_min: float = 0.0) -> None:
        self.optimizer = optimizer
        self.base_lr = optimizer.lr
        self.t_max = int(t_max)
        self.eta_min = float(eta_min)
        self.epoch = 0

    def step(self) -> None:
        self.epoch += 1
        epoch, t_max, lr = self.epoch, self.t_max, self.optimizer.lr
        if (epoch - 1 - t_max) % (2 * t_max) == 0:  # at the trough: the recursion would divide by zero
            self.optimizer.lr = lr + (self.base_lr - self.eta_min) * (1 - math.cos(math.pi / t_max)) / 2
        else:
            ratio = (1 + math.cos(math.pi * epoch / t_max)) / (1 + math.cos(math.pi * (epoch - 1) / t_max))
            self.optimizer.lr = ratio * (lr - self.eta_min) + self.eta_min
