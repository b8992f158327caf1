"""Ray casting and rendering of the photo world: culling loses no hit, shadows, the +0.5 pixel
convention, determinism, and the other day changing light but not geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lsgsfw.data.photo_world import scene as sc
from lsgsfw.data.photo_world import trace
from lsgsfw.data.photo_world.generate import frame_days, plan_photo_world
from lsgsfw.data.photo_world.params import PhotoWorldParams
from lsgsfw.data.photo_world.render import cast, render_photo
from lsgsfw.data.photo_world.shading import Day
from lsgsfw.data.synthetic_uav.presets import preset_params
from lsgsfw.geometry import look_at

W, H = 40, 30
K = np.array([[30.0, 0.0, W / 2], [0.0, 30.0, H / 2], [0.0, 0.0, 1.0]])
QUIET = PhotoWorldParams(supersample=4, motion_blur_px=0.0, vignetting=0.0, read_noise=0.0, shot_noise=0.0)


def nadir_pose(height: float = 20.0) -> np.ndarray:
    """Looking straight down from (0, 0, height), image up = world +y."""
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    pose = np.eye(4)
    pose[:3, :3] = R
    pose[:3, 3] = -R @ np.array([0.0, 0.0, height])
    return pose


def make_scene(markers: np.ndarray | None = None, marker_radius: float = 0.1) -> sc.PhotoScene:
    boxes = sc.Boxes(
        centre=np.array([[-4.0, 2.0], [5.0, -3.0]]), half=np.array([[2.0, 1.5], [1.0, 2.5]]), yaw=np.array([0.3, 0.0]),
        z0=np.zeros(2), z1=np.array([6.0, 3.0]), role=np.full(2, sc.ROLE_ROOF_BOX), index=np.arange(2), colour=np.full((2, 3), 0.6),
    )
    centres = np.array([[3.0, 5.0, 4.0]]) if markers is None else markers
    role = np.full(len(centres), sc.ROLE_CANOPY if markers is None else sc.ROLE_MARKER)
    radii = np.array([[2.0, 2.0, 1.6]]) if markers is None else np.full((len(centres), 3), marker_radius)
    ellipsoids = sc.Ellipsoids(centres, radii, role, np.full((len(centres), 3), 5.0 if markers is not None else 0.3))
    capsules = sc.Capsules(np.array([[0.0, -6.0, 0.0]]), np.array([[0.0, -6.0, 9.0]]), np.array([0.15]), np.array([sc.ROLE_POLE]), np.full((1, 3), 0.5))
    ponds = sc.Ponds(np.array([[-5.0, -5.0]]), np.array([[2.0, 1.5]]), np.array([0.03]))
    return sc.PhotoScene(sc.Terrain(), boxes, ellipsoids, capsules, ponds)


class TestCameraCulling:
    @pytest.mark.parametrize("centre, target", [((8.0, -12.0, 14.0), (0.0, 0.0, 0.0)), ((0.5, -9.0, 3.0), (0.0, 5.0, 1.0))])
    def test_screen_space_pairs_find_the_brute_force_hits(self, centre, target):
        """Also from inside the scene, where the crown, the boxes and a long wire cross the near plane."""
        scene = make_scene()
        wire = sc.Capsules(np.array([[-3.0, -30.0, 2.5]]), np.array([[3.0, 10.0, 3.5]]), np.array([0.05]), np.array([sc.ROLE_WIRE]), np.full((1, 3), 0.1))
        scene.capsules = sc.Capsules(*(np.concatenate([getattr(scene.capsules, f), getattr(wire, f)]) for f in ("a", "b", "radius", "role", "colour")))
        pose = look_at(torch.tensor(centre), torch.tensor(target), torch.tensor([0.0, 0.0, 1.0])).numpy()
        grid = trace.RayGrid.supersampled(W, H, 2)
        o, d, hits = cast(scene, K, pose, grid)
        brute = trace.closest_hits(scene, o, d, trace.box_pairs(o, d, trace.primitive_bounds(scene), 0.0))
        assert np.array_equal(hits.kind, brute.kind) and np.array_equal(hits.prim, brute.prim)
        assert np.allclose(hits.t, brute.t, equal_nan=True)
        assert len(set(hits.kind.tolist())) >= 4  # ground, boxes, crown, pole or pond all in view


class TestOccluded:
    def test_under_a_box_is_in_shadow_beside_it_is_lit(self):
        scene = make_scene()
        scene.boxes.z0[1] = 0.5  # lifted (roof equipment on stilts): the ground under it is outside it
        points = np.array([[5.0, -3.0, 0.0], [9.0, -3.0, 0.0], [5.0, -3.0, 3.5]])
        sun = np.array([0.0, 0.0, 1.0])
        assert trace.occluded(scene, points, sun).tolist() == [True, False, False]

    def test_slanted_sun_moves_the_shadow(self):
        scene = make_scene()
        sun = np.array([math.cos(math.radians(45)), 0.0, math.sin(math.radians(45))])  # from +x, 45 degrees up
        points = np.array([[3.5, -3.0, 0.0], [3.5, -3.0, 0.2]])  # west of the box (x in 4..6, 3 m tall): its shadow
        assert trace.occluded(scene, points, sun).tolist() == [True, True]
        assert not trace.occluded(scene, np.array([[10.0, -3.0, 0.0]]), sun)[0]


class TestPixelConvention:
    @pytest.mark.parametrize("uv", [(17.8, 11.8), (30.2, 6.6), (5.5, 20.1)])
    def test_a_bright_marker_lands_on_the_pixel_its_projection_is_in(self, uv):
        pose = nadir_pose(20.0)
        u, v = uv
        # back-project (u, v) at depth 19 (the marker's centre 1 m above the ground)
        cam = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0]) * 19.0
        point = pose[:3, :3].T @ (cam - pose[:3, 3])
        scene = make_scene(markers=point[None], marker_radius=0.24 * 19.0 / K[0, 0])  # 0.24 px: inside one pixel
        scene.boxes, scene.capsules, scene.ponds = sc.Boxes(), sc.Capsules(), sc.Ponds()
        frame = render_photo(scene, K, pose, W, H, Day(), QUIET, np.random.default_rng(0))
        brightest = np.unravel_index(np.argmax(frame.radiance.sum(-1)), (H, W))
        assert brightest == (int(math.floor(v)), int(math.floor(u)))
        assert frame.radiance[brightest].sum() > 1.1 * np.median(frame.radiance.sum(-1))
        assert np.allclose(frame.depth[:3, :3], 20.0)  # ground seen straight down: z-depth is the height
        assert 18.8 < frame.depth[brightest] < 20.0  # part marker (19 m), part ground


class TestDeterminism:
    def test_same_seed_same_photo_other_seed_other_noise(self):
        scene = make_scene()
        pose = nadir_pose()
        photo = PhotoWorldParams(supersample=2)
        a = render_photo(scene, K, pose, W, H, Day(), photo, np.random.default_rng(5), np.array([1.0, 0, 0]))
        b = render_photo(scene, K, pose, W, H, Day(), photo, np.random.default_rng(5), np.array([1.0, 0, 0]))
        c = render_photo(scene, K, pose, W, H, Day(), photo, np.random.default_rng(6), np.array([1.0, 0, 0]))
        assert np.array_equal(a.image, b.image)
        assert not np.array_equal(a.image, c.image) and np.array_equal(a.radiance, c.radiance)

    def test_the_world_is_a_function_of_the_seed(self):
        params = preset_params("tiny", image_width=W, image_height=H)
        _, poses_a, scene_a = plan_photo_world(params, PhotoWorldParams())
        _, poses_b, scene_b = plan_photo_world(params, PhotoWorldParams())
        _, _, scene_c = plan_photo_world(params.replace(seed=1), PhotoWorldParams())
        assert torch.equal(poses_a, poses_b)
        assert np.array_equal(scene_a.boxes.centre, scene_b.boxes.centre) and np.array_equal(scene_a.capsules.a, scene_b.capsules.a)
        assert not np.array_equal(scene_a.ellipsoids.centre[:3], scene_c.ellipsoids.centre[:3])

    def test_the_layout_is_the_gaussian_worlds(self):
        from lsgsfw.data.synthetic_uav.generate import plan_scenes

        params = preset_params("tiny", image_width=W, image_height=H)
        gaussian = plan_scenes(params).city.layout
        photo = plan_photo_world(params, PhotoWorldParams())[2].layout
        assert [(b.x0, b.y0, b.height) for b in gaussian.buildings] == [(b.x0, b.y0, b.height) for b in photo.buildings]
        assert np.array_equal(gaussian.trees, photo.trees) and np.array_equal(gaussian.cars, photo.cars)


class TestOtherDay:
    def test_other_day_changes_light_not_geometry(self):
        params = preset_params("tiny", image_width=W, image_height=H)
        photo = PhotoWorldParams()
        camera, poses, scene = plan_photo_world(params, photo)
        days = frame_days(params, photo, len(poses))
        query_day, db_day = days[0], days[1]
        assert query_day.sun_azimuth_deg != db_day.sun_azimuth_deg
        pose = poses[1].numpy()
        a = render_photo(scene, camera.K.numpy(), pose, W, H, db_day, photo, np.random.default_rng(0))
        b = render_photo(scene, camera.K.numpy(), pose, W, H, query_day, photo, np.random.default_rng(0))
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.semantic, b.semantic)
        assert np.abs(a.image - b.image).mean() > 0.02


class TestGridPairs:
    def test_grid_pairs_find_every_box_the_brute_force_finds(self):
        rng = np.random.default_rng(3)
        centre = rng.uniform(-60, 60, (40, 2))
        boxes = sc.Boxes(centre, rng.uniform(3, 12, (40, 2)), np.zeros(40), np.full(40, -0.5), rng.uniform(6, 40, 40),
                         np.full(40, sc.ROLE_BUILDING), np.arange(40), np.full((40, 3), 0.5))
        scene = sc.PhotoScene(sc.Terrain(), boxes, sc.Ellipsoids(), sc.Capsules(), sc.Ponds())
        o = np.column_stack([rng.uniform(-70, 70, (3000, 2)), rng.uniform(0.0, 30.0, 3000)])
        d = rng.normal(size=(3000, 3))
        lo, hi = boxes.aabb()
        rays, prims = trace.grid_pairs(o, d, lo, hi, cell=8.0, max_distance=500.0)
        fast = trace.closest_hits(scene, o, d, {trace.KIND_BOX: (rays, prims)}, t_min=0.05)
        brute = trace.closest_hits(scene, o, d, trace.box_pairs(o, d, {trace.KIND_BOX: (lo, hi)}, 0.05), t_min=0.05)
        assert np.array_equal(fast.kind, brute.kind) and np.array_equal(fast.prim, brute.prim)
        assert (brute.kind == trace.KIND_BOX).sum() > 300  # the test rays do meet boxes
