"""Exact ray-primitive intersections against analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lsgsfw.data.photo_world import intersect
from lsgsfw.data.photo_world.scene import Terrain


def rays(*pairs):
    o = np.array([p[0] for p in pairs], dtype=np.float64)
    d = np.array([p[1] for p in pairs], dtype=np.float64)
    return o, d


def rep(value, n):
    return np.repeat(np.asarray(value, dtype=np.float64)[None], n, axis=0)


class TestRayBoxes:
    def test_top_face_and_rotated_corner(self):
        o, d = rays(((0.2, 0.1, 10.0), (0, 0, -1)), ((-10.0, 0.0, 1.0), (1, 0, 0)), ((5.0, 5.0, 10.0), (0, 0, -1)))
        yaw = np.array([0.0, math.pi / 4, 0.0])
        t = intersect.ray_boxes(o, d, rep((0, 0), 3), rep((1, 1), 3), yaw, np.zeros(3), np.full(3, 2.0))
        assert t[0] == pytest.approx(8.0)  # the roof at z = 2
        assert t[1] == pytest.approx(10.0 - math.sqrt(2.0))  # the corner of the 45-degree box
        assert np.isinf(t[2])  # beside the box

    def test_t_is_in_units_of_the_direction(self):
        o, d = rays(((0.0, 0.0, 10.0), (0, 0, -2)))
        t = intersect.ray_boxes(o, d, rep((0, 0), 1), rep((1, 1), 1), np.zeros(1), np.zeros(1), np.full(1, 2.0))
        assert t[0] == pytest.approx(4.0)

    def test_a_ray_from_inside_misses(self):
        o, d = rays(((0.0, 0.0, 1.0), (0, 0, 1)))
        assert np.isinf(intersect.ray_boxes(o, d, rep((0, 0), 1), rep((1, 1), 1), np.zeros(1), np.zeros(1), np.full(1, 2.0)))[0]


class TestRayEllipsoids:
    def test_pole_and_equator(self):
        o, d = rays(((0.0, 0.0, 10.0), (0, 0, -1)), ((5.0, 0.0, 5.0), (-1, 0, 0)), ((0.0, 3.0, 10.0), (0, 0, -1)))
        t = intersect.ray_ellipsoids(o, d, rep((0, 0, 5), 3), rep((2, 2, 1), 3))
        assert t[0] == pytest.approx(4.0) and t[1] == pytest.approx(3.0) and np.isinf(t[2])


class TestRayCapsules:
    def test_body_cap_and_axis_parallel_rays(self):
        o, d = rays(((-5.0, 0.0, 3.0), (1, 0, 0)), ((0.0, 0.0, 20.0), (0, 0, -1)), ((0.3, 0.0, 20.0), (0, 0, -1)), ((2.0, 0.0, 20.0), (0, 0, -1)))
        t = intersect.ray_capsules(o, d, rep((0, 0, 0), 4), rep((0, 0, 10), 4), np.full(4, 0.5))
        assert t[0] == pytest.approx(4.5)  # the body
        assert t[1] == pytest.approx(9.5)  # straight down the axis: the top sphere
        assert t[2] == pytest.approx(20.0 - (10.0 + math.sqrt(0.25 - 0.09)))
        assert np.isinf(t[3])

    def test_slanted_wire(self):
        o, d = rays(((5.0, 0.0, 10.0), (0, 0, -1)))
        t = intersect.ray_capsules(o, d, rep((0, 0, 0), 1), rep((10, 0, 10), 1), np.full(1, 0.1))
        assert t[0] == pytest.approx(5.0 - 0.1 * math.sqrt(2.0), abs=1e-9)  # the wire's top at 45 degrees


class TestRayTerrain:
    def test_flat_ground(self):
        o, d = rays(((3.0, 4.0, 50.0), (0.2, -0.1, -1)))
        assert intersect.ray_terrain(o, d, Terrain())[0] == pytest.approx(50.0)

    def test_tilted_plane_heightfield(self):
        xs = np.arange(-100, 101, 2.0)
        heights = 0.1 * xs[None, :] + 2.0 + 0.0 * xs[:, None]  # h = 0.1 x + 2: exactly bilinear
        terrain = Terrain(-100.0, -100.0, 2.0, heights)
        o, d = rays(((0.0, 0.0, 50.0), (0.5, 0.2, -1)))
        assert intersect.ray_terrain(o, d, terrain)[0] == pytest.approx(48.0 / 1.05, rel=1e-9)

    def test_hills_first_crossing(self):
        from lsgsfw.data.photo_world.scene import make_terrain
        from lsgsfw.data.synthetic_uav.presets import preset_params

        terrain = make_terrain(preset_params("survey_hills"), (-100, -100, 100, 100))
        rng = np.random.default_rng(0)
        o = np.column_stack([rng.uniform(-60, 60, 500), rng.uniform(-60, 60, 500), np.full(500, 90.0)])
        d = np.column_stack([rng.uniform(-0.8, 0.8, 500), rng.uniform(-0.8, 0.8, 500), -np.ones(500)])
        t = intersect.ray_terrain(o, d, terrain)
        assert np.isfinite(t).all()
        hit = o + t[:, None] * d
        assert np.abs(hit[:, 2] - terrain.height(hit[:, 0], hit[:, 1])).max() < 1e-6
        s = np.linspace(0.0, 0.999, 50)
        before = o[:, None, :] + (s[None, :, None] * t[:, None, None]) * d[:, None, :]  # [n, 50, 3]
        assert (before[..., 2] > terrain.height(before[..., 0].ravel(), before[..., 1].ravel()).reshape(before.shape[:2]) - 1e-9).all()


class TestRayHorizontalEllipses:
    def test_inside_and_outside(self):
        o, d = rays(((1.5, 0.0, 10.0), (0, 0, -1)), ((0.0, 1.5, 10.0), (0, 0, -1)))
        t = intersect.ray_horizontal_ellipses(o, d, rep((0, 0), 2), rep((2, 1), 2), np.full(2, 0.5))
        assert t[0] == pytest.approx(9.5) and np.isinf(t[1])
