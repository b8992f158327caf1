"""The `pnp` searcher on the mock renderer's detailed plane (a test double with exact depth)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lsgsfw.geometry import camera_center, look_at, rotation_error_deg
from lsgsfw.testing.contracts.searcher import plane_search_problem
from lsgsfw.testing.mock_renderer import MockRenderer
from lsgsfw.testing.scenes import ground_grid_scene, tiny_camera
from lsgsfw_plugins.search_pnp.config import PnPSearchConfig
from lsgsfw.features import match_descriptors as match
from lsgsfw_plugins.search_pnp.pnp import depth_step, lift_to_world, solve_pnp
from lsgsfw_plugins.search_pnp.searcher import PnPSearcher, standardized_l1


@pytest.fixture
def renderer():
    return MockRenderer(detail=True)


@pytest.fixture
def scene():
    return ground_grid_scene(size=4)  # ignored by the mock renderer


@pytest.fixture
def camera():
    return tiny_camera(320, 240)


def test_lift_to_world_inverts_the_projection(renderer, camera):
    """Pixels lifted with the rendered depth lie on the plane z = 0 and reproject to themselves."""
    pose = look_at(torch.tensor([0.5, -2.0, 3.0]), torch.tensor([0.0, 0.5, 0.0]))
    out = renderer.render(None, camera, pose)
    pixels = np.array([[10.5, 20.5], [160.0, 120.0], [300.25, 200.75]])
    points, valid = lift_to_world(pixels, out.depth, out.alpha, camera, pose, min_alpha=0.5)
    assert valid.all()
    assert np.allclose(points[:, 2], 0.0, atol=0.05)  # depth is per pixel (nearest), not per sub-pixel
    K = camera.K.double().numpy()
    in_cam = points @ pose[:3, :3].numpy().T + pose[:3, 3].numpy()
    reprojected = in_cam[:, :2] / in_cam[:, 2:] * np.diag(K)[:2] + K[:2, 2]
    assert np.abs(reprojected - pixels).max() < 0.75


def test_lift_to_world_drops_keypoints_on_an_occluding_edge(camera):
    """A depth map with a step (a roof edge at 60 m in front of ground at 90 m): keypoints within one
    pixel of the step are dropped when max_depth_step is set, and kept (as blends) when it is inf."""
    depth = torch.full((camera.height, camera.width), 90.0, dtype=torch.float64)
    depth[:, :100] = 60.0
    alpha = torch.ones_like(depth)
    pixels = np.array([[50.5, 100.5], [99.5, 100.5], [100.5, 100.5], [200.5, 100.5]])
    step = depth_step(depth.numpy())
    assert step[100, 98] == 0.0 and step[100, 99] == pytest.approx(0.5) and step[100, 100] == pytest.approx(0.5)
    pose = torch.eye(4, dtype=torch.float64)
    _, valid_all = lift_to_world(pixels, depth, alpha, camera, pose, min_alpha=0.5)
    _, valid = lift_to_world(pixels, depth, alpha, camera, pose, min_alpha=0.5, max_depth_step=0.05)
    assert valid_all.tolist() == [True, True, True, True]
    assert valid.tolist() == [True, False, False, True]


def test_solve_pnp_recovers_a_known_pose(camera):
    """Exact correspondences far from the origin (UAV scenes are in metres): the pose comes back."""
    rng = np.random.default_rng(0)
    gt = look_at(torch.tensor([500.0, 300.0, 90.0]), torch.tensor([510.0, 305.0, 0.0]))
    points = np.column_stack([rng.uniform(470, 550, 200), rng.uniform(270, 340, 200), rng.uniform(-3, 8, 200)])
    in_cam = points @ gt[:3, :3].numpy().T + gt[:3, 3].numpy()
    K = camera.K.double().numpy()
    pixels = in_cam[:, :2] / in_cam[:, 2:] * np.diag(K)[:2] + K[:2, 2]
    keep = (pixels[:, 0] > 0) & (pixels[:, 0] < camera.width) & (pixels[:, 1] > 0) & (pixels[:, 1] < camera.height)
    pixels[:20] += rng.uniform(-40, 40, (20, 2))  # outliers
    solution = solve_pnp(points[keep], pixels[keep], camera, 2.0, 1000, 0.999, 0)
    assert solution is not None
    assert float(rotation_error_deg(solution.cam_from_world, gt)) < 1e-3
    assert float((camera_center(solution.cam_from_world) - camera_center(gt)).norm()) < 1e-2


def test_search_recovers_pose_from_a_distant_reference(renderer, camera, scene):
    """Unlike the 1D search, PnP also corrects the rotation: a 12 deg wrong relative rotation does not matter."""
    case = plane_search_problem(renderer, camera, rotation_error_deg=12.0)
    result = PnPSearcher(PnPSearchConfig()).search(case.problem, scene, renderer)
    assert float(rotation_error_deg(result.cam_from_world, case.gt_cam_from_world)) < 0.2
    assert float((camera_center(result.cam_from_world) - camera_center(case.gt_cam_from_world)).norm()) < 0.01 * case.gt_distance
    assert result.diagnostics["num_inliers"] >= PnPSearchConfig().min_inliers
    assert result.candidate_centers.shape == (1, 3)


def test_search_refuses_a_featureless_candidate(camera, scene):
    """A render with no texture gives no correspondences: a ValueError names the reason."""
    flat = MockRenderer(detail=False)
    case = plane_search_problem(flat, camera)
    case.problem.ref_render.rgb[:] = 0.5
    with pytest.raises(ValueError, match="PnP"):
        PnPSearcher(PnPSearchConfig()).search(case.problem, scene, flat)


def test_reference_photo_is_matched_instead_of_the_render(renderer, camera, scene):
    """reference=photo matches the query with the database photo and lifts with the render's depth: a
    candidate whose render lost its texture (a poorly reconstructed map) still gives the pose from its
    photo, and the render-matching default refuses it unless the problem carries the photo (the
    pipeline's retry_search_with_photo)."""
    case = plane_search_problem(renderer, camera, rotation_error_deg=5.0)
    case.problem.ref_image = case.problem.ref_render.rgb.clone()  # the photo: what the map should have shown
    case.problem.ref_render.rgb[:] = 0.5
    searcher = PnPSearcher(PnPSearchConfig(reference="photo", rounds=1))
    assert searcher.uses_reference_photo and not PnPSearcher(PnPSearchConfig()).uses_reference_photo
    result = searcher.search(case.problem, scene, renderer)
    assert float(rotation_error_deg(result.cam_from_world, case.gt_cam_from_world)) < 0.2
    assert result.diagnostics["rounds"][0]["reference"] == "photo"
    default = PnPSearcher(PnPSearchConfig(rounds=1))
    assert default.accepts_reference_photo
    with pytest.raises(ValueError, match="PnP"):
        default.search(dataclasses.replace(case.problem, ref_image=None), scene, renderer)
    retried = default.search(case.problem, scene, renderer)
    assert retried.diagnostics["rounds"][0]["reference"] == "photo"
    assert float(rotation_error_deg(retried.cam_from_world, case.gt_cam_from_world)) < 0.2


def test_an_unknown_reference_is_a_clear_error():
    with pytest.raises(ValueError, match="searcher.reference"):
        PnPSearcher(PnPSearchConfig(reference="database"))


def test_standardized_l1_ignores_exposure_and_ranks_alignment(renderer, camera):
    pose = look_at(torch.tensor([0.5, -2.0, 3.0]), torch.tensor([0.0, 0.5, 0.0]))
    moved = look_at(torch.tensor([0.9, -2.0, 3.0]), torch.tensor([0.4, 0.5, 0.0]))
    out = renderer.render(None, camera, pose)
    query = (out.rgb * 0.6 + 0.1).clamp(0, 1)  # another exposure
    aligned = standardized_l1(out.rgb, out.alpha, query, 0.5)
    assert aligned < 1e-4
    assert standardized_l1(renderer.render(None, camera, moved).rgb, out.alpha, query, 0.5) > 0.1


def test_mutual_matching_drops_one_sided_matches():
    a = np.array([[1.0, 0.0], [0.9, 0.1], [0.0, 1.0]], dtype=np.float32)
    b = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]], dtype=np.float32)
    assert sorted(map(tuple, match(a, b, ratio=0.9, mutual=False).tolist())) == [(0, 0), (1, 0), (2, 1)]
    assert sorted(map(tuple, match(a, b, ratio=0.9, mutual=True).tolist())) == [(0, 0), (2, 1)]


