"""``dataset=synthetic_uav dataset.world=photo``: composes through Hydra, generates a tiny world once,
takes its map from dataset.map or lsgsfw fit (cached), flags challenging queries by measurement."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from lsgsfw.config import store_framework_configs
from lsgsfw.data import load_dataset
from lsgsfw.data.photo_world import map_errors, map_source
from lsgsfw.data.synthetic_uav.city import SH_C0
from lsgsfw.io.ply import write_ply
from lsgsfw.plugin import get_plugin_system
from lsgsfw.types import GaussianScene

TINY = ["dataset=synthetic_uav", "dataset.world=photo", "dataset.preset=tiny", "dataset.image_width=40", "dataset.image_height=30"]


def photo_cfg(cache, *extra):
    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        return compose("config", overrides=TINY + [f"dataset.cache_dir={cache}", *extra]).dataset


def map_from_points(points, scale: float = 0.6) -> GaussianScene:
    """A tiny map: one round Gaussian per sparse point, the point's colour."""
    n = len(points)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    return GaussianScene(points.xyz.float(), quats, torch.full((n, 3), scale), torch.full((n,), 0.95), ((points.rgb.float() - 0.5) / SH_C0)[:, None, :])


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """The tiny world loaded without a map (as lsgsfw fit loads it), and a tiny map of its points."""
    cache = tmp_path_factory.mktemp("cache")
    dataset = load_dataset(photo_cfg(cache, "dataset.map_required=false"))
    map_path = cache / "tiny_map.ply"
    write_ply(map_path, map_from_points(dataset.load_points()))
    return cache, dataset, map_path


class TestGeneration:
    def test_the_tiny_world_has_the_colmap_layout_and_sfm_points(self, world):
        cache, dataset, _ = world
        assert dataset.name == "synthetic_uav_photo" and dataset.map_path is None
        assert len(dataset.database) == 10 and len(dataset.queries) == 5
        assert dataset.queries[0].load_image().shape == (30, 40, 3)
        points = dataset.load_points()
        assert points is not None and len(points) > 100
        meta = json.loads((dataset.root / "photo_meta.json").read_text())
        assert meta["params"]["image_width"] == 40 and set(meta["queries"]) == {v.name for v in dataset.queries}
        assert dataset.root.parent == cache and dataset.root.name.startswith("photo-tiny-")

    def test_each_query_has_its_database_day_reference(self, world):
        """The query's view in the light the map is fitted in: same pose, other light than the photo."""
        from lsgsfw.io.images import read_image

        _, dataset, _ = world
        for view in dataset.queries:
            reference = read_image(dataset.root / "reference" / view.name.replace(".jpg", ".png"))
            assert reference.shape == (30, 40, 3)
            assert (reference - view.load_image()).abs().mean() > 0.02

    def test_points_lie_on_the_true_surfaces(self, world):
        """Points3D are hits of the ray caster: re-casting from the camera finds each point again."""
        from lsgsfw.data.photo_world.generate import plan_photo_world
        from lsgsfw.data.photo_world.params import PhotoWorldParams
        from lsgsfw.data.synthetic_uav.presets import preset_params

        _, dataset, _ = world
        _, _, scene = plan_photo_world(preset_params("tiny", image_width=40, image_height=30), PhotoWorldParams())
        xyz = dataset.load_points().xyz.double().numpy()
        on_ground = scene.terrain.height(xyz[:, 0], xyz[:, 1])
        assert (xyz[:, 2] >= on_ground - 1e-4).all()  # nothing under the ground
        assert np.mean(np.abs(xyz[:, 2] - on_ground) < 1e-4) > 0.3  # and much of it on it

    def test_a_second_load_reuses_the_cache(self, world):
        cache, dataset, _ = world
        stamp = (dataset.root / "photo_meta.json").stat().st_mtime_ns
        again = load_dataset(photo_cfg(cache, "dataset.map_required=false"))
        assert again.root == dataset.root and (again.root / "photo_meta.json").stat().st_mtime_ns == stamp


class TestMap:
    def test_without_a_map_and_without_fit_the_error_says_what_to_do(self, world, monkeypatch):
        cache, _, _ = world
        monkeypatch.setattr(map_source, "_fit_function", lambda: None)
        with pytest.raises(map_source.MapUnavailableError, match="lsgsfw fit dataset=colmap dataset.root=.* dataset.map="):
            load_dataset(photo_cfg(cache))

    def test_a_missing_explicit_map_is_named(self, world, tmp_path):
        cache, _, _ = world
        with pytest.raises(FileNotFoundError, match="dataset.map=.*nowhere.ply"):
            load_dataset(photo_cfg(cache, f"dataset.map={tmp_path / 'nowhere.ply'}"))

    def test_the_map_is_fitted_once_then_cached(self, world, monkeypatch):
        cache, _, map_path = world
        calls = []

        def fake_fit(cfg):  # stands in for lsgsfw.fit.run.run_fit: same config, writes OUT/map.ply
            calls.append(cfg)
            assert cfg.dataset.name == "colmap" and not cfg.dataset.map_required
            (map_source.Path(cfg.output_dir) / "map.ply").write_bytes(map_path.read_bytes())
            return {}

        monkeypatch.setattr(map_source, "_fit_function", lambda: fake_fit)
        first = load_dataset(photo_cfg(cache, "dataset.fit_iterations=7"))
        second = load_dataset(photo_cfg(cache, "dataset.fit_iterations=7"))
        assert len(calls) == 1 and int(calls[0].fit.iterations) == 7
        assert first.map_path == second.map_path and first.map_path.parent.name.startswith("fit-")


