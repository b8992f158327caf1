"""The Phase-3 term against database photos warped through the map's depth (reference_photos.py)."""

import torch

from lsgsfw.geometry import center_error, look_at
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case, tiny_camera
from lsgsfw.types import View
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.reference_photos import ReferencePhoto, pixel_rays, warp_reference
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


class ColourShiftedMap(MockRenderer):
    """A test double for a map whose geometry is right and whose colours are not: the plane's
    texture is drawn ``shift`` units to the side, the depth is the true one. A render-only loss is
    then lowest at a pose moved by the shift."""

    def __init__(self, shift: float) -> None:
        super().__init__()
        self.shift = shift

    def render(self, scene, camera, cam_from_world, background=None):
        true = super().render(scene, camera, cam_from_world, background)
        moved = cam_from_world.clone()
        moved[..., :3, 3] = moved[..., :3, 3] + moved[..., :3, 0] * self.shift  # world x-translation of the camera
        shifted = super().render(scene, camera, moved, background)
        true.rgb = shifted.rgb
        return true


def _view(name, camera, cam_from_world, renderer=MockRenderer()):
    return View(name, camera, cam_from_world, image=renderer.render(None, camera, cam_from_world).rgb.float())


def test_pixel_rays_go_through_the_pixel_centres():
    camera = tiny_camera(8, 6)
    rays = pixel_rays(camera)
    assert rays.shape == (6, 8, 3)
    assert torch.allclose(rays[0, 0], torch.tensor([(0.5 - camera.cx) / camera.fx, (0.5 - camera.cy) / camera.fy, 1.0], dtype=torch.float64))


def test_a_warped_photo_reproduces_the_view_it_is_warped_into():
    camera = tiny_camera(64, 48)
    renderer = MockRenderer()
    query_pose = look_at(torch.tensor([0.3, -1.6, 2.6]), torch.tensor([0.2, 0.4, 0.0]))
    reference_pose = look_at(torch.tensor([0.6, -1.3, 2.5]), torch.tensor([0.3, 0.5, 0.0]))
    query = renderer.render(None, camera, query_pose)
    reference = ReferencePhoto("ref", renderer.render(None, camera, reference_pose).rgb, camera, reference_pose)
    warped, inside = warp_reference(reference, pixel_rays(camera), query.depth, query_pose)
    assert inside.float().mean() > 0.5 and not inside.all()  # the views overlap in part
    error = (warped - query.rgb).abs()[inside]
    assert float(error.mean()) < 0.01, float(error.mean())


def test_the_warp_is_differentiable_in_the_query_pose():
    camera = tiny_camera(32, 24)
    renderer = MockRenderer()
    query_pose = look_at(torch.tensor([0.3, -1.6, 2.6]), torch.tensor([0.2, 0.4, 0.0]))
    reference = ReferencePhoto("ref", renderer.render(None, camera, query_pose).rgb, camera, query_pose)
    pose = query_pose.clone().requires_grad_(True)
    warped, inside = warp_reference(reference, pixel_rays(camera), renderer.render(None, camera, query_pose).depth, pose)
    warped[inside].sum().backward()
    assert pose.grad is not None and torch.isfinite(pose.grad).all() and pose.grad.abs().sum() > 0


def test_photos_correct_a_map_whose_colours_are_off():
    case = plane_refine_case()
    camera, gt = case.camera, case.gt_cam_from_world
    shifted_map = ColourShiftedMap(shift=0.15)
    references = [_view("left", camera, look_at(torch.tensor([0.0, -1.6, 2.6]), torch.tensor([0.1, 0.4, 0.0]))),
                  _view("right", camera, look_at(torch.tensor([0.6, -1.5, 2.6]), torch.tensor([0.3, 0.4, 0.0])))]
    config = dict(iterations=120, pyramid_levels=1, level_split=[], early_stopping=False, reference_mask_share=0.0)  # the term alone
    render_only = LaplacianRefiner(LaplacianRefinerConfig(**config)).refine(case.query, camera, case.init_cam_from_world, None, shifted_map)
    with_photos = LaplacianRefiner(LaplacianRefinerConfig(reference_weight=5.0, **config)).refine(
        case.query, camera, case.init_cam_from_world, None, shifted_map, references=references)
    ignored = LaplacianRefiner(LaplacianRefinerConfig(reference_weight=0.0, **config)).refine(
        case.query, camera, case.init_cam_from_world, None, shifted_map, references=references)
    render_only_error = float(center_error(render_only.cam_from_world, gt))
    photos_error = float(center_error(with_photos.cam_from_world, gt))
    assert render_only_error > 0.08, render_only_error  # the map's colours pull the render-only loss aside
    assert photos_error < 0.4 * render_only_error, (photos_error, render_only_error)
    assert torch.equal(ignored.cam_from_world, render_only.cam_from_world)  # weight 0: the photos are not used


