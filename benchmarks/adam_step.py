"""Benchmark: one Adam step of ``lsgsfw fit`` on a map's parameters, per implementation of torch's Adam.

    python benchmarks/adam_step.py [--gaussians 100000] [--sh-degree 3] [--repeats 30]

Times ``Adam.step()`` on the six tensors of a :class:`~lsgsfw.fit.params.GaussianParameters` with
random gradients, one torch thread: the plain per-tensor loop (``foreach=False``), the multi-tensor
version (``foreach=True``) and the fused kernel (``fused=True``, what
:func:`lsgsfw.fit.optim.fast_adam` takes where torch has it). Prints the machine, the command and
the median of ``--repeats`` steps (after 3 warm-up steps) with its ratio to the plain loop.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

from lsgsfw.fit.optim import ADAM_EPS
from lsgsfw.fit.params import NAMES

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import print_machine  # noqa: E402


def parameter_shapes(gaussians: int, sh_degree: int) -> dict[str, tuple[int, ...]]:
    """The shapes of the fit's parameter tensors (``GaussianParameters``) for a map of that size."""
    rest = (sh_degree + 1) ** 2 - 1
    return {"means": (gaussians, 3), "log_scales": (gaussians, 3), "quats": (gaussians, 4),
            "opacity_logits": (gaussians,), "sh_dc": (gaussians, 1, 3), "sh_rest": (gaussians, rest, 3)}


def time_steps(variant: dict, shapes: dict[str, tuple[int, ...]], repeats: int) -> float:
    """Median seconds of one ``step()`` of ``torch.optim.Adam(**variant)`` on tensors of ``shapes``."""
    generator = torch.Generator().manual_seed(0)
    params = [torch.randn(shapes[name], generator=generator).requires_grad_(True) for name in NAMES]
    adam = torch.optim.Adam([{"params": [p], "lr": 1e-3} for p in params], eps=ADAM_EPS, **variant)
    for p in params:
        p.grad = torch.randn(p.shape, generator=generator)
    seconds = []
    for step in range(repeats + 3):
        start = time.perf_counter()
        adam.step()
        if step >= 3:
            seconds.append(time.perf_counter() - start)
    return statistics.median(seconds)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--gaussians", type=int, default=100_000)
    parser.add_argument("--sh-degree", type=int, default=3, choices=(0, 1, 2, 3))
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    if args.gaussians < 1 or args.repeats < 1:
        parser.error("--gaussians and --repeats must be >= 1")
    torch.set_num_threads(1)
    print_machine()
    shapes = parameter_shapes(args.gaussians, args.sh_degree)
    variants = {"plain loop (foreach=False)": {"foreach": False}, "multi-tensor (foreach=True)": {"foreach": True},
                "fused (fused=True)": {"fused": True}}
    print(f"{args.gaussians} Gaussians, SH degree {args.sh_degree}, median of {args.repeats} steps")
    plain = None
    for name, variant in variants.items():
        try:
            seconds = time_steps(variant, shapes, args.repeats)
        except RuntimeError as error:  # fused=True refused on this build
            print(f"{name:30s} not available: {error}")
            continue
        plain = plain or seconds
        print(f"{name:30s} {1000 * seconds:8.2f} ms   {plain / seconds:5.1f}x the plain loop")
    return 0


if __name__ == "__main__":
    sys.exit(main())
