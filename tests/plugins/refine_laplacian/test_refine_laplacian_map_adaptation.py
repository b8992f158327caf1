"""The map's colours and opacities fitted to the database photos before Phase 3 (map_adaptation.py)."""

from dataclasses import replace

import pytest
import torch

from lsgsfw.geometry import look_at
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera
from lsgsfw.types import View
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.map_adaptation import adapt_map, photo_l1
from lsgsfw_plugins.refine_laplacian.reference_photos import ReferencePhoto
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer


def _photos(scene, camera, poses, renderer):
    with torch.no_grad():
        return [ReferencePhoto(f"db{i}", renderer.render(scene, camera, pose).rgb, camera, pose.double()) for i, pose in enumerate(poses)]


def _noisy_copy(scene, seed=1, sh_noise=0.4):
    g = torch.Generator().manual_seed(seed)
    sh = scene.sh + sh_noise * torch.randn(scene.sh.shape, generator=g, dtype=scene.sh.dtype)
    return replace(scene, sh=sh, opacities=scene.opacities * 0.6)


@pytest.fixture
def world():
    scene = ground_grid_scene(size=12, spacing=0.25)
    camera = tiny_camera(40, 30, fov_deg=70)
    poses = [nadir_pose(2.0, x, y).to(scene.dtype) for x, y in ((-0.3, 0.0), (0.3, 0.1), (0.0, -0.3))]
    return scene, camera, poses


def test_adaptation_moves_the_colours_towards_the_photos_and_leaves_the_geometry(world):
    scene, camera, poses = world
    renderer = TorchRenderer()
    photos = _photos(scene, camera, poses, renderer)
    wrong = _noisy_copy(scene)
    adapted, info = adapt_map(wrong, renderer, photos, iterations=40, sh_lr=0.05, opacity_lr=0.1)
    before = float(torch.stack([photo_l1(wrong, renderer, p) for p in photos]).mean())
    after = float(torch.stack([photo_l1(adapted, renderer, p) for p in photos]).mean())
    assert after < 0.5 * before, (before, after)
    assert info["steps"] == 40 and info["last_loss"] < info["first_loss"]
    opacity_error = lambda candidate: float((candidate.opacities - scene.opacities).abs().mean())  # noqa: E731
    assert opacity_error(adapted) < 0.7 * opacity_error(wrong), (opacity_error(adapted), opacity_error(wrong))
    for name in ("means", "quats", "scales"):
        assert torch.equal(getattr(adapted, name), getattr(wrong, name))
    assert not adapted.sh.requires_grad and not adapted.opacities.requires_grad
    assert not torch.equal(adapted.sh, wrong.sh) and wrong.sh.grad is None  # a copy: the map itself is untouched


def test_zero_iterations_or_no_photos_keep_the_map(world):
    scene, camera, poses = world
    renderer = TorchRenderer()
    assert adapt_map(scene, renderer, [], 20, 0.01, 0.05)[0] is scene
    assert adapt_map(scene, renderer, _photos(scene, camera, poses[:1], renderer), 0, 0.01, 0.05)[0] is scene


def test_a_non_finite_photo_keeps_the_map_and_says_so(world):
    scene, camera, poses = world
    renderer = TorchRenderer()
    photos = _photos(scene, camera, poses, renderer)
    photos[1].image[3, 4] = float("nan")
    adapted, info = adapt_map(scene, renderer, photos, 10, 0.01, 0.05)
    assert "non-finite loss at step 0" in info["stop"] and info["steps"] == 0
    assert torch.equal(adapted.sh, scene.sh) and torch.equal(adapted.opacities, scene.opacities)


def test_a_renderer_without_gaussian_gradients_keeps_the_map(world):
    scene, camera, poses = world
    photos = _photos(None, camera, poses, MockRenderer())  # a test double: its image ignores the Gaussians
    adapted, info = adapt_map(scene, MockRenderer(), photos, 10, 0.01, 0.05)
    assert "no gradient" in info["stop"] and adapted is scene


