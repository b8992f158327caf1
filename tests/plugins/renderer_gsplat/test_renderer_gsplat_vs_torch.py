"""renderer=gsplat's conventions against renderer=torch and its reference oracle (CPU check path).

Where no Gaussian is opaque beyond 0.99, gsplat's rules and renderer=torch's are the same, so the
images, depth and alpha agree to 1e-4 (float64); with opaque Gaussians the 0.999 vs 0.99 alpha
clamp differs near their centres (conventions.py), and the images agree to PSNR >= 40 dB.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from lsgsfw.geometry import apply_increment
from lsgsfw.testing import ground_grid_scene, nadir_pose, random_views
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render
from gsplat_test_support import edge_case_camera, edge_case_scene, psnr, requires_gsplat, saturated_edge_case_scene

pytestmark = requires_gsplat

TOL = 1e-4
MIN_PSNR_DB = 40.0


def gsplat_renderer(**options):
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    return GsplatRenderer({"backend": "torch_reference", **options})


def max_errors(a, b) -> dict[str, float]:
    return {key: (getattr(a, key).double() - getattr(b, key).double()).abs().max().item() for key in ("rgb", "depth", "alpha")}


def assert_same(a, b, tol=TOL):
    errors = max_errors(a, b)
    assert max(errors.values()) <= tol, errors


@pytest.mark.parametrize("antialiased", [False, True])
@pytest.mark.parametrize("tile_size", [8, 16])
def test_edge_cases_match_the_reference_oracle(antialiased, tile_size):
    scene, pose = edge_case_scene(seed=1)
    camera = edge_case_camera()
    background = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    out = gsplat_renderer(antialiased=antialiased, tile_size=tile_size).render(scene, camera, pose, background)
    ref = reference_render(scene, camera, pose, background, antialiased=antialiased)
    assert 0.999 < out.alpha.max() < 1 - 0.9e-4  # the opaque stack reaches the 1e-4 early stop
    assert_same(out, ref)


@pytest.mark.parametrize("sh_degree", [0, 1, 2, 3])
def test_sh_degrees_match_renderer_torch(sh_degree):
    scene, pose = edge_case_scene(seed=3, sh_degree=sh_degree)
    camera = edge_case_camera()
    assert_same(gsplat_renderer().render(scene, camera, pose), TorchRenderer().render(scene, camera, pose))


def test_sh_degree_option_truncates_bands():
    scene, pose = edge_case_scene(seed=3, sh_degree=3)
    camera = edge_case_camera()
    cut = gsplat_renderer(sh_degree=1).render(scene, camera, pose)
    assert_same(cut, reference_render(scene.with_sh_degree(1), camera, pose))
    assert max_errors(cut, gsplat_renderer().render(scene, camera, pose))["rgb"] > 1e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scenes_and_batched_poses_match_renderer_torch(seed):
    scene, camera, poses = random_views(seed)
    out = gsplat_renderer().render(scene, camera, poses)
    assert out.rgb.shape == (3, camera.height, camera.width, 3) and out.alpha.max() > 0.5
    assert_same(out, TorchRenderer().render(scene, camera, poses))


def test_off_centre_principal_point_matches_renderer_torch():
    """K is passed unchanged (pixel centres at +0.5 in both): a shifted principal point shifts both alike."""
    scene = ground_grid_scene(size=16, spacing=0.3, dtype=torch.float64)
    from lsgsfw.types import Camera

    camera = Camera.from_fxfycxcy(41, 31, 33.0, 29.0, 13.25, 19.5)
    pose = nadir_pose(3.0, x=0.1).double()
    assert_same(gsplat_renderer().render(scene, camera, pose), TorchRenderer().render(scene, camera, pose))


@pytest.mark.parametrize("antialiased", [False, True])
def test_saturated_opacities_differ_only_at_the_clamp(antialiased):
    """gsplat clamps alpha at 0.999, renderer=torch at 0.99: near the centres of opaque Gaussians."""
    scene, pose = saturated_edge_case_scene(seed=8)
    camera = edge_case_camera()
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64)
    out = gsplat_renderer(antialiased=antialiased).render(scene, camera, pose, background)
    ref = reference_render(scene, camera, pose, background, antialiased=antialiased)
    assert psnr(out.rgb, ref.rgb) >= MIN_PSNR_DB
    assert psnr(out.alpha, ref.alpha) >= MIN_PSNR_DB
    # with the opacities held below 0.99 the two rules are the same again
    below = dataclasses.replace(scene, opacities=scene.opacities.clamp(max=0.985))
    assert_same(gsplat_renderer(antialiased=antialiased).render(below, camera, pose, background),
                reference_render(below, camera, pose, background, antialiased=antialiased))


def test_float32_renders_match_the_float64_reference():
    scene, pose = edge_case_scene(seed=4)
    camera = edge_case_camera()
    out = gsplat_renderer().render(scene.to(dtype=torch.float32), camera, pose.float())
    ref = reference_render(scene, camera, pose)
    assert out.rgb.dtype == torch.float32
    for key in ("rgb", "depth", "alpha"):  # float32 may flip a fragment at the 1/255 cut-off
        err = (getattr(out, key).double() - getattr(ref, key)).abs()
        assert (err > 1e-3).float().mean() < 0.01, key


def pose_gradient(renderer, scene, camera, pose, target):
    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    loss = (renderer.render(scene, camera, apply_increment(xi, pose)).rgb - target).abs().mean()
    loss.backward()
    return xi.grad


@pytest.mark.parametrize("antialiased", [False, True])
def test_pose_gradients_match_renderer_torch(antialiased):
    scene, pose = edge_case_scene(seed=5, near_plane=False)
    camera = edge_case_camera()
    target = reference_render(scene, camera, apply_increment(torch.tensor([0.01, -0.02, 0.01, 0.05, 0.03, -0.02], dtype=torch.float64), pose)).rgb
    ours = pose_gradient(gsplat_renderer(antialiased=antialiased), scene, camera, pose, target)
    theirs = pose_gradient(TorchRenderer({"antialiased": antialiased}), scene, camera, pose, target)
    assert theirs.abs().max() > 1e-3
    assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-4 * theirs.abs().max().item()), (ours, theirs)


def test_gaussian_gradients_match_renderer_torch():
    """Gradients of the Gaussians (what `lsgsfw fit` trains) agree with renderer=torch's."""
    scene, pose = edge_case_scene(seed=6, near_plane=False, sh_degree=2)
    camera = edge_case_camera()
    target = torch.rand(camera.height, camera.width, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    grads = []
    for renderer in (gsplat_renderer(), TorchRenderer()):
        leaves = {f.name: getattr(scene, f.name).clone().requires_grad_(True) for f in dataclasses.fields(scene)}
        out = renderer.render(type(scene)(**leaves), camera, pose)
        ((out.rgb - target).abs().mean() + 0.1 * out.depth.mean()).backward()
        grads.append({name: leaf.grad for name, leaf in leaves.items()})
    for name in grads[1]:
        ours, theirs = grads[0][name], grads[1][name]
        assert theirs.abs().max() > 0, name
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-5 * theirs.abs().max().item()), name


def test_background_gradient_flows():
    scene, pose = edge_case_scene(seed=2)
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64, requires_grad=True)
    gsplat_renderer().render(scene, edge_case_camera(), pose, background).rgb.sum().backward()
    assert (background.grad > 0).all()
