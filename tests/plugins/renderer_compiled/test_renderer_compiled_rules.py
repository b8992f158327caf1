"""The compositing rules, each on one Gaussian placed by hand: the 0.99 alpha clamp, the 1/255
cut-off, the near plane, pixel centres at +0.5 and the transmittance early stop."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.geometry import invert_pose, look_at
from lsgsfw.types import Camera, GaussianScene
from lsgsfw_plugins.renderer_compiled import CompiledRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render

CAMERA = Camera.from_fxfycxcy(37, 29, 30.0, 27.0, 17.0, 15.5)  # off-centre principal point, fx != fy
POSE = look_at(torch.tensor([0.4, -3.0, 1.2]), torch.tensor([0.0, 0.5, 0.1]))


def gaussians_at(cam_points, opacities, scale: float = 0.05) -> GaussianScene:
    """Isotropic Gaussians at camera-frame points ``[n, 3]`` (moved to the world by ``POSE``), SH 0, colour 0.5 + dc."""
    cam_points = torch.as_tensor(cam_points, dtype=torch.float64).reshape(-1, 3)
    world_from_cam = invert_pose(POSE)
    n = cam_points.shape[0]
    return GaussianScene(
        means=cam_points @ world_from_cam[:3, :3].T + world_from_cam[:3, 3],
        quats=torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64).expand(n, 4).clone(),
        scales=torch.full((n, 3), scale, dtype=torch.float64),
        opacities=torch.as_tensor(opacities, dtype=torch.float64).reshape(n),
        sh=torch.zeros(n, 1, 3, dtype=torch.float64),
    )


def on_pixel_centre(column: int, row: int, depth: float) -> list[float]:
    """Camera point that K maps onto the centre ``(column + 0.5, row + 0.5)``."""
    return [(column + 0.5 - CAMERA.cx) * depth / CAMERA.fx, (row + 0.5 - CAMERA.cy) * depth / CAMERA.fy, depth]


@pytest.mark.parametrize("column,row", [(5, 7), (15, 16), (30, 3)])  # (15, 16): a tile corner for 8 and 16 px tiles
def test_peak_on_the_pixel_centre_given_by_K(column, row):
    alpha = CompiledRenderer().render(gaussians_at([on_pixel_centre(column, row, 3.0)], [0.8]), CAMERA, POSE).alpha
    assert divmod(int(alpha.argmax()), CAMERA.width) == (row, column)
    assert float(alpha[row, column]) == pytest.approx(0.8, abs=1e-12)  # exponent 0 at the mean
    assert float(alpha[row, column - 1]) == pytest.approx(float(alpha[row, column + 1]), abs=1e-12)
    assert float(alpha[row - 1, column]) == pytest.approx(float(alpha[row + 1, column]), abs=1e-12)
    assert float(alpha[row, column + 1]) > 0.1


def test_alpha_is_clamped_at_0_99():
    """An opaque Gaussian's alpha is 0.99 wherever o exp(-sigma) >= 0.99, and exact below."""
    scene = gaussians_at([on_pixel_centre(12, 9, 3.0)], [1.0], scale=1.5)  # 15 px std: 0.99 within 2 px
    out = CompiledRenderer().render(scene, CAMERA, POSE)
    ref = reference_render(scene, CAMERA, POSE)
    assert float(out.alpha.max()) == pytest.approx(0.99, abs=1e-12)
    assert int((out.alpha > 0.99 - 1e-12).sum()) > 4
    torch.testing.assert_close(out.alpha, ref.alpha, rtol=0, atol=1e-12)


def test_opacity_below_1_over_255_is_not_drawn():
    """Opacity just below 1/255: no pixel; just above: the pixels where alpha >= 1/255 only."""
    point = [on_pixel_centre(10, 10, 3.0)]
    below = CompiledRenderer().render(gaussians_at(point, [1.0 / 255.0 - 1e-9]), CAMERA, POSE)
    assert float(below.alpha.abs().max()) == 0.0 and below.num_visible == 0
    above = CompiledRenderer().render(gaussians_at(point, [1.0 / 255.0 + 1e-6]), CAMERA, POSE)
    drawn = above.alpha > 0
    assert int(drawn.sum()) == 1  # only the centre pixel reaches 1/255; its neighbours fall below
    assert float(above.alpha[10, 10]) == pytest.approx(1.0 / 255.0 + 1e-6, abs=1e-15)


def test_cut_off_at_1_over_255_per_pixel():
    """A fragment whose alpha at a pixel lies just under 1/255 adds nothing there, just over it does."""
    o = 0.5
    scene = gaussians_at([on_pixel_centre(10, 10, 3.0)], [o])
    out = CompiledRenderer().render(scene, CAMERA, POSE)
    ref = reference_render(scene, CAMERA, POSE)
    lit = out.alpha > 0
    assert torch.equal(lit, ref.alpha > 0)
    assert float(out.alpha[lit].min()) >= 1.0 / 255.0
    torch.testing.assert_close(out.alpha, ref.alpha, rtol=0, atol=1e-12)


@pytest.mark.parametrize("near", [0.01, 0.5])
def test_near_plane(near):
    """A Gaussian whose mean is in front of ``near`` is culled, one just behind it is drawn."""
    renderer = CompiledRenderer({"near": near})
    in_front = renderer.render(gaussians_at([[0.0, 0.0, 0.99 * near]], [0.9], scale=0.01 * near), CAMERA, POSE)
    assert in_front.num_visible == 0 and float(in_front.alpha.max()) == 0.0
    behind = renderer.render(gaussians_at([[0.0, 0.0, 1.01 * near]], [0.9], scale=0.01 * near), CAMERA, POSE)
    assert behind.num_visible == 1 and float(behind.alpha.max()) > 0.5


def test_far_plane():
    renderer = CompiledRenderer({"far": 5.0})
    assert renderer.render(gaussians_at([on_pixel_centre(10, 10, 5.5)], [0.9]), CAMERA, POSE).num_visible == 0
    assert renderer.render(gaussians_at([on_pixel_centre(10, 10, 4.5)], [0.9]), CAMERA, POSE).num_visible == 1


def test_early_stop_when_transmittance_would_fall_to_1e_minus_4():
    """Opaque layers at one pixel: each multiplies T by 0.01 (alpha 0.99); the third would take T to
    1e-6 <= 1e-4, so it and all behind it are skipped: alpha = 1 - 1e-4 exactly, depth = that of the first two."""
    point = on_pixel_centre(20, 12, 1.0)
    depths = [2.0, 2.5, 3.0, 3.5]
    scene = gaussians_at([[point[0] * d, point[1] * d, d] for d in depths], [1.0] * 4, scale=0.2)
    out = CompiledRenderer().render(scene, CAMERA, POSE)
    assert float(out.alpha[12, 20]) == pytest.approx(1.0 - 1e-4, abs=1e-12)
    expected_depth = (0.99 * 2.0 + 0.01 * 0.99 * 2.5) / (1.0 - 1e-4)
    assert float(out.depth[12, 20]) == pytest.approx(expected_depth, rel=1e-6)
    torch.testing.assert_close(out.alpha, reference_render(scene, CAMERA, POSE).alpha, rtol=0, atol=1e-12)
