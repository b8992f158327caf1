"""Plugin-level behaviour of the photometric searcher: registration, scaling, point clouds, guards."""

import math

import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import camera_center
from lsgsfw.plugin import create_plugin_system
from lsgsfw.testing import MockRenderer, tiny_camera
from lsgsfw.testing.contracts.searcher import plane_search_problem
from lsgsfw.types import RenderOutput
from lsgsfw_plugins.search_photometric.config import AuthorsReprojectionSearchConfig, PhotometricSearchConfig
from lsgsfw_plugins.search_photometric.point_cloud import backproject_render, reprojection_mse
from lsgsfw.imaging import scale_image_and_camera
from lsgsfw_plugins.search_photometric.searcher import AuthorsReprojectionSearcher, PhotometricSearcher


def test_registered_and_built_from_a_dictconfig():
    registry = create_plugin_system(store_in_hydra=False).registry
    cfg = OmegaConf.structured(PhotometricSearchConfig(search_scale=0.5))
    searcher = registry.create("searcher", cfg)
    assert isinstance(searcher, PhotometricSearcher) and searcher.cfg.search_scale == 0.5


def test_both_searches_are_registered_components():
    registry = create_plugin_system(store_in_hydra=False).registry
    assert isinstance(registry.create("searcher", "photometric"), PhotometricSearcher)
    authors = registry.create("searcher", {"name": "authors_reprojection", "window": 7})
    assert isinstance(authors, AuthorsReprojectionSearcher) and authors.cfg.window == 7


def test_the_old_variant_key_names_the_searcher_that_replaced_it():
    from hydra import compose, initialize_config_module

    from lsgsfw.config import store_framework_configs
    from lsgsfw.errors import user_error_line
    from lsgsfw.plugin import get_plugin_system

    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        with pytest.raises(Exception) as info:
            compose("config", overrides=["searcher=photometric", "searcher.variant=authors"])
    assert "searcher=authors_reprojection" in user_error_line(info.value)


def test_search_long_side_caps_the_search_resolution():
    case = plane_search_problem()
    capped = PhotometricSearcher(PhotometricSearchConfig(search_long_side=32)).search(case.problem, None, MockRenderer())
    larger = PhotometricSearcher(PhotometricSearchConfig(search_long_side=1600)).search(case.problem, None, MockRenderer())
    assert capped.diagnostics["search_size"] == [32, 24]
    assert larger.diagnostics["search_size"] == [case.problem.camera.width, case.problem.camera.height]  # never upscaled


def test_invalid_anchor_depth_is_a_clear_error():
    case = plane_search_problem()
    case.problem.anchor_depth = 0.0
    with pytest.raises(ValueError, match="anchor"):
        PhotometricSearcher().search(case.problem, None, MockRenderer())


def test_scaling_keeps_image_and_camera_consistent():
    camera = tiny_camera(64, 48)
    image = torch.rand(48, 64, 3)
    small_image, small_camera = scale_image_and_camera(image, camera, 0.5)
    assert small_image.shape == (24, 32, 3)
    assert (small_camera.width, small_camera.height) == (32, 24)
    assert math.isclose(small_camera.fx, camera.fx / 2) and math.isclose(small_camera.cx, camera.cx / 2)


def test_scaling_of_a_mock_render_matches_rendering_at_low_resolution():
    renderer = MockRenderer()
    case = plane_search_problem(renderer)
    small_query, small_camera = scale_image_and_camera(case.problem.query, case.problem.camera, 0.5)
    direct = renderer.render(None, small_camera, case.gt_cam_from_world).rgb.float()
    assert (small_query - direct).abs().mean() < 0.03


def test_candidates_are_rendered_in_chunks_of_batch_size():
    renderer = MockRenderer()
    case = plane_search_problem(renderer)
    calls = renderer.calls
    PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5, batch_size=8)).search(case.problem, None, renderer)
    assert renderer.calls - calls == math.ceil(31 / 8)


def test_candidates_follow_the_paper_formula():
    case = plane_search_problem()
    result = PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5)).search(case.problem, None, MockRenderer())
    centres = result.candidate_centers
    assert centres.shape == (31, 3)
    distances = (centres - case.problem.anchor_world).norm(dim=1)
    d_p = case.problem.anchor_depth
    assert torch.allclose(distances, torch.linspace(0.2 * d_p, 2.0 * d_p, 31, dtype=torch.float64))
    # with the central query pixel the direction v is the optical axis
    axis = case.problem.query_rotation[2]
    assert torch.allclose((case.problem.anchor_world - centres[0]) / distances[0], axis, atol=1e-9)


