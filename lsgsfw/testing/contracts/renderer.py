"""Contract tests of the Renderer interface; subclass and provide a ``renderer`` fixture.

```python
class TestMyRenderer(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return MyRenderer()
```

The scenes are a flat ground grid (``ground_grid_scene``, the plane z = 0, as the mock renderer's
plane) seen from nadir poses, so the depth convention can be checked: camera z of the plane.
Override the ``scene`` fixture to test with another map.
"""

from __future__ import annotations

import pytest
import torch

from ..scenes import ground_grid_scene, nadir_pose, tiny_camera
from ...geometry import apply_increment, look_at
from ...types import GaussianScene, RenderOutput


class RendererContractSuite:
    """Shapes, dtypes, value ranges, batching, background, depth convention and pose gradients."""

    HEIGHT = 3.0  # nadir camera height above the plane z = 0

    @pytest.fixture
    def scene(self) -> GaussianScene:
        return ground_grid_scene(size=32, spacing=0.25)

    @pytest.fixture
    def camera(self):
        return tiny_camera(40, 30, fov_deg=60.0)

    def test_single_pose_shapes_and_dtypes(self, renderer, scene, camera):
        out = renderer.render(scene, camera, nadir_pose(self.HEIGHT))
        assert isinstance(out, RenderOutput)
        assert out.rgb.shape == (30, 40, 3)
        assert out.depth.shape == (30, 40)
        assert out.alpha.shape == (30, 40)
        for t in (out.rgb, out.depth, out.alpha):
            assert t.dtype in (torch.float32, torch.float64)
            assert torch.isfinite(t).all()

    def test_value_ranges(self, renderer, scene, camera):
        out = renderer.render(scene, camera, nadir_pose(self.HEIGHT, x=0.3, y=-0.2))
        assert (out.alpha >= 0).all() and (out.alpha <= 1 + 1e-6).all()
        assert (out.rgb >= 0).all() and (out.rgb <= 1 + 1e-5).all()  # scene colours lie in [0, 1]
        assert (out.depth >= 0).all()
        assert (out.depth[out.alpha <= 0] == 0).all()

    def test_batched_poses_match_single_renders(self, renderer, scene, camera):
        poses = torch.stack([nadir_pose(self.HEIGHT), nadir_pose(2.5, x=0.2), nadir_pose(3.5, y=0.4)])
        batch = renderer.render(scene, camera, poses)
        assert batch.rgb.shape == (3, 30, 40, 3)
        assert batch.depth.shape == (3, 30, 40) and batch.alpha.shape == (3, 30, 40)
        for i in range(3):
            single = renderer.render(scene, camera, poses[i])
            assert torch.allclose(batch.rgb[i], single.rgb, atol=1e-5)
            assert torch.allclose(batch.depth[i], single.depth, atol=1e-4)
            assert torch.allclose(batch.alpha[i], single.alpha, atol=1e-5)

    def test_depth_is_expected_camera_z(self, renderer, scene, camera):
        out = renderer.render(scene, camera, nadir_pose(self.HEIGHT))
        covered = out.alpha > 0.5
        assert covered.float().mean() > 0.5
        assert torch.allclose(out.depth[covered], torch.full_like(out.depth[covered], self.HEIGHT), rtol=0.02)

    def test_background_fills_empty_pixels(self, renderer, scene, camera):
        away = look_at(torch.tensor([0.0, 0.0, self.HEIGHT]), torch.tensor([0.0, 0.0, 10.0]), up=torch.tensor([0.0, 1.0, 0.0]))
        background = torch.tensor([0.2, 0.4, 0.6])
        out = renderer.render(scene, camera, away, background=background)
        assert (out.alpha == 0).all()
        assert (out.depth == 0).all()
        assert torch.allclose(out.rgb, background.to(out.rgb.dtype).expand_as(out.rgb), atol=1e-6)

    def test_default_background_is_black(self, renderer, scene, camera):
        away = look_at(torch.tensor([0.0, 0.0, self.HEIGHT]), torch.tensor([0.0, 0.0, 10.0]), up=torch.tensor([0.0, 1.0, 0.0]))
        out = renderer.render(scene, camera, away)
        assert (out.rgb == 0).all()

    def test_gradient_wrt_pose_increment(self, renderer, scene, camera):
        target = renderer.render(scene, camera, nadir_pose(self.HEIGHT, x=0.05)).rgb.detach()
        xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
        pose = apply_increment(xi, nadir_pose(self.HEIGHT).double())
        loss = (renderer.render(scene, camera, pose).rgb - target).abs().mean()
        loss.backward()
        assert xi.grad is not None and torch.isfinite(xi.grad).all()
        assert xi.grad.abs().max() > 0

    def test_batched_gradient(self, renderer, scene, camera):
        xi = torch.zeros(2, 6, dtype=torch.float64, requires_grad=True)
        poses = apply_increment(xi, torch.stack([nadir_pose(self.HEIGHT), nadir_pose(2.0, x=0.1)]).double())
        out = renderer.render(scene, camera, poses)
        out.rgb.sum().backward()
        assert torch.isfinite(xi.grad).all() and (xi.grad.abs().amax(-1) > 0).all()

    def test_tiny_image_and_odd_size(self, renderer, scene):
        for w, h in ((1, 1), (7, 5), (33, 17)):
            camera = tiny_camera(w, h)
            out = renderer.render(scene, camera, nadir_pose(self.HEIGHT))
            assert out.rgb.shape == (h, w, 3) and torch.isfinite(out.rgb).all()

    def test_off_centre_principal_point(self, renderer, scene):
        from ...types import Camera

        camera = Camera.from_fxfycxcy(40, 30, 30.0, 35.0, 12.0, 20.0)
        out = renderer.render(scene, camera, nadir_pose(self.HEIGHT))
        assert out.rgb.shape == (30, 40, 3) and torch.isfinite(out.depth).all()

    def test_pixel_subsets_render_the_wanted_pixels_as_a_full_render(self, renderer, scene, camera):
        """A renderer that declares ``renders_pixel_subsets`` gives the wanted pixels, and the pose
        gradient of a loss over them, as without ``pixels``; single and batched poses."""
        if not getattr(renderer, "renders_pixel_subsets", False):
            pytest.skip("the renderer renders every pixel (renders_pixel_subsets is False)")
        wanted = torch.zeros(30, 40, dtype=torch.bool)
        wanted[2:9, 3:30] = True
        wanted[20:, 33:] = True
        wanted[15, 17] = True
        poses = torch.stack([nadir_pose(self.HEIGHT, x=0.1), nadir_pose(2.5, y=-0.3)]).double()
        for pixels, pose in ((wanted, poses[0]), (wanted, poses), (torch.stack([wanted, ~wanted]), poses)):
            grads = []
            for kwargs in ({}, {"pixels": pixels}):
                xi = torch.zeros(*pose.shape[:-2], 6, dtype=torch.float64, requires_grad=True)
                out = renderer.render(scene, camera, apply_increment(xi, pose), **kwargs)
                keep = pixels.expand(out.alpha.shape)
                ((out.rgb.sum(-1) + out.depth) * keep).sum().backward()
                grads.append((out, xi.grad))
            (full, full_grad), (part, part_grad) = grads
            for key in ("rgb", "depth", "alpha"):
                a, b = getattr(part, key), getattr(full, key)
                assert torch.allclose(a[keep], b[keep], atol=1e-6), key
            assert torch.allclose(part_grad, full_grad, rtol=1e-6, atol=1e-9)
        with pytest.raises(ValueError, match="pixels"):
            renderer.render(scene, camera, poses, pixels=wanted[:10])
