"""Plugin-level behaviour of the Laplacian refiner: registration, scale awareness, pyramid, stopping."""

import math

import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import center_error, invert_pose, make_pose, rotation_error_deg, so3_exp
from lsgsfw.plugin import create_plugin_system
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.masks import LaplacianMaskConfig
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


class ScaledWorld(MockRenderer):
    """The mock plane in a world scaled by ``factor`` (as a COLMAP model in arbitrary units)."""

    def __init__(self, factor: float) -> None:
        super().__init__()
        self.factor = factor

    def render(self, scene, camera, cam_from_world, background=None):
        unscaled = cam_from_world.clone()
        unscaled[..., :3, 3] = cam_from_world[..., :3, 3] / self.factor
        out = super().render(scene, camera, unscaled, background)
        out.depth = out.depth * self.factor
        return out


def scaled_pose(pose, factor):
    out = pose.clone()
    out[:3, 3] *= factor
    return out


def test_registered_and_built_from_a_dictconfig():
    registry = create_plugin_system(store_in_hydra=False).registry
    refiner = registry.create("refiner", OmegaConf.structured(LaplacianRefinerConfig(iterations=7)))
    assert isinstance(refiner, LaplacianRefiner) and refiner.cfg.iterations == 7


@pytest.mark.parametrize("field,value", [("mask", "sobel"), ("translation_scale", "metres"), ("iterations", 0), ("rotation_pivot", "world"),
                                         ("view_culling_widen", -0.1), ("lr", float("nan")), ("lr", 0.0),
                                         ("lr", float("inf")), ("lr_min", 0.5), ("refine_scale", 0.0), ("min_delta", -1.0)])
def test_bad_settings_are_clear_errors(field, value):
    with pytest.raises(ValueError, match=field):
        LaplacianRefiner(LaplacianRefinerConfig(**{field: value}))


def test_history_starts_at_the_initial_pose_and_matches_the_losses():
    case = plane_refine_case()
    result = LaplacianRefiner(LaplacianRefinerConfig(iterations=30)).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert torch.allclose(result.pose_history[0], case.init_cam_from_world)
    assert result.pose_history.shape == (30, 4, 4) and result.stop_reason == "max_iterations"
    best = result.diagnostics["best_iteration"]
    assert result.best_loss == float(result.loss_history.min()) == float(result.loss_history[best])
    assert torch.allclose(result.cam_from_world, result.pose_history[best])


@pytest.mark.parametrize("pivot", ["camera", "scene"])
def test_both_rotation_pivots_converge_from_the_first_pose(pivot):
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=80, rotation_pivot=pivot, early_stopping=False)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert torch.allclose(result.pose_history[0], case.init_cam_from_world)  # a zero increment is the start
    gt = case.gt_cam_from_world
    assert float(rotation_error_deg(result.cam_from_world, gt)) < 0.2 * float(rotation_error_deg(case.init_cam_from_world, gt))
    assert float(center_error(result.cam_from_world, gt)) < 0.2 * float(center_error(case.init_cam_from_world, gt))


def test_one_render_per_iteration_plus_one_per_level():
    renderer = MockRenderer()
    case = plane_refine_case(renderer)
    calls = renderer.calls
    LaplacianRefiner(LaplacianRefinerConfig(iterations=20, pyramid_levels=2)).refine(case.query, case.camera, case.init_cam_from_world, None, renderer)
    assert renderer.calls - calls == 20 + 2


def test_translation_step_is_scale_aware():
    """The same problem in a world 50x larger follows the same trajectory, scaled."""
    cfg = LaplacianRefinerConfig(iterations=40)
    case = plane_refine_case()
    base = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    factor = 50.0
    scaled = LaplacianRefiner(cfg).refine(case.query, case.camera, scaled_pose(case.init_cam_from_world, factor), None, ScaledWorld(factor))
    assert math.isclose(scaled.diagnostics["depth_scale"], factor * base.diagnostics["depth_scale"], rel_tol=1e-4)
    rot = rotation_error_deg(scaled.cam_from_world, base.cam_from_world)
    ctr = center_error(scaled.cam_from_world, scaled_pose(base.cam_from_world, factor)) / factor
    assert rot < 1e-3 and ctr < 1e-4


def test_without_scale_awareness_large_units_do_not_converge():
    """The ablation that motivates the depth unit: a fixed lr in scene units barely moves a 50x world."""
    factor = 50.0
    case = plane_refine_case()
    init = scaled_pose(case.init_cam_from_world, factor)
    gt = scaled_pose(case.gt_cam_from_world, factor)
    aware = LaplacianRefiner(LaplacianRefinerConfig(iterations=60)).refine(case.query, case.camera, init, None, ScaledWorld(factor))
    fixed = LaplacianRefiner(LaplacianRefinerConfig(iterations=60, translation_scale="none")).refine(case.query, case.camera, init, None, ScaledWorld(factor))
    assert center_error(aware.cam_from_world, gt) < 0.5 * center_error(fixed.cam_from_world, gt)


def test_early_stopping_stops_before_the_last_iteration():
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=200, early_stopping=True, patience=5, min_delta=0.5)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert result.stop_reason == "early_stop" and result.pose_history.shape[0] < 200


