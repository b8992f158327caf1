"""pipeline.map_order: the map's Gaussians along a Morton curve (lsgsfw/map_order.py)."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import apply_increment
from lsgsfw.map_order import BITS_PER_AXIS, map_in_order, morton_codes, spatially_ordered
from lsgsfw.testing import nadir_pose, random_scene, tiny_camera
from lsgsfw_plugins.renderer_compiled.renderer import CompiledRenderer
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

TOP = (1 << BITS_PER_AXIS) - 1


def interleaved(x: int, y: int, z: int) -> int:
    """The Morton code written out bit by bit: bit i of x, y, z at bits 3i, 3i+1, 3i+2."""
    code = 0
    for bit in range(BITS_PER_AXIS):
        code |= ((x >> bit) & 1) << (3 * bit) | ((y >> bit) & 1) << (3 * bit + 1) | ((z >> bit) & 1) << (3 * bit + 2)
    return code


def test_codes_interleave_the_cells_bits():
    generator = torch.Generator().manual_seed(0)
    cells = torch.randint(0, TOP + 1, (200, 3), generator=generator, dtype=torch.int64)
    cells[0], cells[1] = 0, TOP  # the bounding box is [0, TOP]^3, so a point's cell is its coordinates
    codes = morton_codes(cells.double() / TOP)
    for (x, y, z), code in zip(cells.tolist(), codes.tolist()):
        assert code == interleaved(x, y, z)


def test_codes_of_the_unit_corners():
    corners = torch.tensor([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=torch.float64)
    every_third = interleaved(TOP, 0, 0)
    assert morton_codes(corners).tolist() == [0, every_third, every_third << 1, every_third << 2, interleaved(TOP, TOP, TOP)]


def test_ordering_keeps_every_gaussian_and_puts_neighbours_together():
    scene = random_scene(num=512, sh_degree=2, seed=3)
    ordered = spatially_ordered(scene)
    assert len(ordered) == len(scene)
    # the same Gaussians, each with all its fields: match rows by their means
    match = torch.cdist(ordered.means.double(), scene.means.double()).argmin(1)
    assert sorted(match.tolist()) == list(range(len(scene)))
    for name in ("means", "quats", "scales", "opacities", "sh"):
        assert torch.equal(getattr(ordered, name), getattr(scene, name)[match]), name
    steps = (ordered.means[1:] - ordered.means[:-1]).norm(dim=-1).median()
    assert steps < 0.5 * (scene.means[1:] - scene.means[:-1]).norm(dim=-1).median()


def test_non_finite_means_go_last_without_breaking_the_others():
    scene = random_scene(num=32, seed=1)
    scene.means[5] = float("nan")
    codes = morton_codes(scene.means)
    assert codes[5] == torch.iinfo(torch.int64).max
    assert int(codes.argmax()) == 5 and (codes[torch.arange(32) != 5] < codes[5]).all()
    assert torch.isnan(spatially_ordered(scene).means[-1]).all()


@pytest.mark.parametrize("renderer", [CompiledRenderer(), TorchRenderer()], ids=["compiled", "torch"])
def test_the_order_changes_no_pixel_and_not_the_pose_gradient(renderer):
    scene = random_scene(num=400, sh_degree=1, seed=2, extent=1.5, dtype=torch.float64)
    camera, pose = tiny_camera(40, 30), nadir_pose(3.0).double()

    def render_and_gradient(map_):
        increment = torch.zeros(6, dtype=torch.float64, requires_grad=True)
        out = renderer.render(map_, camera, apply_increment(increment, pose))
        (out.rgb.square().sum() + out.depth.mean()).backward()
        return out, increment.grad

    (before, grad_before), (after, grad_after) = render_and_gradient(scene), render_and_gradient(spatially_ordered(scene))
    assert before.num_visible == after.num_visible > 100
    for key in ("rgb", "depth", "alpha"):
        torch.testing.assert_close(getattr(after, key), getattr(before, key), rtol=0, atol=1e-12)
    torch.testing.assert_close(grad_after, grad_before, rtol=1e-9, atol=1e-12)


def test_map_in_order_names_a_wrong_setting():
    scene = random_scene(num=8)
    assert map_in_order(scene, "file") is scene
    with pytest.raises(ValueError, match=r"pipeline.map_order must be one of \('morton', 'file'\), got 'zorder'"):
        map_in_order(scene, "zorder")


def test_the_pipeline_keeps_one_copy_of_the_map(tmp_path):
    from omegaconf import OmegaConf

    from lsgsfw.data.dataset import Dataset
    from lsgsfw.pipeline import load_map

    dataset = Dataset(name="unit", root=tmp_path, database=[], queries=[], map_path=None)
    dataset.replace_scene(random_scene(num=64, seed=4))
    file_order = dataset.load_scene()
    cfg = OmegaConf.create({"pipeline": {"map_order": "morton", "device": "cpu"}})
    loaded = load_map(dataset, cfg)
    kept = dataset.load_scene()  # the reordered map, the same memory as the pipeline's: the file's order is not kept beside it
    assert kept is not file_order and kept.means.data_ptr() == loaded.means.data_ptr()
    assert torch.equal(loaded.means, spatially_ordered(file_order).means)
