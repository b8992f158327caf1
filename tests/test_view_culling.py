"""The conservative view test (lsgsfw/view_culling.py): the kept part renders as the whole map does."""

import math
from dataclasses import replace

import pytest
import torch

from lsgsfw.geometry import look_at
from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera
from lsgsfw.view_culling import REACH_SIGMAS, ViewNeighbourhood, may_reach_view, seen_part
from lsgsfw_plugins.renderer_compiled.renderer import CompiledRenderer
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer


def _wide_scene():
    """A 40 x 40 grid 10 m across, some Gaussians large (1 m), seen through a narrow view of its middle."""
    scene = ground_grid_scene(size=40, spacing=0.25)
    scales = scene.scales.clone()
    scales[::37] = torch.tensor([1.0, 1.0, 0.05])
    return replace(scene, scales=scales)


@pytest.mark.parametrize("renderer", [CompiledRenderer(), TorchRenderer()], ids=["compiled", "torch"])
@pytest.mark.parametrize("pose", [nadir_pose(2.0, 0.4, -0.3), look_at(torch.tensor([-1.0, -2.0, 1.5]), torch.tensor([0.5, 0.5, 0.0]))],
                         ids=["nadir", "oblique"])
def test_the_kept_part_renders_every_pixel_as_the_whole_map(renderer, pose):
    scene, camera = _wide_scene(), tiny_camera(48, 36, fov_deg=50)
    pose = pose.to(scene.dtype)
    kept = may_reach_view(scene, camera, pose)
    assert 0 < int(kept.sum()) < 0.6 * kept.shape[0]  # the test drops a real share here, so it is tested
    whole, part = renderer.render(scene, camera, pose), renderer.render(scene.subset(torch.nonzero(kept).squeeze(1)), camera, pose)
    for name in ("rgb", "alpha", "depth"):
        assert torch.allclose(getattr(part, name), getattr(whole, name), atol=1e-6, rtol=1e-6), name


def test_a_gaussian_just_outside_the_view_is_kept_while_its_reach_overlaps_and_dropped_beyond():
    camera = tiny_camera(40, 30, fov_deg=60)
    pose = nadir_pose(2.0, 0.0, 0.0)
    scene = ground_grid_scene(size=2, spacing=0.1)
    half_width = 2.0 * (camera.width / 2 + 4.0) / camera.fx  # the widened frustum's edge on the ground
    scale = 0.1
    reach = REACH_SIGMAS * scale
    means = torch.tensor([[half_width + 0.5 * reach, 0.0, 0.0], [half_width + 1.5 * reach, 0.0, 0.0],
                          [0.0, 0.0, 2.0 + 0.5 * reach], [0.0, 0.0, 2.0 + 1.5 * reach]], dtype=scene.dtype)
    far = replace(ground_grid_scene(size=2, spacing=0.1), means=means, scales=torch.full((4, 3), scale, dtype=scene.dtype))
    kept = may_reach_view(far, camera, pose)
    # the nadir camera looks down -z from z = 2: x beyond the edge by half / one and a half reaches; z behind the camera by the same
    assert kept.tolist() == [True, False, True, False]


def test_seen_part_is_the_union_over_views_in_the_maps_order():
    scene, camera = _wide_scene(), tiny_camera(32, 24, fov_deg=40)
    poses = [nadir_pose(1.5, -2.5, 0.0), nadir_pose(1.5, 2.5, 0.0)]
    union = seen_part(scene, [(camera, pose) for pose in poses])
    each = [set(torch.nonzero(may_reach_view(scene, camera, pose)).squeeze(1).tolist()) for pose in poses]
    assert set(union.tolist()) == each[0] | each[1] and each[0] - each[1] and each[1] - each[0]
    assert torch.equal(union, torch.sort(union).values)


def _turned(pose, degrees_about_x=0.0, back=0.0, sideways=0.0):
    """``pose`` turned about the camera's x axis, then moved back along its axis and sideways (camera axes)."""
    from lsgsfw.geometry import se3_exp

    increment = torch.tensor([sideways, 0.0, back, math.radians(degrees_about_x), 0.0, 0.0], dtype=torch.float64)
    return (se3_exp(increment) @ pose.double()).to(pose.dtype)


def test_a_neighbourhood_covers_nearby_views_and_not_far_ones():
    scene, camera = _wide_scene(), tiny_camera(48, 36, fov_deg=50)
    anchor = nadir_pose(2.0, 0.4, -0.3).to(scene.dtype)
    near = ViewNeighbourhood(scene, camera, anchor, widen_px=12.0, setback=0.5)
    assert near.covers(camera, anchor) and near.covers(camera.scaled(0.5), anchor)
    assert near.covers(camera, _turned(anchor, 5.0)) and near.covers(camera, _turned(anchor, back=0.3))
    assert not near.covers(camera, _turned(anchor, 20.0))  # turned beyond the widened edges
    assert not near.covers(camera, _turned(anchor, back=0.8))  # moved back past the apex
    assert not near.covers(camera, torch.stack([anchor, _turned(anchor, 20.0)]))  # a batch: every pose must be covered
    assert 0 < near.indices.shape[0] < near.total


@pytest.mark.parametrize("renderer", [CompiledRenderer(), TorchRenderer()], ids=["compiled", "torch"])
def test_every_covered_view_renders_from_the_part_as_from_the_whole_map(renderer):
    scene, camera = _wide_scene(), tiny_camera(48, 36, fov_deg=50)
    anchor = nadir_pose(2.0, 0.4, -0.3).to(scene.dtype)
    near = ViewNeighbourhood(scene, camera, anchor, widen_px=12.0, setback=0.5)
    g = torch.Generator().manual_seed(0)
    covered = 0
    for _ in range(24):
        degrees, back, sideways = (torch.rand(3, generator=g) * torch.tensor([24.0, 1.2, 1.0]) - torch.tensor([12.0, 0.3, 0.5])).tolist()
        pose = _turned(anchor, degrees, back, sideways)
        if not near.covers(camera, pose):
            continue
        covered += 1
        whole, part = renderer.render(scene, camera, pose), renderer.render(near.part, camera, pose)
        assert torch.allclose(part.rgb, whole.rgb, atol=1e-6) and torch.allclose(part.alpha, whole.alpha, atol=1e-6)
    assert 6 <= covered < 24  # both outcomes occur, so the equality is tested where it matters
