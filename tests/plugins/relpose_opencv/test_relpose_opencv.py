"""Unit tests of relpose_opencv: model selection on synthetic correspondences, registration."""

import numpy as np
import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import rotation_angle_deg, so3_exp
from lsgsfw.plugin import create_plugin_system
from lsgsfw.interfaces import RelPose
from lsgsfw.testing import tiny_camera
from lsgsfw.testing.contracts.relpose import render_pair
from lsgsfw_plugins.relpose_opencv.config import OpenCVRelPoseConfig
from lsgsfw_plugins.relpose_opencv.relpose import OpenCVRelPose
from lsgsfw_plugins.relpose_opencv.two_view import Matches, fit_essential, select_model

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def project(points: np.ndarray) -> np.ndarray:
    pixels = points @ K.T
    return pixels[:, :2] / pixels[:, 2:3]


def synthetic_matches(points_ref: np.ndarray, rotvec, translation, noise_px=0.0, seed=0) -> Matches:
    """Pixels of 3D points seen by the reference and by a query with X_q = R X_r + t."""
    R = so3_exp(torch.tensor(rotvec, dtype=torch.float64)).numpy()
    points_query = points_ref @ R.T + np.asarray(translation)
    rng = np.random.default_rng(seed)
    ref_px = project(points_ref) + rng.normal(0, noise_px, (len(points_ref), 2))
    query_px = project(points_query) + rng.normal(0, noise_px, (len(points_ref), 2))
    return Matches(ref_px, query_px, K, K)


def random_points(n=300, seed=0, planar=False):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-4, 4, (n, 2))
    z = np.full((n, 1), 10.0) if planar else rng.uniform(6, 14, (n, 1))
    return np.concatenate([xy, z], axis=1)


def angle_deg(Ra, Rb):
    return np.degrees(np.arccos(np.clip((np.trace(Ra @ Rb.T) - 1) / 2, -1, 1)))


def test_essential_model_returns_query_from_ref():
    rotvec, t = [0.03, -0.05, 0.02], np.array([1.0, 0.2, 0.1])
    matches = synthetic_matches(random_points(), rotvec, t, noise_px=0.3)
    model = fit_essential(matches, 1.0 / 300.0, 0.9999, 10000)
    R_gt = so3_exp(torch.tensor(rotvec, dtype=torch.float64)).numpy()
    assert model.kind == "essential"
    assert angle_deg(model.rotation, R_gt) < 0.3
    assert np.dot(model.translation, t / np.linalg.norm(t)) > 0.99  # the direction, not its opposite


def test_non_planar_scene_selects_the_essential_matrix():
    matches = synthetic_matches(random_points(), [0.01, 0.04, -0.02], [1.5, 0.0, 0.3], noise_px=0.3)
    model = select_model(matches, 1.0, 0.9999, 10000, 0.9)
    assert model.kind == "essential"


def test_planar_scene_selects_the_homography_with_the_true_motion():
    rotvec, t = [0.02, -0.03, 0.01], np.array([1.0, 0.5, 0.2])
    matches = synthetic_matches(random_points(planar=True), rotvec, t, noise_px=0.2)
    model = select_model(matches, 1.0, 0.9999, 10000, 0.9)
    assert model.kind == "homography"
    assert angle_deg(model.rotation, so3_exp(torch.tensor(rotvec, dtype=torch.float64)).numpy()) < 0.3
    assert np.dot(model.translation, t / np.linalg.norm(t)) > 0.98


def test_pure_rotation_selects_the_rotation_only_model():
    rotvec = [0.02, 0.05, -0.03]
    matches = synthetic_matches(random_points(), rotvec, [0.0, 0.0, 0.0], noise_px=0.2)
    model = select_model(matches, 1.0, 0.9999, 10000, 0.9)
    assert model.kind == "rotation"
    assert np.allclose(model.translation, 0.0)
    assert angle_deg(model.rotation, so3_exp(torch.tensor(rotvec, dtype=torch.float64)).numpy()) < 0.1


def test_estimate_returns_query_from_ref_with_its_translation():
    """Through ``estimate`` (not only the model fit): the returned pose maps reference-camera points
    to query-camera points, rotation and translation direction both, on renders with a known pose."""
    pair = render_pair([0.02, -0.03, 0.04], [6.0, 2.0, -4.0])  # 3.1 deg and a 7.5-unit move at 40 units
    estimate = OpenCVRelPose(OpenCVRelPoseConfig()).estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)
    assert estimate.confidence > 0.5
    R_est, t_est = estimate.query_from_ref[:3, :3].double(), estimate.query_from_ref[:3, 3].double()
    R_gt, t_gt = pair.query_from_ref[:3, :3], pair.query_from_ref[:3, 3]
    assert float(rotation_angle_deg(R_est @ R_gt.T)) < 0.5  # the inverse would be off by 6.2 deg
    assert float(t_est @ (t_gt / t_gt.norm())) > 0.99  # the opposite direction would give -1


def test_too_few_matches_gives_a_reasoned_low_confidence_result():
    camera = tiny_camera(64, 48)
    checker = ((torch.arange(64)[None, :] // 32 + torch.arange(48)[:, None] // 24) % 2).float()
    image = checker[..., None].repeat(1, 1, 3)
    estimate = OpenCVRelPose(OpenCVRelPoseConfig()).estimate(image, camera, image, camera)
    assert estimate.confidence == 0.0
    assert "too few" in estimate.diagnostics["reason"]
    assert torch.equal(estimate.query_from_ref, torch.eye(4, dtype=torch.float64))


def test_non_finite_pixels_do_not_crash():
    camera = tiny_camera(64, 48)
    image = torch.full((48, 64, 3), float("nan"))
    estimate = OpenCVRelPose(OpenCVRelPoseConfig()).estimate(image, camera, image, camera)
    assert estimate.confidence == 0.0


def test_query_features_are_computed_once_per_query(monkeypatch):
    import lsgsfw_plugins.relpose_opencv.relpose as module

    calls = []
    real = module.detect_sift
    monkeypatch.setattr(module, "detect_sift", lambda gray, *args: calls.append(gray.sum()) or real(gray, *args))
    camera = tiny_camera(64, 48)
    g = torch.Generator().manual_seed(0)
    query, ref_a, ref_b = (torch.rand(48, 64, 3, generator=g) for _ in range(3))
    relpose = OpenCVRelPose(OpenCVRelPoseConfig())
    relpose.estimate(query, camera, ref_a, camera)
    relpose.estimate(query.clone(), camera, ref_b, camera)  # same pixels: the query's SIFT is reused
    assert len(calls) == 3
    relpose.estimate(ref_a, camera, ref_b, camera)  # another query: computed again
    assert len(calls) == 5


def test_registered_as_relpose_opencv_with_its_schema():
    system = create_plugin_system(store_in_hydra=False)
    entry = system.registry.get("relpose", "opencv")
    assert entry.schema is OpenCVRelPoseConfig
    cfg = OmegaConf.structured(OpenCVRelPoseConfig(ratio=0.7))
    component = system.registry.create("relpose", cfg)
    assert isinstance(component, RelPose) and component.cfg.ratio == 0.7


def test_yaml_option_composes():
    from hydra import compose, initialize_config_module

    from lsgsfw.plugin import get_plugin_system
    from lsgsfw.config import store_framework_configs

    store_framework_configs()
    get_plugin_system()
    with initialize_config_module(config_module="lsgsfw_conf", version_base=None):
        cfg = compose(config_name="relpose/opencv", overrides=["relpose.ratio=0.75"])
    assert cfg.relpose.name == "opencv" and cfg.relpose.ratio == 0.75