def test_the_refiner_adapts_a_copy_and_records_it(world):
    scene, camera, poses = world
    renderer = TorchRenderer()
    truth = nadir_pose(2.0, 0.05, 0.02).to(scene.dtype)
    with torch.no_grad():
        query = renderer.render(scene, camera, truth).rgb
    wrong = _noisy_copy(scene)
    references = [View(f"db{i}", camera, pose, image=photo.image) for i, (pose, photo) in
                  enumerate(zip(poses, _photos(scene, camera, poses, renderer)))]
    config = dict(iterations=6, pyramid_levels=1, level_split=[], early_stopping=False, mask="alpha_valid", reference_mask_share=0.0)
    start = look_at(torch.tensor([0.07, 0.0, 2.0]), torch.tensor([0.05, 0.02, 0.0]), up=torch.tensor([0.0, 1.0, 0.0])).to(scene.dtype)
    sh_before = wrong.sh.clone()
    adapted = LaplacianRefiner(LaplacianRefinerConfig(adapt_map_iterations=5, **config)).refine(
        query, camera, start, wrong, renderer, references=references)
    record = adapted.diagnostics["map_adaptation"]
    assert record["steps"] == 5 and record["last_loss"] < record["first_loss"] and record["seconds"] > 0
    assert torch.equal(wrong.sh, sh_before)
    plain = LaplacianRefiner(LaplacianRefinerConfig(adapt_map_iterations=0, **config)).refine(
        query, camera, start, wrong, renderer, references=references)
    assert "map_adaptation" not in plain.diagnostics
    assert not torch.equal(plain.cam_from_world, adapted.cam_from_world)  # the adapted map is what it refines against


@pytest.mark.parametrize("bad", [dict(adapt_map_iterations=-1), dict(adapt_map_sh_lr=-0.1), dict(adapt_map_scale=0.0),
                                 dict(adapt_map_min_gain=1.0), dict(adapt_map_check_step=-2),
                                 dict(adapt_map_photos_per_step=-1)])
def test_bad_adaptation_settings_are_refused_naming_them(bad):
    with pytest.raises(ValueError, match="adapt_map"):
        LaplacianRefiner(LaplacianRefinerConfig(**bad))


def test_a_map_that_already_reproduces_the_photos_is_kept(world):
    scene, camera, poses = world
    renderer = TorchRenderer()
    photos = _photos(scene, camera, poses, renderer)
    g = torch.Generator().manual_seed(3)
    noisy = [replace(p, image=p.image + 0.05 * torch.randn(p.image.shape, generator=g)) for p in photos]  # noise no colour explains
    kept, info = adapt_map(scene, renderer, noisy, 40, 0.01, 0.05, check_step=5, min_gain=0.1)
    assert kept is scene and info["kept_map"] and info["steps"] == 5 and "the map as it is" in info["stop"]
    wrong = _noisy_copy(scene)  # the same check lets a map the photos correct through
    adapted, info = adapt_map(wrong, renderer, photos, 40, 0.05, 0.1, check_step=5, min_gain=0.1)
    assert adapted is not wrong and "kept_map" not in info and info["steps"] == 40


def test_gaussians_no_photo_sees_change_nothing_and_are_left_as_they_are(world):
    """The steps work on the part of the map the photos may see (lsgsfw/view_culling.py): a map with
    a second, far copy of the ground adapts its seen part as the map alone does, and the copy keeps its colours."""
    scene, camera, poses = world
    renderer = TorchRenderer()
    photos = _photos(scene, camera, poses, renderer)
    wrong = _noisy_copy(scene)
    far = replace(wrong, means=wrong.means + torch.tensor([50.0, 0.0, 0.0], dtype=wrong.dtype))
    both = replace(wrong, **{name: torch.cat([getattr(wrong, name), getattr(far, name)]) for name in ("means", "quats", "scales", "opacities", "sh")})
    alone, alone_info = adapt_map(wrong, renderer, photos, 15, 0.05, 0.1)
    adapted, info = adapt_map(both, renderer, photos, 15, 0.05, 0.1)
    n = wrong.means.shape[0]
    assert info["gaussians"] <= n and alone_info["gaussians"] == info["gaussians"]
    assert info["last_loss"] == pytest.approx(alone_info["last_loss"], rel=1e-6)
    assert torch.allclose(adapted.sh[:n], alone.sh, atol=1e-6) and torch.allclose(adapted.opacities[:n], alone.opacities, atol=1e-6)
    assert torch.equal(adapted.sh[n:], far.sh) and torch.equal(adapted.opacities[n:], far.opacities)
    assert not torch.equal(adapted.sh[:n], wrong.sh) and torch.equal(both.sh[:n], wrong.sh)  # a copy; the map is untouched