def test_pose_check_solves_again_at_the_phase2_pose_and_rejects_what_its_matches_do_not_explain(renderer, camera, scene):
    """The check (pipeline.refine_check_chi2) matches the query with the render at the Phase-2 pose;
    its best pose is the truth up to the matches' noise, which it accepts, and a 1 deg tilt it rejects."""
    from lsgsfw.geometry import se3_exp

    truth = look_at(torch.tensor([0.3, -1.6, 2.6]), torch.tensor([0.8, 0.4, 0.0])).double()
    query = renderer.render(scene, camera, truth).rgb
    phase2 = se3_exp(torch.tensor([0.02, -0.01, 0.0, 0.0, 0.01, 0.0], dtype=torch.float64)) @ truth
    check = PnPSearcher(PnPSearchConfig()).pose_check(query, camera, phase2, scene, renderer)
    assert check is not None and check.points_world.shape[0] >= PnPSearchConfig().min_inliers
    assert float(rotation_error_deg(check.best, truth)) < 0.1
    assert check.chi2(truth) < 16.8
    tilted = se3_exp(torch.tensor([0.0, 0.0, 0.0, 0.0, np.radians(1.0), 0.0], dtype=torch.float64)) @ truth
    assert check.chi2(tilted) > 100.0
    flat = MockRenderer(detail=False)  # no texture: no correspondences, no check
    assert PnPSearcher(PnPSearchConfig()).pose_check(torch.full_like(query, 0.5), camera, phase2, scene, flat) is None
