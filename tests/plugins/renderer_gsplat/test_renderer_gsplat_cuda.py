"""renderer=gsplat through gsplat's CUDA kernels (skipped without CUDA; benchmarks/gpu_check.sh runs them).

The kernels get the same mapped inputs as the CPU check path (conventions.py), so they are checked
against that path and renderer=torch: images, depth, alpha, pose and Gaussian gradients, and the
contract suite with the scene moved to the GPU.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from lsgsfw.geometry import apply_increment, look_at
from lsgsfw.interfaces import Renderer
from lsgsfw.testing import random_scene, tiny_camera
from lsgsfw.testing.contracts.renderer import RendererContractSuite
from lsgsfw.types import RenderOutput
from lsgsfw_plugins.renderer_torch import TorchRenderer
from gsplat_test_support import edge_case_camera, edge_case_scene, psnr, requires_cuda, requires_gsplat

pytestmark = [requires_gsplat, requires_cuda]

MIN_PSNR_DB = 40.0


def renderer(backend: str = "cuda", **options):
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    return GsplatRenderer({"backend": backend, **options})


class OnTheGpu(Renderer):
    """The CUDA renderer with CPU tensors in and out (autograd crosses the copies): the contract suite as it is."""

    supported_devices = ("cpu",)

    def __init__(self, inner: Renderer) -> None:
        self.inner = inner

    def render(self, scene, camera, cam_from_world, background=None):
        out = self.inner.render(scene.to(device="cuda"), camera, cam_from_world.cuda(), None if background is None else background.cuda())
        return RenderOutput(out.rgb.cpu(), out.depth.cpu(), out.alpha.cpu(), out.num_visible)


class TestGsplatCudaContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return OnTheGpu(renderer())


class TestAntialiasedGsplatCudaContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return OnTheGpu(renderer(antialiased=True))


def test_a_cuda_scene_renders_through_the_kernels_under_auto():
    assert renderer("auto").backend_for(torch.device("cuda", 0)) == "cuda"


@pytest.mark.parametrize("antialiased", [False, True])
@pytest.mark.parametrize("sh_degree", [0, 3])
def test_kernels_match_the_cpu_check_path(antialiased, sh_degree):
    scene, pose = edge_case_scene(seed=1, sh_degree=sh_degree)
    scene = scene.to(dtype=torch.float32)
    camera = edge_case_camera()
    background = torch.tensor([0.1, 0.5, 0.9])
    gpu = renderer(antialiased=antialiased).render(scene.to(device="cuda"), camera, pose.float(), background)
    cpu = renderer("torch_reference", antialiased=antialiased).render(scene, camera, pose.float(), background)
    for key in ("rgb", "alpha"):
        assert psnr(getattr(gpu, key).cpu(), getattr(cpu, key)) >= MIN_PSNR_DB, key
    covered = cpu.alpha > 0.5
    assert (gpu.depth.cpu()[covered] - cpu.depth[covered]).abs().median() < 1e-4


def test_batched_poses_match_renderer_torch():
    g = torch.Generator().manual_seed(7)
    scene = random_scene(300, sh_degree=2, seed=7)
    camera = tiny_camera(64, 48, fov_deg=60)
    centers = torch.randn(4, 3, generator=g)
    poses = torch.stack([look_at(2.5 * c / c.norm(), torch.zeros(3)) for c in centers])
    gpu = renderer().render(scene.to(device="cuda"), camera, poses)
    cpu = TorchRenderer().render(scene, camera, poses)
    assert gpu.rgb.shape == (4, 48, 64, 3)
    for i in range(4):
        assert psnr(gpu.rgb[i].cpu(), cpu.rgb[i]) >= MIN_PSNR_DB


def test_pose_gradients_match_the_cpu_check_path():
    scene, pose = edge_case_scene(seed=5, near_plane=False)
    scene = scene.to(dtype=torch.float32)
    camera = edge_case_camera()
    target = renderer("torch_reference").render(scene, camera, apply_increment(torch.tensor([0.01, -0.02, 0.01, 0.05, 0.03, -0.02]), pose.float())).rgb

    def gradient(r, s, t):
        xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
        ((r.render(s, camera, apply_increment(xi, pose)).rgb - t).abs().mean()).backward()
        return xi.grad

    gpu = gradient(renderer(), scene.to(device="cuda"), target.cuda())
    cpu = gradient(renderer("torch_reference"), scene, target)
    cosine = torch.nn.functional.cosine_similarity(gpu, cpu, dim=0)
    assert cosine > 0.999 and (gpu.norm() / cpu.norm() - 1).abs() < 1e-2, (gpu, cpu)


def test_gaussian_gradients_match_the_cpu_check_path():
    scene, pose = edge_case_scene(seed=6, near_plane=False, sh_degree=2)
    scene = scene.to(dtype=torch.float32)
    camera = edge_case_camera()
    target = torch.rand(camera.height, camera.width, 3, generator=torch.Generator().manual_seed(0))
    grads = []
    for r, device in ((renderer(), "cuda"), (renderer("torch_reference"), "cpu")):
        leaves = {f.name: getattr(scene, f.name).to(device).clone().requires_grad_(True) for f in dataclasses.fields(scene)}
        out = r.render(type(scene)(**leaves), camera, pose.float())
        ((out.rgb - target.to(device)).abs().mean()).backward()
        grads.append({name: leaf.grad.cpu() for name, leaf in leaves.items()})
    for name in grads[1]:
        cosine = torch.nn.functional.cosine_similarity(grads[0][name].flatten(), grads[1][name].flatten(), dim=0)
        assert cosine > 0.99, (name, cosine)
