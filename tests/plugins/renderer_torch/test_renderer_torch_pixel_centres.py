"""Pixel centres pinned to ``Camera.K`` by hand, not by the reference renderer (which shares the convention).

A single small Gaussian is placed where ``K`` projects it onto the centre ``(column + 0.5, row + 0.5)``
of a chosen pixel. Its alpha there is then exactly its opacity (the exponent is 0) and symmetric about
that pixel; a half-pixel offset anywhere in the chain lowers the peak and breaks the symmetry.
"""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import invert_pose, look_at
from lsgsfw.types import Camera, GaussianScene
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render

OPACITY = 0.8
DEPTH = 3.0


def off_centre_camera() -> Camera:
    """37 x 29, fx != fy and the principal point off the image centre, so no offset cancels."""
    return Camera.from_fxfycxcy(37, 29, 30.0, 27.0, 17.0, 15.5)


def camera_point_on_pixel_centre(camera: Camera, column: int, row: int, depth: float) -> torch.Tensor:
    """``[3]`` camera-frame point that ``u = fx x / z + cx, v = fy y / z + cy`` maps onto the pixel's centre."""
    u, v = column + 0.5, row + 0.5
    return torch.tensor([(u - camera.cx) * depth / camera.fx, (v - camera.cy) * depth / camera.fy, depth], dtype=torch.float64)


def single_gaussian(point_world: torch.Tensor, scale: float = 0.05) -> GaussianScene:
    """One isotropic Gaussian at ``point_world`` ``[3]`` (2D std about 0.7 px at depth 3 with the low-pass)."""
    return GaussianScene(
        means=point_world[None],  # [1, 3]
        quats=torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64),
        scales=torch.full((1, 3), scale, dtype=torch.float64),
        opacities=torch.tensor([OPACITY], dtype=torch.float64),
        sh=torch.zeros(1, 1, 3, dtype=torch.float64),
    )


def render_alpha(which: str, scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor) -> torch.Tensor:
    """``[H, W]`` alpha from the tile renderer or the reference (classic 3DGS, no antialiasing)."""
    if which == "fast":
        return TorchRenderer({"antialiased": False}).render(scene, camera, cam_from_world).alpha
    return reference_render(scene, camera, cam_from_world).alpha


@pytest.mark.parametrize("which", ["fast", "reference"])
@pytest.mark.parametrize("column,row", [(5, 7), (15, 16), (30, 3)])  # (15, 16): at a 16-pixel tile corner
def test_single_gaussian_peaks_on_the_pixel_centre_given_by_K(which, column, row):
    camera = off_centre_camera()
    cam_from_world = look_at(torch.tensor([0.4, -3.0, 1.2]), torch.tensor([0.0, 0.5, 0.1]))
    point_cam = camera_point_on_pixel_centre(camera, column, row, DEPTH)
    projected = camera.K @ point_cam / point_cam[2]  # by hand, with K: (column + 0.5, row + 0.5, 1)
    torch.testing.assert_close(projected, torch.tensor([column + 0.5, row + 0.5, 1.0], dtype=torch.float64))
    world_from_cam = invert_pose(cam_from_world)
    point_world = world_from_cam[:3, :3] @ point_cam + world_from_cam[:3, 3]

    alpha = render_alpha(which, single_gaussian(point_world), camera, cam_from_world)  # [H, W]
    assert divmod(int(alpha.argmax()), camera.width) == (row, column)
    assert float(alpha[row, column]) == pytest.approx(OPACITY, abs=1e-9)  # exponent 0 at the mean
    # symmetric about the pixel: after a half-pixel shift one neighbour would get ~6x the other's alpha
    assert float(alpha[row, column - 1]) == pytest.approx(float(alpha[row, column + 1]), abs=1e-9)
    assert float(alpha[row - 1, column]) == pytest.approx(float(alpha[row + 1, column]), abs=1e-9)
    assert float(alpha[row, column + 1]) > 0.1  # the neighbours are lit, so the symmetry means something
