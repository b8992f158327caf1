"""pixel_ray_world away from the image centre, against points projected by hand with ``Camera.K``."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import camera_center, look_at
from lsgsfw.types import Camera
from lsgsfw_plugins.search_photometric.paper_search import pixel_ray_world


def off_centre_camera() -> Camera:
    """fx != fy and the principal point off the image centre: a swapped or dropped term shows."""
    return Camera.from_fxfycxcy(64, 48, 50.0, 40.0, 30.5, 22.0)


def project_by_hand(camera: Camera, cam_from_world: torch.Tensor, point_world: torch.Tensor) -> torch.Tensor:
    """``[2]`` pixel ``(fx x / z + cx, fy y / z + cy)`` of ``point_world`` ``[3]``."""
    x, y, z = cam_from_world[:3, :3] @ point_world + cam_from_world[:3, 3]
    return torch.stack([camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy])


class TestPixelRayWorld:
    cam_from_world = look_at(torch.tensor([1.0, -4.0, 2.5]), torch.tensor([0.3, 0.2, 0.0]))

    @pytest.mark.parametrize("pixel,depth", [((4.5, 5.5), 2.0), ((60.25, 9.0), 3.5), ((10.0, 44.5), 1.2)])
    def test_ray_passes_through_the_point_that_projects_onto_the_pixel(self, pixel, depth):
        camera = off_centre_camera()
        u, v = pixel
        point_cam = torch.tensor([(u - camera.cx) * depth / camera.fx, (v - camera.cy) * depth / camera.fy, depth], dtype=torch.float64)
        R, t = self.cam_from_world[:3, :3], self.cam_from_world[:3, 3]
        point_world = R.T @ (point_cam - t)
        pixel = torch.tensor(pixel, dtype=torch.float64)
        torch.testing.assert_close(project_by_hand(camera, self.cam_from_world, point_world), pixel)
        direction = pixel_ray_world(camera, pixel, R.T)  # [3]
        expected = point_world - camera_center(self.cam_from_world)
        torch.testing.assert_close(direction, expected / expected.norm(), rtol=0.0, atol=1e-12)

    def test_principal_point_gives_the_optical_axis(self):
        camera = off_centre_camera()
        pixel = torch.tensor([camera.cx, camera.cy])
        direction = pixel_ray_world(camera, pixel, self.cam_from_world[:3, :3].T)
        torch.testing.assert_close(direction, self.cam_from_world[2, :3], rtol=0.0, atol=1e-12)
