"""Points triangulated from the database photos (fit.init.source=triangulate, auto's fallback)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lsgsfw.fit.config import InitConfig
from lsgsfw.fit.init import initialise
from lsgsfw.fit.triangulate import neighbour_pairs, projection_matrix, triangulate_pair, triangulated_points
from lsgsfw.geometry import look_at
from lsgsfw.testing import MockRenderer, tiny_camera
from lsgsfw.types import View


def _view(name, center, target, camera=None, renderer=None):
    camera = camera or tiny_camera(192, 144, fov_deg=60)
    pose = look_at(torch.tensor(center), torch.tensor(target))
    image = renderer.render(None, camera, pose).rgb.float() if renderer is not None else None
    return View(name, camera, pose, image=image)


def _project(view, points):
    projected = np.c_[points, np.ones(len(points))] @ projection_matrix(view).T
    return projected[:, :2] / projected[:, 2:]


def test_triangulate_pair_recovers_points_and_refuses_bad_ones():
    a = _view("a", [0.0, -1.0, 3.0], [0.0, 0.5, 0.0])
    b = _view("b", [0.8, -1.0, 3.0], [0.4, 0.5, 0.0])
    points = np.random.default_rng(0).uniform([-0.6, 0.0, -0.3], [0.6, 1.0, 0.3], size=(50, 3))
    xy_a, xy_b = _project(a, points), _project(b, points)
    xy_b[:5] += 6.0  # wrong matches: they do not reproject within 2 px
    recovered, keep = triangulate_pair(a, b, xy_a, xy_b, max_error_px=2.0, min_angle_deg=1.0)
    assert not keep[:5].any() and keep[5:].all()
    assert np.abs(recovered[5:] - points[5:]).max() < 1e-6
    # the same camera twice: no parallax, nothing kept
    _, same = triangulate_pair(a, a, xy_a, xy_a, max_error_px=2.0, min_angle_deg=1.0)
    assert not same.any()


def test_neighbour_pairs_join_near_views_that_look_the_same_way():
    views = [_view(f"v{i}", [0.5 * i, -1.0, 3.0], [0.5 * i, 0.5, 0.0]) for i in range(4)]
    views.append(_view("away", [0.6, -1.0, 3.0], [0.6, -5.0, 2.0]))  # near, but looking elsewhere
    pairs = neighbour_pairs(views, neighbours=1)
    assert pairs == [(0, 1), (1, 2), (2, 3)]


@pytest.fixture(scope="module")
def plane_photos():
    renderer = MockRenderer(detail=True)  # SIFT needs corners
    views = [_view(f"db_{i}", [0.4 * i - 0.6, -1.2, 2.8], [0.4 * i - 0.5, 0.6, 0.0], renderer=renderer) for i in range(4)]
    return views, [view.image for view in views]


def test_points_of_the_mock_plane_lie_on_it(plane_photos):
    views, images = plane_photos
    cloud = triangulated_points(views, images, 0, torch.Generator().manual_seed(0))
    assert len(cloud) > 100
    assert float(cloud.xyz[:, 2].abs().median()) < 0.01  # the plane is z = 0, the cameras ~3 away
    assert cloud.rgb.shape == (len(cloud), 3) and 0 <= float(cloud.rgb.min()) and float(cloud.rgb.max()) <= 1
    capped = triangulated_points(views, images, 50, torch.Generator().manual_seed(0))
    assert len(capped) == 50


def test_initialise_triangulates_without_sparse_points(plane_photos):
    views, images = plane_photos
    init = initialise(None, views, InitConfig(source="auto", min_triangulated=100), 0, torch.Generator().manual_seed(0), images=images)
    assert init.source == "triangulated" and len(init.params) > 100
    too_few = InitConfig(source="auto", min_triangulated=10**6, num_random=30)
    assert initialise(None, views, too_few, 0, torch.Generator().manual_seed(0), images=images).source == "random"
    with pytest.raises(ValueError, match="needs the database images"):
        initialise(None, views, InitConfig(source="triangulate"), 0, torch.Generator().manual_seed(0))
    blank = [torch.full_like(image, 0.5) for image in images]  # nothing to match
    with pytest.raises(ValueError, match="only 0 points survived"):
        initialise(None, views, InitConfig(source="triangulate"), 0, torch.Generator().manual_seed(0), images=blank)
