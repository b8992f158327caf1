"""The synthetic UAV benchmark: determinism, the written dataset, the degradation, the cache."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from lsgsfw.config import SyntheticUAVConfig
from lsgsfw.data.synthetic_uav import PRESETS, ensure_generated, load_synthetic_uav, params_from_config, preset_params
from lsgsfw.data.synthetic_uav.city import LABEL_GROUND, LABEL_ROOF, LABEL_TREE, LABEL_WALL
from lsgsfw.data.synthetic_uav.degrade import flag_challenging, photometric_variation
from lsgsfw.data.synthetic_uav.flight import camera_centres, flight_camera, plan_flight
from lsgsfw.data.synthetic_uav.generate import META_FILE, plan_scenes
from lsgsfw.data.synthetic_uav.loader import dataset_dir
from lsgsfw.geometry import camera_center, quat_to_rotmat, rotation_error_deg
from lsgsfw.io.ply import read_ply
from lsgsfw.testing import MockRenderer

# A cut-down tiny dataset for the tests that only exercise the cache (rendered by the mock).
MINI = dict(num_gaussians=3000, num_frames=6, image_width=48, image_height=36)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Renders in these tests run single-threaded, as the generator's do (fast on a busy machine)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _scene_arrays(scene) -> list[np.ndarray]:
    return [scene.means.numpy(), scene.quats.numpy(), scene.scales.numpy(), scene.opacities.numpy(), scene.sh.numpy()]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """The tiny preset, generated once with the real renderer into a temporary cache."""
    cfg = SyntheticUAVConfig(preset="tiny", cache_dir=str(tmp_path_factory.mktemp("synthetic_cache")))
    return cfg, load_synthetic_uav(cfg)


def test_generator_is_deterministic_for_a_seed():
    params = preset_params("tiny", num_gaussians=4000)
    a, b = plan_scenes(params), plan_scenes(params)
    for x, y in zip(_scene_arrays(a.city.scene) + _scene_arrays(a.degraded.scene), _scene_arrays(b.city.scene) + _scene_arrays(b.degraded.scene)):
        np.testing.assert_array_equal(x, y)
    torch.testing.assert_close(a.cam_from_world, b.cam_from_world, rtol=0, atol=0)
    other = plan_scenes(params.replace(seed=1))
    assert len(other.city.scene) != len(a.city.scene) or not torch.equal(other.city.scene.means, a.city.scene.means)


@pytest.mark.parametrize("count", [10_000, 40_000])
def test_gaussian_count_follows_the_parameter(count):
    scenes = plan_scenes(preset_params("tiny", num_gaussians=count))
    assert abs(len(scenes.city.scene) - count) < 0.12 * count
    labels = scenes.city.labels
    for label in (LABEL_GROUND, LABEL_WALL, LABEL_ROOF, LABEL_TREE):
        assert (labels == label).sum() > 0.01 * count  # ground, facades, roofs and trees all present
    scene = scenes.city.scene
    assert torch.allclose(scene.quats.norm(dim=-1), torch.ones(len(scene)), atol=1e-5)
    assert (scene.scales > 0).all() and ((scene.opacities > 0) & (scene.opacities <= 1)).all()


def ground_rows_order(means: np.ndarray, spacing: float) -> np.ndarray:
    """Order of ground Gaussians ``means [n, 3]`` row by row of the jittered grid, along x in a row."""
    return np.lexsort((means[:, 0], np.round(means[:, 1] / spacing)))


def test_surfaces_carry_texture_at_gaussian_scale():
    """Neighbouring ground splats differ in colour: the photometric loss has something to hold on to."""
    scenes = plan_scenes(preset_params("tiny"))
    city = scenes.city
    ground = city.labels == LABEL_GROUND
    colours = city.scene.sh[ground, 0].numpy()
    order = ground_rows_order(city.scene.means[ground].numpy(), city.spacing)
    neighbour_diff = np.abs(np.diff(colours[order], axis=0)).mean() * 0.2821
    assert neighbour_diff > 0.02


def test_surface_gaussians_sit_off_their_surfaces_by_the_roughness():
    """Roughness moves each splat along its own normal, by about ``surface_roughness`` spacings, and
    changes nothing else: the world without it has the same layout, orientations and colours."""
    smooth = plan_scenes(preset_params("tiny", surface_roughness=0.0)).city
    rough = plan_scenes(preset_params("tiny", surface_roughness=0.05)).city
    expected = 0.05 * smooth.spacing
    normals = quat_to_rotmat(smooth.scene.quats.double())[:, :, 2]  # [N, 3]
    offsets = (rough.scene.means - smooth.scene.means).double()  # [N, 3]
    along = (offsets * normals).sum(-1)  # [N]
    assert torch.allclose(offsets, along[:, None] * normals, atol=1e-5)
    assert 0.9 * expected < float(along.std()) < 1.1 * expected and abs(float(along.mean())) < 0.1 * expected
    assert torch.equal(rough.scene.quats, smooth.scene.quats) and torch.equal(rough.scene.sh, smooth.scene.sh)
    ground = smooth.labels == LABEL_GROUND
    assert float(smooth.scene.means[ground, 2].std()) < 1e-6  # tiny has flat ground: coplanar without roughness
    with pytest.raises(ValueError, match="surface_roughness"):
        preset_params("tiny", surface_roughness=-0.01).validate()


def test_with_roughness_a_small_tilt_does_not_reorder_overlapping_ground_splats():
    """Why the world has roughness: neighbouring ground splats overlap, and the nearer one is drawn in
    front. Without roughness which one is nearer flips with a tilt of the camera by +-0.7 deg (the
    photo's texture moves with the attitude); with the default roughness the order stays for most pairs."""
    flipped = {}
    default = preset_params("tiny").surface_roughness
    for roughness in (0.0, default):
        city = plan_scenes(preset_params("tiny", surface_roughness=roughness)).city
        ground = city.scene.means[torch.from_numpy(city.labels == LABEL_GROUND)].double().numpy()
        step = np.diff(ground[ground_rows_order(ground, city.spacing)], axis=0)  # [n - 1, 3] to the next splat along x
        step = step[(step[:, 0] > 0) & (step[:, 0] < 2 * city.spacing)]  # neighbours in the same row
        tilt = math.radians(0.7)
        # depth along the view direction of a camera looking down, tilted by +-tilt about the y axis
        nearer = [np.sign(step[:, 0] * math.sin(sign * tilt) - step[:, 2] * math.cos(tilt)) for sign in (1, -1)]
        flipped[roughness] = float(np.mean(nearer[0] != nearer[1]))
    assert flipped[0.0] > 0.9 and flipped[default] < 0.2, flipped


def test_flight_overlaps_and_clears_the_buildings():
    params = PRESETS["small"]
    poses = plan_flight(params, np.random.default_rng(0))
    assert poses.shape == (params.num_frames, 4, 4)
    centres = camera_centres(poses)
    assert np.all(np.abs(centres[:, 2] - params.altitude) < 5 * params.altitude_jitter)
    assert params.max_building_height < centres[:, 2].min() - 5
    camera = flight_camera(params)
    footprint_along = params.altitude / math.cos(math.radians(params.tilt_deg)) * camera.height / camera.fy
    steps = np.linalg.norm(np.diff(centres[:, :2], axis=0), axis=1)
    along_strip = steps[steps < 0.5 * footprint_along]  # consecutive frames on one strip
    assert len(along_strip) >= params.num_frames - 2 * params.num_strips
    assert np.all(along_strip < 0.35 * footprint_along)  # >= 65 % forward overlap
    tilts = rotation_error_deg(poses, poses[:1].expand_as(poses))  # orientation jitter: small but present
    assert 0.1 < float(tilts.max()) < 15.0


def test_orbit_pattern_looks_inwards():
    params = preset_params("tiny", pattern="orbit", tilt_deg=35.0, num_frames=12)
    poses = plan_flight(params, np.random.default_rng(0))
    centres = camera_centres(poses)
    forward = poses[:, 2, :3].numpy()  # optical axes in world coordinates
    inwards = -centres[:, :2] / np.linalg.norm(centres[:, :2], axis=1, keepdims=True)
    assert np.all((forward[:, :2] * inwards).sum(1) > 0.3)


def test_tiny_round_trips_through_the_loader(tiny_dataset):
    cfg, dataset = tiny_dataset
    params = PRESETS["tiny"]
    assert dataset.name == "synthetic_uav"
    assert len(dataset.database) + len(dataset.queries) == params.num_frames
    assert len(dataset.queries) == math.ceil(params.num_frames / params.query_every)
    assert all(v.name.endswith(".jpg") for v in dataset.queries) and all(v.name.endswith(".png") for v in dataset.database)
    names = sorted(v.name for v in dataset.database + dataset.queries)
    assert [v.name for v in dataset.queries] == names[:: params.query_every]

    expected = plan_flight(params, np.random.default_rng(np.random.SeedSequence(params.seed).spawn(5)[0]))
    by_name = {v.name: v for v in dataset.database + dataset.queries}
    for index, name in enumerate(names):
        torch.testing.assert_close(by_name[name].cam_from_world.double(), expected[index], atol=1e-6, rtol=0)
    view = dataset.queries[0]
    assert (view.camera.width, view.camera.height) == (params.image_width, params.image_height)
    image = view.load_image()
    assert image.shape == (params.image_height, params.image_width, 3) and image.dtype == torch.float32
    assert image.std() > 0.05  # a real picture, not a flat colour
    for query in dataset.queries:
        assert isinstance(query.metadata["challenging"], bool)
    assert any(q.metadata["challenging"] for q in dataset.queries)
    gt = read_ply(dataset.metadata["synthetic_uav"]["gt_map_path"])
    assert len(dataset.load_scene()) != len(gt)  # the localizer gets the degraded map


def test_dataset_map_replaces_the_degraded_map(tiny_dataset, tmp_path):
    """dataset.map on the Gaussian world loads that map (here the ground truth); a missing file is named."""
    cfg, dataset = tiny_dataset
    gt_path = dataset.metadata["synthetic_uav"]["gt_map_path"]
    with_gt = load_synthetic_uav(SyntheticUAVConfig(preset="tiny", cache_dir=cfg.cache_dir, map=gt_path))
    assert len(with_gt.load_scene()) == len(read_ply(gt_path)) != len(dataset.load_scene())
    with pytest.raises(FileNotFoundError, match="dataset.map=.*no such map file"):
        load_synthetic_uav(SyntheticUAVConfig(preset="tiny", cache_dir=cfg.cache_dir, map=str(tmp_path / "missing.ply")))


def test_images_are_renders_of_the_ground_truth(tiny_dataset):
    """A database image equals a fresh render of gt_map.ply at its pose (up to PNG quantisation)."""
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    _, dataset = tiny_dataset
    gt = read_ply(dataset.metadata["synthetic_uav"]["gt_map_path"])
    view = dataset.database[len(dataset.database) // 2]
    with torch.no_grad():
        render = TorchRenderer().render(gt, view.camera, view.cam_from_world.float()).rgb
    assert (render - view.load_image()).abs().mean() < 2.0 / 255


def test_degraded_map_differs_where_the_flags_say(tiny_dataset):
    """Challenging queries see more of the bad regions, and there the map renders worse."""
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    _, dataset = tiny_dataset
    challenging = [q for q in dataset.queries if q.metadata["challenging"]]
    easy = [q for q in dataset.queries if not q.metadata["challenging"]]
    assert challenging and easy
    assert min(q.metadata["degraded_fraction"] for q in challenging) > max(q.metadata["degraded_fraction"] for q in easy)

    renderer = TorchRenderer()
    gt = read_ply(dataset.metadata["synthetic_uav"]["gt_map_path"])
    degraded = dataset.load_scene()
    worst = max(challenging, key=lambda q: q.metadata["degraded_fraction"])
    best = min(easy, key=lambda q: q.metadata["degraded_fraction"])
    errors = []
    with torch.no_grad():
        for query in (worst, best):
            pose = query.cam_from_world.float()[None]
            a = renderer.render(gt, query.camera, pose).rgb
            b = renderer.render(degraded, query.camera, pose).rgb
            errors.append(float((a - b).abs().mean()))
    assert errors[0] > 1.2 * errors[1]


def test_map_degradation_is_concentrated_in_bad_regions():
    scenes = plan_scenes(preset_params("tiny"))
    degraded, gt = scenes.degraded, scenes.city.scene
    bad = degraded.gt_badness > 0.5
    good = degraded.gt_badness == 0
    assert bad.sum() > 100
    kept_bad = degraded.gt_kept[bad].mean()
    kept_good = degraded.gt_kept[good].mean()
    assert kept_bad < kept_good - 0.1  # more Gaussians missing in bad regions
    assert abs(kept_good - (1 - PRESETS["tiny"].drop_fraction)) < 0.02
    assert degraded.stats["floaters"] > 0 and len(degraded.scene) < len(gt) + degraded.stats["floaters"]


def test_render_degradation_sees_bad_regions_and_floaters():
    """The per-pixel degradation maps: high badness where a query looks at a bad region's centre,
    floaters only where the map has them, and one floater weight per pixel in [0, 1]."""
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    from lsgsfw.data.synthetic_uav.degrade import view_centres_on_ground
    from lsgsfw.data.synthetic_uav.generate import map_badness, render_degradation

    params = preset_params("tiny")
    scenes = plan_scenes(params)
    degraded = scenes.degraded
    badness = map_badness(degraded)
    assert badness.shape == (len(degraded.scene),) and badness[-degraded.stats["floaters"]:].min() == 1.0
    camera = scenes.camera.scaled(0.5)
    centres = view_centres_on_ground(scenes.camera, scenes.cam_from_world, 4 * params.altitude)  # [F, 2]
    distance = np.linalg.norm(centres[:, None] - degraded.region_centres[None], axis=-1).min(1)  # [F]
    near, far = int(distance.argmin()), int(distance.argmax())
    maps = render_degradation(degraded, TorchRenderer(), camera, scenes.cam_from_world[[near, far]])
    h, w = camera.height, camera.width
    assert maps["badness"].shape == maps["floater"].shape == (2, h, w)
    for values in maps.values():
        assert values.min() >= 0.0 and values.max() <= 1.0
    centre = maps["badness"][:, h // 2 - 2 : h // 2 + 2, w // 2 - 2 : w // 2 + 2].mean((1, 2))
    assert centre[0] > 0.3 and centre[0] > centre[1]
    assert maps["floater"][0].max() > 0.2


def test_photometric_variation_changes_the_image():
    params = PRESETS["tiny"]
    rng = np.random.default_rng(3)
    image = np.random.default_rng(0).uniform(0.2, 0.8, (24, 32, 3)).astype(np.float32)
    out, change = photometric_variation(image, params, rng)
    assert out.shape == image.shape and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0
    assert np.abs(out - image).mean() > 0.005
    assert params.exposure_min <= change.exposure <= params.exposure_max
    assert params.jpeg_quality_min <= change.jpeg_quality <= params.jpeg_quality_max


def test_flag_challenging_takes_the_most_degraded():
    flags = flag_challenging(np.array([0.0, 0.3, 0.1, 0.5, 0.02]), fraction=0.4)
    assert flags.tolist() == [False, True, False, True, False]
    assert not flag_challenging(np.array([0.0, 0.01]), fraction=1.0).any()  # nothing degraded in view


def test_cache_is_reused_and_invalidated(tmp_path):
    cfg = SyntheticUAVConfig(preset="tiny", cache_dir=str(tmp_path), **MINI)
    renderer = MockRenderer()
    first = load_synthetic_uav(cfg, renderer=renderer)
    calls = renderer.calls
    assert calls > 0
    again = load_synthetic_uav(cfg, renderer=renderer)
    assert renderer.calls == calls and again.root == first.root  # reused, not regenerated
    changed = SyntheticUAVConfig(**{**vars(cfg), "num_frames": 9})
    other = load_synthetic_uav(changed, renderer=renderer)
    assert renderer.calls > calls and other.root != first.root
    assert len(other.database) + len(other.queries) == 9
    assert not list(tmp_path.glob(".tmp-*"))  # no temporary folder left behind
    meta = json.loads((first.root / META_FILE).read_text())
    assert meta["params"]["num_frames"] == MINI["num_frames"] and meta["generator_version"]


def test_killed_generation_leaves_no_dataset(tmp_path):
    class Crash(MockRenderer):
        def render(self, *args, **kwargs):
            raise RuntimeError("killed")

    preset, params = params_from_config(SyntheticUAVConfig(preset="tiny", cache_dir=str(tmp_path), **MINI))
    with pytest.raises(RuntimeError, match="killed"):
        ensure_generated(tmp_path, preset, params, renderer=Crash())
    assert not dataset_dir(tmp_path, preset, params).exists()
    assert not list(tmp_path.glob(".tmp-*"))
    # A temporary folder of a process that died (here: a finished child's pid) is cleaned up.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".tmp-{dataset_dir(tmp_path, preset, params).name}-{dead}-deadbeef"
    stale.mkdir()
    (stale / "half-written").write_text("")
    folder = ensure_generated(tmp_path, preset, params, renderer=MockRenderer())
    assert (folder / META_FILE).is_file() and not stale.exists()
    # A folder without its meta file (not written by a finished generation) is regenerated.
    os.remove(folder / META_FILE)
    assert (ensure_generated(tmp_path, preset, params, renderer=MockRenderer()) / META_FILE).is_file()


def test_config_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="unknown synthetic_uav preset 'huge'.*tiny"):
        params_from_config(SyntheticUAVConfig(preset="huge", cache_dir=str(tmp_path)))
    with pytest.raises(ValueError, match="pattern"):
        params_from_config(SyntheticUAVConfig(preset="tiny", cache_dir=str(tmp_path), pattern="zigzag"))
    preset, params = params_from_config(SyntheticUAVConfig(preset="tiny", cache_dir=str(tmp_path), altitude=50.0, seed=4))
    assert (preset, params.altitude, params.seed) == ("tiny", 50.0, 4)
    assert params.cache_hash() != PRESETS["tiny"].cache_hash()


def test_camera_centres_match_geometry():
    poses = plan_flight(PRESETS["tiny"], np.random.default_rng(1))
    np.testing.assert_allclose(camera_centres(poses), camera_center(poses).numpy(), atol=1e-9)


def test_hydra_config_selects_preset_overrides_and_cache(tmp_path):
    from hydra import compose, initialize_config_module

    from lsgsfw.config import store_framework_configs
    from lsgsfw.data.synthetic_uav.loader import resolve_cache_dir
    from lsgsfw.plugin import get_plugin_system

    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        cfg = compose("config", overrides=["dataset=synthetic_uav", "dataset.preset=tiny", "dataset.tilt_deg=0", f"cache_dir={tmp_path}"])
    preset, params = params_from_config(cfg.dataset)
    assert (preset, params.tilt_deg, params.num_frames) == ("tiny", 0.0, PRESETS["tiny"].num_frames)
    assert resolve_cache_dir(cfg.dataset) == tmp_path / "synthetic_uav"
    assert resolve_cache_dir(SyntheticUAVConfig()).name == "synthetic_uav"  # bare dataclass: env / home fallback