def test_search_loss_is_the_plain_l1_at_the_selected_pose():
    renderer = MockRenderer()
    case = plane_search_problem(renderer)
    cfg = PhotometricSearchConfig(search_scale=0.5, min_alpha=0.5)
    result = PhotometricSearcher(cfg).search(case.problem, None, renderer)
    query, camera = scale_image_and_camera(case.problem.query, case.problem.camera, 0.5)
    render = renderer.render(None, camera, result.cam_from_world.float()).rgb
    assert math.isclose(result.loss, float((render - query).abs().mean()), rel_tol=1e-4)


def test_authors_reprojection_searches_along_the_optical_axis_without_rendering_candidates():
    renderer = MockRenderer()
    case = plane_search_problem(renderer)
    calls = renderer.calls
    result = AuthorsReprojectionSearcher(AuthorsReprojectionSearchConfig(search_scale=0.5)).search(case.problem, None, renderer)
    assert renderer.calls - calls == 1  # only the comparable loss at the selected pose
    assert result.candidate_centers.shape == (50, 3)
    offsets = case.problem.anchor_world - result.candidate_centers
    axis = case.problem.query_rotation[2]
    assert torch.allclose(offsets / offsets.norm(dim=1, keepdim=True), axis.expand(50, 3), atol=1e-9)
    error = (camera_center(result.cam_from_world) - camera_center(case.gt_cam_from_world)).norm()
    assert error < 0.1 * case.gt_distance


def test_backprojection_reprojects_onto_the_same_pixels():
    renderer = MockRenderer()
    case = plane_search_problem(renderer)
    problem = case.problem
    points, colours = backproject_render(problem.ref_render, problem.ref_camera, problem.ref_cam_from_world, 0.5)
    assert points.shape == colours.shape and points.shape[1] == 3
    assert points[:, 2].abs().max() < 1e-9  # the plane z = 0
    ref_center = camera_center(problem.ref_cam_from_world)
    mse, counts = reprojection_mse(points, colours, problem.ref_cam_from_world[:3, :3], ref_center[None], problem.ref_camera,
                                   problem.ref_render.rgb.double())
    assert counts[0] == points.shape[0] and mse[0] < 1e-10


def test_empty_reference_render_fails_clearly_in_the_authors_search():
    case = plane_search_problem()
    ref = case.problem.ref_render
    case.problem.ref_render = RenderOutput(ref.rgb, torch.zeros_like(ref.depth), torch.zeros_like(ref.alpha))
    with pytest.raises(RuntimeError, match="back-project"):
        AuthorsReprojectionSearcher().search(case.problem, None, MockRenderer())


class NanAfter(MockRenderer):
    """Renders NaN for every candidate batch after the first ``good`` calls."""

    def __init__(self, good: int) -> None:
        super().__init__()
        self.good = good

    def render(self, scene, camera, cam_from_world, background=None):
        out = super().render(scene, camera, cam_from_world, background)
        if self.calls > self.good:
            out.rgb = torch.full_like(out.rgb, float("nan"))
        return out


def test_non_finite_candidate_renders_are_never_selected():
    case = plane_search_problem()
    result = PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5, batch_size=8)).search(case.problem, None, NanAfter(good=2))
    index = result.diagnostics["selected_index"]
    assert index < 16 and math.isfinite(result.loss)


def test_all_non_finite_renders_fail_clearly():
    case = plane_search_problem()
    with pytest.raises(RuntimeError, match="non-finite"):
        PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5)).search(case.problem, None, NanAfter(good=0))


def test_raw_paper_form_picks_the_steepest_flank_on_the_plane():
    """Measured behaviour of the paper's un-normalised score (why `normalize` defaults to True):
    losses ~0.1 make beta / (grad + eps) dominate, so the steepest flank wins over the minimum."""
    case = plane_search_problem()
    raw = PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5, normalize=False)).search(case.problem, None, MockRenderer())
    normalised = PhotometricSearcher(PhotometricSearchConfig(search_scale=0.5)).search(case.problem, None, MockRenderer())
    assert normalised.diagnostics["selected_index"] == normalised.diagnostics["argmin_loss_index"]
    assert raw.diagnostics["selected_index"] != raw.diagnostics["argmin_loss_index"]
    assert raw.loss > normalised.loss