@pytest.mark.parametrize("levels_mode", ["last", "all"])
def test_early_stopping_of_coarse_levels_follows_early_stopping_levels(levels_mode):
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=200, pyramid_levels=2, early_stopping=True, patience=5, min_delta=0.5,
                                 early_stopping_levels=levels_mode)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    coarse, fine = result.diagnostics["levels"]
    if levels_mode == "all":  # the coarse level stalls (min_delta 0.5) and hands over early
        assert coarse["handed_over_at"] < coarse["iterations"] - 1 and "handed_over_at" not in fine
    else:
        assert "handed_over_at" not in coarse
    assert result.stop_reason == "early_stop"
    assert result.diagnostics["best_iteration"] > coarse.get("handed_over_at", coarse["iterations"] - 1)  # from the fine level


def test_unknown_early_stopping_levels_is_rejected():
    with pytest.raises(ValueError, match="early_stopping_levels"):
        LaplacianRefiner(LaplacianRefinerConfig(early_stopping_levels="coarse"))


def test_pyramid_levels_run_coarse_to_fine():
    case = plane_refine_case()
    result = LaplacianRefiner(LaplacianRefinerConfig(iterations=21, pyramid_levels=2, level_split=[], refine_scale=1.0)).refine(
        case.query, case.camera, case.init_cam_from_world, None, MockRenderer()
    )
    levels = result.diagnostics["levels"]
    assert [level["size"] for level in levels] == [[32, 24], [64, 48]]
    assert [level["iterations"] for level in levels] == [10, 11]
    assert result.diagnostics["best_iteration"] >= 10  # the best pose comes from the finest level


def test_level_split_sets_the_iterations_per_level():
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=14, pyramid_levels=2, level_split=[3.0, 4.0], early_stopping=False)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert [level["iterations"] for level in result.diagnostics["levels"]] == [6, 8]
    assert result.pose_history.shape[0] == 14


@pytest.mark.parametrize("split", [[1.0], [1.0, 2.0, 3.0], [0.0, 1.0]])
def test_level_split_needs_one_positive_weight_per_level(split):
    with pytest.raises(ValueError, match="level_split"):
        LaplacianRefiner(LaplacianRefinerConfig(iterations=12, pyramid_levels=2, level_split=split))


def test_mask_fraction_is_reported():
    case = plane_refine_case()
    result = LaplacianRefiner(LaplacianRefinerConfig(iterations=2, mask=LaplacianMaskConfig(tau=0.5))).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    level = result.diagnostics["levels"][0]
    assert 0.3 < level["mask_fraction"] < 0.7 and level["kept_patches"] < level["total_patches"]


def test_low_alpha_pixels_are_ignored():
    """Where the map ends the render is background; with the alpha-validity mask those pixels do not enter the loss."""
    renderer = MockRenderer(extent=1.0)
    case = plane_refine_case(renderer)
    result = LaplacianRefiner(LaplacianRefinerConfig(iterations=2, mask="alpha_valid")).refine(case.query, case.camera, case.init_cam_from_world, None, renderer)
    level = result.diagnostics["levels"][0]
    assert level["valid_fraction"] < 1.0 and math.isclose(level["mask_fraction"], level["valid_fraction"], rel_tol=1e-6)


def test_photometric_normalisation_undoes_an_exposure_change():
    """A darker, lower-contrast query (another day) converges with normalisation, as the unchanged one does."""
    case = plane_refine_case()
    darker = (0.7 * case.query + 0.05).clamp(0, 1)
    cfg = LaplacianRefinerConfig(iterations=60)
    result = LaplacianRefiner(cfg).refine(darker, case.camera, case.init_cam_from_world, None, MockRenderer())
    rot0 = float(rotation_error_deg(case.init_cam_from_world, case.gt_cam_from_world))
    assert float(rotation_error_deg(result.cam_from_world, case.gt_cam_from_world)) < 0.3 * rot0
    raw = LaplacianRefiner(LaplacianRefinerConfig(iterations=60, mask=LaplacianMaskConfig(standardize=False))).refine(
        darker, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert rotation_error_deg(result.cam_from_world, case.gt_cam_from_world) < rotation_error_deg(raw.cam_from_world, case.gt_cam_from_world)


class MovedWorld(MockRenderer):
    """The mock plane moved rigidly by ``moved_from_world`` ``[4, 4]``: a world point ``p`` sits at
    ``moved_from_world @ p``, so a camera at ``cam_from_moved`` sees what ``cam_from_moved @ moved_from_world``
    sees in the original world."""

    def __init__(self, moved_from_world: torch.Tensor) -> None:
        super().__init__()
        self.moved_from_world = moved_from_world

    def render(self, scene, camera, cam_from_world, background=None):
        cam_from_original = cam_from_world @ self.moved_from_world.to(cam_from_world.dtype)
        return super().render(scene, camera, cam_from_original, background)


@pytest.mark.parametrize("pivot", ["camera", "scene"])
def test_trajectory_does_not_depend_on_the_world_frame(pivot):
    """The increment acts on the camera side (``exp(xi) @ cam_from_world``): refining from
    ``init @ G^-1`` in a world moved by ``G`` renders the same images, so every pose of the history
    is the original one times ``G^-1``. A world-side increment (``cam_from_world @ exp(xi)``) would
    turn about world axes, which ``G`` changes, and the two histories would part."""
    moved_from_world = make_pose(so3_exp(torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)), torch.tensor([2.0, -1.0, 0.5], dtype=torch.float64))
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=8, rotation_pivot=pivot, early_stopping=False)  # both pyramid levels
    original = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    init_in_moved = case.init_cam_from_world @ invert_pose(moved_from_world)
    moved = LaplacianRefiner(cfg).refine(case.query, case.camera, init_in_moved, None, MovedWorld(moved_from_world))
    assert moved.pose_history.shape == original.pose_history.shape == (8, 4, 4)
    assert (original.pose_history[-1] - original.pose_history[0]).abs().max() > 1e-2  # the pose did move
    # float32 renders: the histories agree to ~1e-8; a world-side increment parts them by ~1e-2
    torch.testing.assert_close(moved.pose_history @ moved_from_world, original.pose_history, rtol=0.0, atol=1e-6)


