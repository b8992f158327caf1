"""Initial Gaussians: from sparse points, the random-frustum fallback, k-NN scales."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.data.dataset import PointCloud
from lsgsfw.fit.config import InitConfig
from lsgsfw.fit.init import SH_C0, initialise, knn_mean_distance, random_frustum_points, scene_extent

from fit_scenes import TRAIN_XY, jittered_points, rendered_views


@pytest.fixture(scope="module")
def views():
    return rendered_views(TRAIN_XY, "train")


class TestKnnMeanDistance:
    def test_grid_spacing(self):
        coords = torch.arange(10, dtype=torch.float32) * 0.5
        gx, gy = torch.meshgrid(coords, coords, indexing="ij")
        xyz = torch.stack([gx.reshape(-1), gy.reshape(-1), torch.zeros(100)], -1)
        distance = knn_mean_distance(xyz, 3)
        interior = distance.reshape(10, 10)[1:-1, 1:-1]
        assert torch.allclose(interior, torch.full_like(interior, 0.5), atol=1e-6)

    def test_chunks_agree_with_one_block(self, monkeypatch):
        import lsgsfw.fit.init as init

        xyz = torch.rand(300, 3, generator=torch.Generator().manual_seed(1))
        whole = knn_mean_distance(xyz, 3)
        monkeypatch.setattr(init, "KNN_CHUNK", 7)
        assert torch.allclose(knn_mean_distance(xyz, 3), whole)


class TestRandomFrustumPoints:
    def test_points_project_into_their_view_in_the_depth_range(self, views):
        extent = scene_extent(views)
        cloud = random_frustum_points(views, 500, (0.5, 2.0), extent, torch.Generator().manual_seed(0))
        seen_somewhere = torch.zeros(500, dtype=torch.bool)
        for view in views:
            pose = view.cam_from_world.float()
            p = cloud.xyz @ pose[:3, :3].T + pose[:3, 3]
            u = view.camera.fx * p[:, 0] / p[:, 2] + view.camera.cx
            v = view.camera.fy * p[:, 1] / p[:, 2] + view.camera.cy
            inside = (p[:, 2] >= 0.5 * extent - 1e-4) & (p[:, 2] <= 2.0 * extent + 1e-4) & (u >= 0) & (u <= view.camera.width) & (v >= 0) & (v <= view.camera.height)
            seen_somewhere |= inside
        assert bool(seen_somewhere.all())


class TestInitialise:
    def test_points_become_gaussians_with_their_colour_and_knn_scale(self, views):
        points = PointCloud(jittered_points().xyz, torch.rand(144, 3, generator=torch.Generator().manual_seed(2)))
        init = initialise(points, views, InitConfig(), 2, torch.Generator().manual_seed(0))
        assert init.source == "points" and len(init.params) == 144
        scene = init.params.scene()
        assert torch.allclose(scene.sh[:, 0] * SH_C0 + 0.5, points.rgb, atol=1e-6)
        assert scene.sh.shape == (144, 9, 3) and bool((scene.sh[:, 1:] == 0).all())
        assert torch.allclose(scene.scales[:, 0], knn_mean_distance(points.xyz, 3))
        assert torch.allclose(scene.opacities, torch.full((144,), InitConfig().opacity))
        halved = initialise(points, views, InitConfig(scale=0.5), 2, torch.Generator().manual_seed(0)).params.scene()
        assert torch.allclose(halved.scales, 0.5 * scene.scales)

    def test_without_points_auto_falls_back_to_random(self, views):
        init = initialise(None, views, InitConfig(num_random=300), 0, torch.Generator().manual_seed(0))
        assert init.source == "random" and len(init.params) == 300

    def test_points_are_subsampled_to_max_points(self, views):
        init = initialise(jittered_points(), views, InitConfig(max_points=50), 0, torch.Generator().manual_seed(0))
        assert len(init.params) == 50

    def test_the_gaussian_cap_holds_for_the_initial_points(self, views):
        points = jittered_points()
        capped = initialise(points, views, InitConfig(), 0, torch.Generator().manual_seed(0), max_gaussians=40)
        random = initialise(None, views, InitConfig(num_random=300), 0, torch.Generator().manual_seed(0), max_gaussians=40)
        assert len(points) > 40 and len(capped.params) == 40 and len(random.params) == 40

    def test_source_points_without_points_is_refused(self, views):
        with pytest.raises(ValueError, match="no sparse points"):
            initialise(None, views, InitConfig(source="points"), 0, torch.Generator())

    def test_bad_depth_range_is_refused(self, views):
        with pytest.raises(ValueError, match="random_depth"):
            initialise(None, views, InitConfig(random_depth=[2.0, 1.0]), 0, torch.Generator())


def test_scene_extent_is_inria_radius(views):
    centres = torch.tensor([[x, y, 2.5] for x, y in TRAIN_XY], dtype=torch.float64)
    expected = 1.1 * float((centres - centres.mean(0)).norm(dim=-1).max())
    assert math.isclose(scene_extent(views), expected, rel_tol=1e-6)