def test_a_photo_that_does_not_overlap_is_left_out():
    case = plane_refine_case()
    far_away = _view("elsewhere", case.camera, look_at(torch.tensor([40.0, 30.0, 2.6]), torch.tensor([40.0, 32.0, 0.0])))
    config = LaplacianRefinerConfig(iterations=20, early_stopping=False)
    alone = LaplacianRefiner(config).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    with_far = LaplacianRefiner(config).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer(), references=[far_away])
    assert torch.equal(alone.cam_from_world, with_far.cam_from_world)


class WrongDepthOnTheLeft(MockRenderer):
    """A test double for a map whose depth is 30 % too far on the left third of every image."""

    def render(self, scene, camera, cam_from_world, background=None):
        out = super().render(scene, camera, cam_from_world, background)
        out.depth = out.depth.clone()
        out.depth[..., : camera.width // 3] *= 1.3
        return out


def test_consistent_share_drops_the_pixels_where_the_photos_disagree():
    case = plane_refine_case()
    camera, gt = case.camera, case.gt_cam_from_world
    photos = [_view(name, camera, look_at(torch.tensor(center), torch.tensor([0.2, 0.4, 0.0])))
              for name, center in (("left", [-0.1, -1.6, 2.6]), ("right", [0.7, -1.6, 2.6]), ("behind", [0.3, -2.0, 2.7]))]
    refiner = LaplacianRefiner(LaplacianRefinerConfig(reference_consistent_share=0.5, mask="alpha_valid"))
    render = WrongDepthOnTheLeft().render(None, camera, gt)
    from lsgsfw_plugins.refine_laplacian.reference_photos import ReferencePhotos

    rays, references = ReferencePhotos(photos).at(camera, torch.float32)
    weights = (render.alpha > 0.5).float()
    warps = []
    for reference in references:
        warped, inside = warp_reference(reference, rays, render.depth, gt)
        overlap = weights * inside
        warps.append((warped, case.query, overlap / overlap.sum()))
    keep = refiner._consistent_pixels(warps)
    wrong, right = keep[:, : camera.width // 3], keep[:, camera.width // 3:]
    assert float(wrong.mean()) < 0.5 * float(right.mean()), (float(wrong.mean()), float(right.mean()))
    assert LaplacianRefiner(LaplacianRefinerConfig())._consistent_pixels(warps) is None  # share 1: every pixel


def test_bad_reference_settings_are_clear_errors():
    import pytest

    with pytest.raises(ValueError, match="reference_weight"):
        LaplacianRefiner(LaplacianRefinerConfig(reference_weight=-1.0))
    with pytest.raises(ValueError, match="reference_consistent_share"):
        LaplacianRefiner(LaplacianRefinerConfig(reference_consistent_share=0.0))


class ShiftedOnTheRight(ColourShiftedMap):
    """A test double for a map that is right except on the right third of every image, where its
    texture is drawn ``shift`` units to the side (wrong colours over the right geometry)."""

    def render(self, scene, camera, cam_from_world, background=None):
        true = MockRenderer.render(self, scene, camera, cam_from_world, background)
        shifted = super().render(scene, camera, cam_from_world, background)
        rgb = true.rgb.clone()
        rgb[..., 2 * camera.width // 3:, :] = shifted.rgb[..., 2 * camera.width // 3:, :]
        true.rgb = rgb
        return true


def _photos_around(camera):
    return [_view(name, camera, look_at(torch.tensor(center), torch.tensor([0.2, 0.4, 0.0])))
            for name, center in (("left", [-0.1, -1.6, 2.6]), ("right", [0.7, -1.6, 2.6]), ("behind", [0.3, -2.0, 2.7]))]


def test_reference_mask_drops_the_pixels_where_the_map_disagrees_with_the_photos():
    from lsgsfw_plugins.refine_laplacian.masks.base import PixelWeights, normalized
    from lsgsfw_plugins.refine_laplacian.reference_photos import ReferencePhotos
    from lsgsfw_plugins.refine_laplacian.refiner import Level

    case = plane_refine_case()
    camera = case.camera
    # at a wrong pose: render and warped photos share that pose, so what differs is the map, not the pose
    render = ShiftedOnTheRight(shift=0.15).render(None, camera, case.init_cam_from_world)
    weights = PixelWeights(normalized(render.alpha > 0.5, torch.float32))
    refiner = LaplacianRefiner(LaplacianRefinerConfig(reference_mask_share=0.3))
    info = {}
    kept = refiner._agreeing_pixels(render, case.init_cam_from_world, Level(case.query, camera, 1), weights, info,
                                    ReferencePhotos(_photos_around(camera)))
    dropped = (weights.weights > 0) & (kept.weights == 0)
    wrong = dropped[:, 2 * camera.width // 3:].float().mean()
    right = dropped[:, : 2 * camera.width // 3].float().mean()
    assert float(wrong) > 4 * float(right), (float(wrong), float(right))
    assert 0.25 < info["reference_mask_dropped"] <= 0.31, info
    assert abs(float(kept.weights.sum()) - 1.0) < 1e-6


def test_reference_mask_keeps_the_refinement_off_a_map_region_with_wrong_colours():
    case = plane_refine_case()
    camera, gt = case.camera, case.gt_cam_from_world
    wrong_map = ShiftedOnTheRight(shift=0.3)
    config = dict(iterations=120, pyramid_levels=1, level_split=[], early_stopping=False, reference_weight=0.0,
                  mask="alpha_valid")
    plain = LaplacianRefiner(LaplacianRefinerConfig(**config)).refine(case.query, camera, case.init_cam_from_world, None,
                                                                       wrong_map, references=_photos_around(camera))
    masked = LaplacianRefiner(LaplacianRefinerConfig(reference_mask_share=0.4, **config)).refine(
        case.query, camera, case.init_cam_from_world, None, wrong_map, references=_photos_around(camera))
    plain_error = float(center_error(plain.cam_from_world, gt))
    masked_error = float(center_error(masked.cam_from_world, gt))
    assert masked_error < 0.5 * plain_error, (masked_error, plain_error)
    assert 0.3 < masked.diagnostics["levels"][0]["reference_mask_dropped"] <= 0.41


def test_without_photos_the_reference_mask_changes_nothing():
    case = plane_refine_case()
    config = dict(iterations=20, early_stopping=False)
    alone = LaplacianRefiner(LaplacianRefinerConfig(**config)).refine(case.query, case.camera, case.init_cam_from_world,
                                                                       None, MockRenderer())
    share = LaplacianRefiner(LaplacianRefinerConfig(reference_mask_share=0.3, **config)).refine(
        case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert torch.equal(alone.cam_from_world, share.cam_from_world)
    assert "reference_mask_dropped" not in share.diagnostics["levels"][0]


def test_bad_reference_mask_share_is_a_clear_error():
    import pytest

    for share in (-0.1, 1.0):
        with pytest.raises(ValueError, match="reference_mask_share"):
            LaplacianRefiner(LaplacianRefinerConfig(reference_mask_share=share))


def test_points_hidden_in_the_reference_view_are_not_visible():
    camera = tiny_camera(32, 24)
    renderer = MockRenderer()
    pose = look_at(torch.tensor([0.3, -1.6, 2.6]), torch.tensor([0.2, 0.4, 0.0]))
    query = renderer.render(None, camera, pose)
    reference = ReferencePhoto("same place", query.rgb, camera, pose)
    occluded = query.depth.clone()
    occluded[:, : camera.width // 2] *= 0.5  # something nearer covers the left half of the reference view
    _, seen = warp_reference(reference, pixel_rays(camera), query.depth, pose, occluded)
    _, open_view = warp_reference(reference, pixel_rays(camera), query.depth, pose, query.depth)
    assert not seen[:, : camera.width // 2 - 1].any()
    assert seen[2:-2, camera.width // 2 + 1: -2].all()
    assert open_view[2:-2, 2:-2].all()


def test_reference_mask_on_some_levels_only():
    import pytest

    case = plane_refine_case()
    config = dict(iterations=12, early_stopping=False, reference_weight=0.0, reference_mask_share=0.3, pyramid_levels=2,
                  level_split=[])
    photos = _photos_around(case.camera)
    every = LaplacianRefiner(LaplacianRefinerConfig(**config)).refine(
        case.query, case.camera, case.init_cam_from_world, None, ShiftedOnTheRight(0.15), references=photos)
    coarse = LaplacianRefiner(LaplacianRefinerConfig(reference_mask_levels="coarse", **config)).refine(
        case.query, case.camera, case.init_cam_from_world, None, ShiftedOnTheRight(0.15), references=photos)
    assert all("reference_mask_dropped" in level for level in every.diagnostics["levels"])
    levels = coarse.diagnostics["levels"]
    assert "reference_mask_dropped" in levels[0] and "reference_mask_dropped" not in levels[1]
    finest = LaplacianRefiner(LaplacianRefinerConfig(reference_mask_levels="finest", **config)).refine(
        case.query, case.camera, case.init_cam_from_world, None, ShiftedOnTheRight(0.15), references=photos)
    levels = finest.diagnostics["levels"]
    assert "reference_mask_dropped" not in levels[0] and "reference_mask_dropped" in levels[1]
    with pytest.raises(ValueError, match="reference_mask_levels"):
        LaplacianRefiner(LaplacianRefinerConfig(reference_mask_levels="middle"))