class PixelSubsetMock(MockRenderer):
    """Test double of a renderer that declares ``renders_pixel_subsets``: it records the ``pixels`` it is
    handed and fills every other pixel with noise, which the refinement must never read."""

    renders_pixel_subsets = True

    def __init__(self) -> None:
        super().__init__()
        self.received: list[torch.Tensor] = []
        self.noise = torch.Generator().manual_seed(7)

    def render(self, scene, camera, cam_from_world, background=None, *, pixels=None):
        out = super().render(scene, camera, cam_from_world, background)
        if pixels is not None:
            self.received.append(pixels)
            noise = torch.rand(out.rgb.shape, generator=self.noise, dtype=out.rgb.dtype)
            out.rgb = torch.where(pixels[..., None], out.rgb, noise)
            out.depth = torch.where(pixels, out.depth, torch.full_like(out.depth, 7.0))
            out.alpha = torch.where(pixels, out.alpha, torch.zeros_like(out.alpha))
        return out


@pytest.mark.parametrize("window", [0, 9])
def test_a_renderer_of_pixel_subsets_gets_the_mask_and_the_same_poses_come_out(window):
    cfg = LaplacianRefinerConfig(iterations=30, pyramid_levels=2, early_stopping=False, standardize_window=window)
    case = plane_refine_case(MockRenderer())
    plain = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    subset_renderer = PixelSubsetMock()
    subset = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, subset_renderer)
    assert torch.equal(subset.pose_history, plain.pose_history) and torch.equal(subset.cam_from_world, plain.cam_from_world)
    assert len(subset_renderer.received) == 30  # every iteration, not the levels' first renders
    fractions = [float(p.float().mean()) for p in subset_renderer.received]
    assert 0.0 < min(fractions) and max(fractions) < 1.0  # the mask, not the whole image
    off = PixelSubsetMock()
    LaplacianRefiner(LaplacianRefinerConfig(**{**vars(cfg), "render_mask_only": False})).refine(
        case.query, case.camera, case.init_cam_from_world, None, off)
    assert off.received == []


def test_view_culling_renders_the_seen_part_and_refines_to_the_same_poses():
    """refiner.view_culling: the renders read only the Gaussians that may reach the view (a second,
    far copy of the ground is never read) and the refinement is the same as on the whole map."""
    from dataclasses import replace

    from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera
    from lsgsfw_plugins.renderer_compiled.renderer import CompiledRenderer

    ground = ground_grid_scene(size=24, spacing=0.25)
    far = replace(ground, means=ground.means + torch.tensor([40.0, 0.0, 0.0]))
    scene = replace(ground, **{name: torch.cat([getattr(ground, name), getattr(far, name)]) for name in ("means", "quats", "scales", "opacities", "sh")})
    camera, renderer = tiny_camera(40, 30, fov_deg=60), CompiledRenderer()
    truth = nadir_pose(2.0, 0.2, -0.1)
    query = renderer.render(scene, camera, truth).rgb
    start = make_pose(so3_exp(torch.tensor([0.02, -0.015, 0.01], dtype=torch.float64)), torch.tensor([0.05, -0.04, 0.03], dtype=torch.float64)) @ truth.double()
    cfg = LaplacianRefinerConfig(iterations=40, early_stopping=False)
    culled = LaplacianRefiner(cfg).refine(query, camera, start, scene, renderer)
    whole = LaplacianRefiner(LaplacianRefinerConfig(**{**vars(cfg), "view_culling": False})).refine(query, camera, start, scene, renderer)
    assert torch.allclose(culled.pose_history, whole.pose_history, atol=1e-9)
    info = culled.diagnostics["view_culling"]
    assert info["built"] >= 1 and info["of"] == 2 * ground.means.shape[0] and info["gaussians"] <= ground.means.shape[0]
    assert "view_culling" not in whole.diagnostics
    assert float(rotation_error_deg(culled.pose_history[-1], start)) > 0.1  # a trajectory that went somewhere is compared
