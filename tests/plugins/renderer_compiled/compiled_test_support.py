"""Shared helpers of the renderer_compiled tests: the hard scenes of the renderer_torch tests,
the reference oracle with a renderer's options, and image / gradient comparisons."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "renderer_torch"))
from renderer_torch_scenes import (  # noqa: E402,F401
    assert_gaussian_gradient_matches_finite_differences, edge_case_camera, edge_case_scene, make_weights,
    saturated_edge_case_scene, weighted_loss,
)

from lsgsfw.geometry import apply_increment, look_at  # noqa: E402
from lsgsfw.testing import random_scene  # noqa: E402
from lsgsfw.types import Camera  # noqa: E402
from lsgsfw_plugins.renderer_torch.reference import reference_render  # noqa: E402

PSNR_MIN = 50.0  # dB, images against the oracle (issue 15)
GRAD_RTOL = 1e-4  # relative, gradients against the oracle (issue 15)


def reference_for(renderer, scene, camera, pose, background=None):
    """The reference oracle with ``renderer``'s options."""
    cfg = renderer.cfg
    return reference_render(scene, camera, pose, background, cfg.near, cfg.far, cfg.eps2d, cfg.antialiased, cfg.sh_degree)


def psnr(a: torch.Tensor, b: torch.Tensor) -> float:
    """PSNR in dB of two images in [0, 1] (inf when equal)."""
    mse = float(((a.double() - b.double()) ** 2).mean())
    return math.inf if mse == 0 else -10.0 * math.log10(mse)


def assert_same_render(fast, ref, tol: float = 1e-4) -> None:
    """rgb PSNR >= 50 dB, and rgb, depth and alpha within ``tol`` everywhere."""
    assert psnr(fast.rgb, ref.rgb) >= PSNR_MIN
    for key in ("rgb", "depth", "alpha"):
        a, b = getattr(fast, key), getattr(ref, key)
        assert a.shape == b.shape, key
        err = (a.double() - b.double()).abs().max().item()
        assert err <= tol, f"{key}: max abs error {err}"


def all_gradients(render, scene, camera, pose, background, weights) -> dict[str, torch.Tensor]:
    """Gradients of the weighted loss w.r.t. a pose increment, the background and every Gaussian field."""
    leaves = {f.name: getattr(scene, f.name).clone().requires_grad_(True) for f in dataclasses.fields(scene)}
    xi = torch.zeros(*pose.shape[:-2], 6, dtype=pose.dtype, requires_grad=True)
    bg = background.clone().requires_grad_(True)
    out = render(type(scene)(**leaves), camera, apply_increment(xi, pose), bg)
    weighted_loss(out, weights).backward()
    return {"pose": xi.grad, "background": bg.grad, **{k: v.grad for k, v in leaves.items()}}


def assert_close_gradients(fast: dict, ref: dict, rtol: float = GRAD_RTOL) -> None:
    """Each gradient within ``rtol`` of the reference's largest entry (relative, per field)."""
    for key, expected in ref.items():
        scale = expected.abs().max().item()
        assert scale > 0, key
        err = (fast[key] - expected).abs().max().item()
        assert err <= rtol * scale, f"{key}: max error {err:.3g} vs scale {scale:.3g}"


def aerial_view(width: int, height: int):
    """A small aerial map (SH 3), its camera and a view 22 degrees off nadir (float32)."""
    scene = random_scene(3000, sh_degree=3, seed=5)
    scene.means[:, 2] *= 0.1  # a slab, seen from above
    f = 0.5 * width / math.tan(math.radians(30))
    camera = Camera.from_fxfycxcy(width, height, f, f, width / 2, height / 2)
    pose = look_at(torch.tensor([0.0, -1.2, 3.0]), torch.zeros(3), up=torch.tensor([0.0, 1.0, 0.0]))
    return scene, camera, pose.float()