class _RecordingRenderer(TorchRenderer):
    """renderer=torch that records the pose of every render (a test spy)."""

    def __init__(self):
        super().__init__()
        self.poses = []

    def render(self, scene, camera, cam_from_world, **kwargs):
        self.poses.append(cam_from_world.detach().clone())
        return super().render(scene, camera, cam_from_world, **kwargs)


def test_photos_taken_in_turn_render_one_photo_per_step_and_still_fit(world):
    scene, camera, poses = world
    photos = _photos(scene, camera, poses, TorchRenderer())
    wrong = _noisy_copy(scene)
    spy = _RecordingRenderer()
    adapted, info = adapt_map(wrong, spy, photos, 30, 0.05, 0.1, photos_per_step=1)
    order = [next(i for i, photo in enumerate(photos) if torch.allclose(pose.double(), photo.cam_from_world)) for pose in spy.poses]
    assert order == [0, 1, 2] * 10 and info["steps"] == 30
    renderer = TorchRenderer()
    before = sum(float(photo_l1(wrong, renderer, photo)) for photo in photos) / 3
    after = sum(float(photo_l1(adapted, renderer, photo)) for photo in photos) / 3
    assert after < 0.6 * before, (before, after)
    # the reported losses: the mean over the photos of each one's first (photos 1 and 2 after one and two steps)
    assert info["last_loss"] < info["first_loss"] < before
    _, one_step = adapt_map(wrong, renderer, photos, 1, 0.05, 0.1, photos_per_step=1)
    assert one_step["first_loss"] == pytest.approx(float(photo_l1(wrong, renderer, photos[0])), rel=1e-6)
    # as many photos per step as there are is the default: every photo at every step
    everyone, _ = adapt_map(wrong, renderer, photos, 5, 0.05, 0.1, photos_per_step=3)
    default, _ = adapt_map(wrong, renderer, photos, 5, 0.05, 0.1)
    assert torch.equal(everyone.sh, default.sh) and torch.equal(everyone.opacities, default.opacities)


def test_the_check_compares_each_photo_with_itself_when_photos_take_turns(world):
    """Photos of very different loss taken in turn: a check on the step's own loss would compare one photo with
    another; the mean of each photo's first and latest loss keeps a map that reproduces its photos."""
    scene, camera, poses = world
    renderer = TorchRenderer()
    g = torch.Generator().manual_seed(5)
    photos = [replace(p, image=p.image + sigma * torch.randn(p.image.shape, generator=g))
              for p, sigma in zip(_photos(scene, camera, poses, renderer), (0.2, 0.01, 0.05))]  # noise no colour explains
    # step 7 renders the cleanest photo: its loss against the first step's (the noisiest) would pass the check
    kept, info = adapt_map(scene, renderer, photos, 40, 0.01, 0.05, check_step=7, min_gain=0.1, photos_per_step=1)
    assert kept is scene and info["kept_map"] and info["steps"] == 7
    adapted, info = adapt_map(_noisy_copy(scene), renderer, _photos(scene, camera, poses, renderer), 40, 0.05, 0.1,
                              check_step=7, min_gain=0.1, photos_per_step=1)
    assert "kept_map" not in info and info["steps"] == 40
