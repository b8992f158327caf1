"""The optimisation loop of ``lsgsfw fit``: one database view per iteration, through any Renderer.

Per iteration ``t`` (1-based, as the Inria trainer counts): pick the view (a fresh permutation of
the database views every epoch, drawn from the seed and the epoch number, so the order needs no
saved state), render the Gaussians with the SH bands reached by ``t``, take L1 + w D-SSIM (plus the
densifier's regularisation), step Adam, densify. The state that the next iteration depends on
is :meth:`Trainer.state_dict`; a trainer built from the same inputs and loaded with it continues
exactly as the original would have.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import torch

from ..interfaces import Renderer
from ..types import View
from .densify_adc import AdaptiveDensityControl
from .densify_mcmc import MCMCDensifier
from .exposure import ExposureCompensation
from .losses import photometric_loss, psnr
from .optim import GaussianOptimizer
from .params import NAMES, GaussianParameters, is_finite
from .sparse_depth import SparseDepth


class NonFiniteTraining(RuntimeError):
    """The loss or a parameter became NaN/inf at ``iteration`` (``what`` says which)."""

    def __init__(self, iteration: int, what: str) -> None:
        super().__init__(f"non-finite {what} at iteration {iteration}")
        self.iteration, self.what = iteration, what


class NoGaussianGradients(RuntimeError):
    """The renderer gave the Gaussians no gradient: it cannot fit a map."""


@dataclass
class CurvePoint:
    iteration: int
    loss: float
    psnr: float
    num_gaussians: int
    seconds: float


@dataclass
class TrainerInputs:
    """What a fit trains on: database views with their loaded images, and the renderer."""

    views: list[View]
    images: list[torch.Tensor]  # [H, W, 3] float32 per view
    renderer: Renderer
    extent: float  # scene extent (scales the means' learning rate and densification sizes)
    seed: int = 0


@dataclass
class Trainer:
    """Fits ``params`` to ``inputs`` with ``options`` (a :class:`~lsgsfw.fit.config.FitOptions`)."""

    inputs: TrainerInputs
    options: object
    params: GaussianParameters
    iteration: int = 0  # iterations done
    curves: list[CurvePoint] = field(default_factory=list)
    seconds: float = 0.0  # training time so far (wall clock), over all resumes
    cpu_seconds: float = 0.0  # the process's CPU time in those iterations (one thread: the time of one core)
    densify_counts: dict = field(default_factory=dict)
    # [P, 3] world points whose depth the renders are held to (fit.depth_weight): the initial sparse or
    # triangulated points; None: no depth term
    depth_points: torch.Tensor | None = None

    def __post_init__(self) -> None:
        opts = self.options
        held_to_points = float(opts.depth_weight) > 0 and self.depth_points is not None
        self.sparse_depth = SparseDepth(self.depth_points, self.inputs.views) if held_to_points else None
        self.optimizer = GaussianOptimizer(self.params, opts.lr, self.inputs.extent, opts.iterations)
        generator = torch.Generator().manual_seed(self.inputs.seed + 1)
        strategy = opts.densify.strategy
        if strategy == "mcmc":
            self.densifier = MCMCDensifier(opts.densify, opts.iterations, generator)
        elif strategy == "adc":
            self.densifier = AdaptiveDensityControl(opts.densify, opts.iterations, self.inputs.extent, generator)
        else:
            self.densifier = None
        self.exposure = ExposureCompensation(len(self.inputs.views), opts.lr.exposure) if opts.exposure else None
        self.background = torch.tensor(list(opts.background), dtype=torch.float32)
        if self.background.shape != (3,):
            raise ValueError(f"fit.background must be 3 values, got {list(opts.background)}")

    # --- one iteration -------------------------------------------------------------------------

    def view_index(self, iteration: int) -> int:
        """The database view of ``iteration`` (1-based): a seeded permutation per epoch."""
        count = len(self.inputs.views)
        epoch, position = divmod(iteration - 1, count)
        order = torch.randperm(count, generator=torch.Generator().manual_seed(self.inputs.seed * 1_000_003 + epoch))
        return int(order[position])

    def active_sh_degree(self, iteration: int) -> int:
        every = max(int(self.options.sh_degree_every), 1)
        return min(int(self.options.sh_degree), (iteration - 1) // every)

    def step(self) -> tuple[float, float]:
        """Run iteration ``self.iteration + 1``; returns (loss, PSNR of the render)."""
        t = self.iteration + 1
        index = self.view_index(t)
        view, target = self.inputs.views[index], self.inputs.images[index]
        self.optimizer.set_iteration(t)
        out = self.inputs.renderer.render(self.params.scene(self.active_sh_degree(t)), view.camera, view.cam_from_world.float(), self.background)
        rgb = out.rgb if self.exposure is None else self.exposure.apply(out.rgb, index)
        loss = photometric_loss(rgb, target, float(self.options.ssim_weight))
        if self.sparse_depth is not None:
            loss = loss + float(self.options.depth_weight) * self.sparse_depth.loss(index, out.depth, out.alpha)
        if self.densifier is not None:
            loss = loss + self.densifier.regularisation(self.params)
        if not math.isfinite(float(loss.detach())):
            raise NonFiniteTraining(t, "loss")
        if not loss.requires_grad:
            raise NoGaussianGradients("the renderer's images do not depend on the Gaussian parameters")
        loss.backward()
        if self.params.means.grad is None and self.params.sh_dc.grad is None:
            raise NoGaussianGradients("the renderer gave the Gaussian parameters no gradient")
        if self.densifier is not None:
            self.densifier.after_backward(self.params, {"cam_from_world": view.cam_from_world, "camera": view.camera})
        self.optimizer.step()
        self.optimizer.zero_grad()
        if self.exposure is not None:
            self.exposure.step()
            self.exposure.zero_grad()
        if not is_finite(self.params):
            raise NonFiniteTraining(t, "Gaussian parameters")
        if self.densifier is not None:
            for key, value in self.densifier.after_step(t, self.optimizer).items():
                self.densify_counts[key] = self.densify_counts.get(key, 0) + value
        self.iteration = t
        return float(loss.detach()), psnr(rgb, target)

    # --- the loop ------------------------------------------------------------------------------

    def train(self, until: int | None = None, on_checkpoint: Callable[["Trainer"], None] | None = None,
              on_log: Callable[["Trainer", CurvePoint], None] | None = None) -> None:
        """Iterate up to ``until`` (default: all ``options.iterations``); ``on_checkpoint`` is called
        every ``checkpoint_every`` iterations and at the end, ``on_log`` with each curve point."""
        opts = self.options
        last = opts.iterations if until is None else min(until, opts.iterations)
        log_every, checkpoint_every = max(int(opts.log_every), 1), max(int(opts.checkpoint_every), 1)
        while self.iteration < last:
            start, cpu_start = time.perf_counter(), time.process_time()
            loss, image_psnr = self.step()
            self.seconds += time.perf_counter() - start
            self.cpu_seconds += time.process_time() - cpu_start
            if self.iteration % log_every == 0 or self.iteration == opts.iterations:
                point = CurvePoint(self.iteration, loss, image_psnr, len(self.params), round(self.seconds, 3))
                self.curves.append(point)
                if on_log is not None:
                    on_log(self, point)
            if on_checkpoint is not None and (self.iteration % checkpoint_every == 0 or self.iteration == last):
                on_checkpoint(self)

    # --- state ---------------------------------------------------------------------------------

    def state_dict(self) -> dict:
        return {
            "iteration": self.iteration,
            "params": {name: t.detach().clone() for name, t in self.params.tensors().items()},
            "optimizer": self.optimizer.state_dict(),
            "densifier": self.densifier.state_dict() if self.densifier is not None else None,
            "exposure": self.exposure.state_dict() if self.exposure is not None else None,
            "curves": [vars(p) for p in self.curves],
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            "densify_counts": dict(self.densify_counts),
            "depth_points": self.depth_points,
        }

    @classmethod
    def from_state(cls, inputs: TrainerInputs, options, state: dict) -> "Trainer":
        """The trainer of a checkpoint: the same as the one that wrote it."""
        params = GaussianParameters.from_tensors(**{name: state["params"][name] for name in NAMES})
        trainer = cls(inputs, options, params, iteration=int(state["iteration"]),
                      curves=[CurvePoint(**p) for p in state["curves"]], seconds=float(state["seconds"]),
                      cpu_seconds=float(state["cpu_seconds"]),
                      densify_counts=dict(state["densify_counts"]), depth_points=state.get("depth_points"))
        trainer.optimizer.load_state_dict(state["optimizer"])
        if trainer.densifier is not None and state["densifier"] is not None:
            trainer.densifier.load_state_dict(state["densifier"])
        if trainer.exposure is not None and state["exposure"] is not None:
            trainer.exposure.load_state_dict(state["exposure"])
        return trainer


__all__ = ["CurvePoint", "NoGaussianGradients", "NonFiniteTraining", "Trainer", "TrainerInputs"]
