"""Chunk-wise culling (cull_index) against culling every Gaussian: exactly the same pairs."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import look_at
from lsgsfw.types import Camera, GaussianScene
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.cull_index import build_cull_index, candidate_gaussians, morton_order
from lsgsfw_plugins.renderer_torch.projection import Intrinsics, cull

CAMERA = Camera.from_fxfycxcy(48, 36, 40.0, 38.0, 20.0, 19.5)  # principal point off centre
NEAR, FAR, EPS2D = 0.01, 1e10, 0.3


def wide_scene(num: int, seed: int) -> GaussianScene:
    """Gaussians over a 40 x 40 x 6 box: most outside any one view, some large, some tiny."""
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(num, 3, generator=g) - 0.5) * torch.tensor([40.0, 40.0, 6.0])
    scales = torch.exp(torch.randn(num, 3, generator=g) * 1.2 - 2.5)
    scales[:20] = 1.5  # a few very large ones, wherever they are
    quats = torch.randn(num, 4, generator=g)
    opacities = torch.rand(num, generator=g)
    sh = torch.randn(num, 4, 3, generator=g) * 0.3
    return GaussianScene(means, quats / quats.norm(dim=-1, keepdim=True), scales, opacities, sh)


def poses() -> torch.Tensor:
    """Looking down into the box, from inside it, from far outside it, and away from it."""
    return torch.stack([
        look_at(torch.tensor([0.0, -6.0, 8.0]), torch.tensor([0.0, 0.0, 0.0])),
        look_at(torch.tensor([3.0, 2.0, 0.5]), torch.tensor([10.0, 4.0, 0.0])),
        look_at(torch.tensor([-60.0, 0.0, 10.0]), torch.tensor([0.0, 0.0, 0.0])),
        look_at(torch.tensor([0.0, 0.0, 30.0]), torch.tensor([0.0, 0.0, 60.0])),
    ])


def test_morton_order_is_a_permutation_that_keeps_neighbours_together():
    points = torch.rand(4096, 3)
    order = morton_order(points)
    assert torch.equal(torch.sort(order).values, torch.arange(4096))
    # consecutive points along the curve are much closer than random pairs
    step = (points[order[1:]] - points[order[:-1]]).norm(dim=-1).median()
    assert step < 0.25 * (points[1:] - points[:-1]).norm(dim=-1).median()


@pytest.mark.parametrize("chunk_size", [1, 16, 100])
def test_chunk_culling_keeps_every_pair_that_full_culling_keeps(chunk_size):
    scene = wide_scene(3000, seed=chunk_size)
    intr = Intrinsics(CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy, CAMERA.width, CAMERA.height)
    index = build_cull_index(scene.means, scene.scales, chunk_size)
    for pose in poses():
        full_pose, full_gauss = cull(scene.means, scene.scales, scene.opacities, pose[None], intr, NEAR, FAR, EPS2D, 10**6)
        candidates = candidate_gaussians(index, pose[None], intr, NEAR, FAR, EPS2D)
        assert (candidates[1:] > candidates[:-1]).all()  # ascending, no repeats
        assert set(full_gauss.tolist()) <= set(candidates.tolist())
    # the index prunes: the far-away view keeps few candidates
    assert len(candidate_gaussians(index, poses()[3:], intr, NEAR, FAR, EPS2D)) < 0.2 * len(scene)


def test_renders_with_and_without_the_index_are_identical():
    scene = wide_scene(3000, seed=5)
    with_index = TorchRenderer({"cull_index_min_gaussians": 1, "cull_index_chunk": 32})
    without = TorchRenderer({"cull_index_min_gaussians": 0})
    batch = poses()
    a, b = with_index.project(scene, CAMERA, batch), without.project(scene, CAMERA, batch)
    assert torch.equal(a.pose_index, b.pose_index) and torch.equal(a.gaussian_index, b.gaussian_index)
    ra, rb = with_index.render(scene, CAMERA, batch), without.render(scene, CAMERA, batch)
    assert torch.equal(ra.rgb, rb.rgb) and torch.equal(ra.depth, rb.depth)


def test_index_is_rebuilt_when_the_map_changes():
    scene = wide_scene(2000, seed=7)
    renderer = TorchRenderer({"cull_index_min_gaussians": 1, "cull_index_chunk": 32})
    first = renderer.cull_index_for(scene)
    assert renderer.cull_index_for(scene) is first  # kept across renders
    with torch.no_grad():
        scene.means[:, 0] += 25.0  # moved in place: the old chunks are wrong
    assert renderer.cull_index_for(scene) is not first
    fresh = TorchRenderer({"cull_index_min_gaussians": 0})
    pose = poses()[:1]
    assert torch.equal(renderer.project(scene, CAMERA, pose).gaussian_index, fresh.project(scene, CAMERA, pose).gaussian_index)


def test_a_non_finite_gaussian_does_not_hide_its_chunk():
    scene = wide_scene(3000, seed=9)
    with torch.no_grad():
        scene.means[10] = float("nan")
        scene.scales[20] = float("inf")
    with_index = TorchRenderer({"cull_index_min_gaussians": 1, "cull_index_chunk": 64})
    without = TorchRenderer({"cull_index_min_gaussians": 0})
    for pose in poses():
        a, b = with_index.project(scene, CAMERA, pose[None]), without.project(scene, CAMERA, pose[None])
        assert torch.equal(a.gaussian_index, b.gaussian_index)
