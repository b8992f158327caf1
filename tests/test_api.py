"""The Python API: the config of `lsgsfw localize`, the process set up as the CLI does, one image at a time."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

import lsgsfw.runtime as runtime
from lsgsfw.api import Localizer
from lsgsfw.errors import ConfigError
from lsgsfw.eval.records import load_records
from lsgsfw.geometry import pose_from_qvec_tvec

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
from colmap_layout import make_colmap_dataset  # noqa: E402 (the tiny hand-made colmap folder of tests/data)


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LSGSFW_CACHE", str(tmp_path / "cache"))


@pytest.fixture
def scene(tmp_path) -> Path:
    return make_colmap_dataset(tmp_path / "scene")


@pytest.fixture(scope="module")
def loc(tmp_path_factory) -> Localizer:
    """Built once for the module: the tests only localize with it."""
    root = make_colmap_dataset(tmp_path_factory.mktemp("scene"))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("LSGSFW_CACHE", str(tmp_path_factory.mktemp("cache")))
        return Localizer.from_config(["dataset=colmap", f"dataset.root={root}", "pipeline.phases=1"])


@pytest.mark.usefixtures("tmp_cache")
class TestFromConfig:
    def test_sets_up_threads_and_allocator_as_the_cli(self, scene, monkeypatch):
        kept = []
        monkeypatch.setattr(runtime, "keep_freed_memory", lambda: kept.append(True) or True)
        previous = torch.get_num_threads()
        torch.set_num_threads(2)
        try:
            Localizer.from_config(["dataset=colmap", f"dataset.root={scene}", "pipeline.phases=1"])
            assert torch.get_num_threads() == 1 and kept == [True]
        finally:
            torch.set_num_threads(previous)

    def test_refine_photos_come_from_the_dataset_database(self, scene):
        loc = Localizer.from_config(["dataset=colmap", f"dataset.root={scene}", "pipeline.phases=1", "pipeline.refine_photos=2"])
        assert loc._engine.refine_photos == 2
        assert [view.name for view in loc._engine.database] == [view.name for view in loc.dataset.database]

    def test_composes_the_cli_config(self, loc):
        assert Path(loc.cfg.dataset.root).is_dir() and loc.cfg.pipeline.phases == 1
        assert loc.cfg.refiner.name == "laplacian"  # the defaults of conf/config.yaml
        assert len(loc.dataset.database) == 4 and len(loc.dataset.queries) == 3

    def test_user_errors_are_the_cli_ones(self, tmp_path):
        with pytest.raises(FileNotFoundError, match="dataset folder not found"):
            Localizer.from_config(["dataset=colmap", f"dataset.root={tmp_path / 'nowhere'}", "pipeline.phases=1"])
        with pytest.raises(ConfigError, match="experiment=papper: no such option"):
            Localizer.from_config(["dataset=colmap", f"dataset.root={tmp_path / 'nowhere'}", "experiment=papper"])


class TestLocalize:
    def test_a_dataset_image_by_path_name_or_tensor(self, loc):
        by_path = loc.localize(Path(loc.cfg.dataset.root) / "images" / "frame_03.png")
        by_name = loc.localize("frame_03.png")
        view = loc.dataset.view("frame_03.png")
        by_tensor = loc.localize(view.load_image(), camera=view.camera)
        assert by_path.name == by_name.name == "frame_03.png" and by_tensor.name is None
        assert torch.equal(by_path.cam_from_world, by_name.cam_from_world)
        assert torch.equal(by_path.cam_from_world, by_tensor.cam_from_world)

    def test_result_fields(self, loc):
        result = loc.localize("frame_03.png")
        assert result.cam_from_world.shape == (4, 4) and result.cam_from_world.dtype == torch.float64
        assert torch.allclose(pose_from_qvec_tvec(result.qvec, result.tvec).double(), result.cam_from_world, atol=1e-9)
        assert set(result.phase_poses) == {1} and torch.equal(result.phase_poses[1], result.cam_from_world)
        assert result.timings["retrieval"] > 0 and result.timings["total"] >= result.timings["retrieval"]
        assert result.confidence is None or 0.0 <= result.confidence <= 1.0
        assert result.camera_center.shape == (3,)

    def test_an_image_outside_the_dataset_needs_its_camera(self, loc, tmp_path):
        from lsgsfw.io.images import write_image

        view = loc.dataset.view("frame_03.png")
        outside = tmp_path / "photo.png"
        write_image(outside, view.load_image())
        with pytest.raises(ValueError, match="pass its camera"):
            loc.localize(outside)
        assert loc.localize(outside, camera=view.camera).name is None

    def test_bad_images_are_refused(self, loc):
        camera = loc.dataset.view("frame_03.png").camera
        with pytest.raises(ValueError, match="is 8x8 but its camera is 40x30"):
            loc.localize(torch.zeros(8, 8, 3), camera=camera)
        with pytest.raises(ValueError, match=r"\[H, W, 3\] float tensor"):
            loc.localize(torch.zeros(3, 30, 40), camera=camera)


@pytest.mark.slow
@pytest.mark.ci
def test_same_pose_as_the_cli(tiny_run, tiny_cache, monkeypatch):
    """One query of the tiny benchmark, all three phases: the API gives the poses of the CLI's run
    (``tiny_run``, tests/conftest.py: `lsgsfw localize dataset.preset=tiny`, shared with tests/e2e)."""
    monkeypatch.setenv("LSGSFW_CACHE", str(tiny_cache))
    query = "frame_0003.jpg"
    record = {r["name"]: r for r in load_records(tiny_run / "results.jsonl")}[query]
    assert record["status"] == "ok", record["error"]

    result = Localizer.from_config(["dataset.preset=tiny"]).localize(query)
    assert set(result.phase_poses) == {1, 2, 3}
    for phase, pose in result.phase_poses.items():
        expected = pose_from_qvec_tvec(record["phases"][str(phase)]["qvec"], record["phases"][str(phase)]["tvec"]).double()
        assert torch.allclose(pose, expected, atol=1e-6), (phase, pose, expected)