class TestChallenging:
    def test_queries_get_measured_map_errors(self, world):
        cache, _, map_path = world
        dataset = load_dataset(photo_cfg(cache, f"dataset.map={map_path}"))
        flags = [v.metadata["challenging"] for v in dataset.queries]
        assert 1 <= sum(flags) <= 2  # 30 % of 5 queries, rounded up
        for view in dataset.queries:
            assert 0.0 < view.metadata["map_error"] < 0.5 and 0.0 <= view.metadata["bad_region_fraction"] <= 1.0
            assert 5.0 < view.metadata["map_psnr_matched"] < 40.0 and 5.0 < view.metadata["map_photo_psnr_matched"] < 40.0
        scores = [v.metadata["bad_region_fraction"] for v in dataset.queries]
        assert min(s for s, f in zip(scores, flags) if f) >= max(s for s, f in zip(scores, flags) if not f)
        key = f"{map_errors.map_key(map_path)}-v{map_errors.MAP_ERRORS_VERSION}"
        assert dataset.metadata["synthetic_uav"]["map_errors_path"] == str(dataset.root / "map_errors" / f"{key}.json")
        cached = json.loads((dataset.root / "map_errors" / f"{key}.json").read_text())
        assert all(np.array(r["regions"]).shape == map_errors.REGION_GRID for r in cached["queries"].values())
        assert {r["target"] for r in cached["queries"].values()} == {"reference"}  # flags from the map's own light
        assert {n: r["challenging"] for n, r in cached["queries"].items()} == {v.name: f for v, f in zip(dataset.queries, flags)}
        assert len(list((dataset.root / "map_errors" / key).glob("*.png"))) == 5  # the per-pixel error images

    def test_a_hole_in_the_map_is_the_worst_region(self):
        rng = np.random.default_rng(0)
        render = rng.uniform(0.2, 0.8, (30, 40, 3))
        photo = 0.8 * render + 0.1  # another exposure: colour matching removes it
        photo[:10, 30:] = rng.uniform(0.0, 1.0, (10, 10, 3))  # what the map got wrong
        err = map_errors.query_map_error(photo, render, np.ones((30, 40)), None, grid=(3, 4))
        assert np.unravel_index(np.nanargmax(err.regions), err.regions.shape) == (0, 3)
        assert np.nanmedian(err.regions) < 0.02 and err.regions[0, 3] > 0.1
        assert 10.0 < err.psnr < 30.0  # one bad region of twelve
        assert map_errors.query_map_error(0.8 * render + 0.1, render, np.ones((30, 40)), None).psnr > 60.0

    def test_uncovered_regions_count_as_bad(self):
        regions = [np.full((2, 2), 0.05), np.array([[0.05, np.nan], [0.05, 0.05]])]
        flags, shares, _ = map_errors.challenging_flags(regions, 0.5, 1.5)
        assert shares.tolist() == [0.0, 0.25] and flags.tolist() == [False, True]


@pytest.mark.slow
def test_the_real_fit_makes_the_map(tmp_path):
    """lsgsfw.fit itself (a few iterations): the photo world loads with a fitted map and measured flags."""
    dataset = load_dataset(photo_cfg(tmp_path, "dataset.fit_iterations=5"))
    assert dataset.map_path.name == "map.ply" and (dataset.map_path.parent / "fit_summary.json").is_file()
    assert len(dataset.load_scene()) > 100
    assert any(v.metadata["challenging"] for v in dataset.queries)


def test_the_photo_worlds_cache_key_ignores_what_only_the_gaussian_world_reads():
    """The photo world draws its layout, not the Gaussians: the Gaussian world's surface roughness
    must not invalidate a cached photo world (and its fitted map), a layout parameter must."""
    from lsgsfw.data.photo_world.params import PhotoWorldParams, photo_cache_hash
    from lsgsfw.data.synthetic_uav.presets import preset_params

    photo = PhotoWorldParams()
    smooth, rough = preset_params("tiny", surface_roughness=0.0), preset_params("tiny", surface_roughness=0.3)
    assert photo_cache_hash(smooth, photo) == photo_cache_hash(rough, photo)
    assert photo_cache_hash(smooth, photo) != photo_cache_hash(preset_params("tiny", surface_roughness=0.0, seed=1), photo)
