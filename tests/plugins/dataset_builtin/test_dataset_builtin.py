"""Datasets are a plugin kind: chosen by name through the registry, from Hydra as from Python."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import lsgsfw.plugin.manager as manager
from lsgsfw.config import TransformsJsonDatasetConfig, store_framework_configs
from lsgsfw.data import Dataset, load_dataset, load_transforms_json_dataset_dir
from lsgsfw.io.errors import FormatError
from lsgsfw.plugin import BLOCK_ENV_VAR, UnknownComponentError, create_plugin_system, get_plugin_system, hookimpl
from lsgsfw.testing.contracts.dataset import tiny_capture
from test_dataset_builtin_contract import write_transforms_capture


@pytest.fixture(scope="module")
def capture():
    return tiny_capture()


@pytest.fixture
def capture_dir(tmp_path, capture):
    return write_transforms_capture(tmp_path / "capture", capture)


def test_the_builtin_datasets_are_registered_by_their_plugin():
    registry = get_plugin_system().registry
    for name in ("colmap", "synthetic_uav", "transforms_json"):
        assert registry.get("dataset", name).plugin == "dataset_builtin"


def test_hydra_selects_transforms_json_by_name(capture_dir):
    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        cfg = compose("config", overrides=["dataset=transforms_json", f"dataset.root={capture_dir}", "dataset.query_offset=1"])
    dataset = load_dataset(cfg.dataset)  # the pipeline's call
    assert dataset.name == "transforms_json" and len(dataset.database) + len(dataset.queries) == 7
    assert [view.name for view in dataset.queries] == ["images/frame_01.png", "images/frame_04.png"]


def test_transforms_json_downscales_images_with_k(capture_dir, capture):
    dataset = load_transforms_json_dataset_dir(capture_dir, max_image_size=20)
    view = dataset.database[0]
    original = capture.cameras[0]  # 40 x 30
    assert (view.camera.width, view.camera.height) == (20, 15)
    assert (view.camera.fx, view.camera.cx) == (original.fx / 2, original.cx / 2)
    assert view.load_image().shape == (15, 20, 3)


def test_transforms_json_errors_name_the_problem(tmp_path, capture_dir):
    with pytest.raises(ValueError, match="dataset.root=DIR"):
        load_dataset(OmegaConf.structured(TransformsJsonDatasetConfig))
    with pytest.raises(FileNotFoundError, match="dataset folder not found"):
        load_transforms_json_dataset_dir(tmp_path / "nowhere")
    json_path = capture_dir / "transforms.json"
    json_path.write_text(json_path.read_text().replace("frame_02.png", "frame_01.png"))
    with pytest.raises(FormatError, match="more than once: images/frame_01.png"):
        load_transforms_json_dataset_dir(capture_dir)


@dataclass
class ListedDatasetConfig:
    name: str = "listed"
    root: str = ""


class ThirdPartyDatasetPlugin:
    """A format added from outside the core: one registration, no edit of lsgsfw/."""

    __name__ = "third_party_dataset"

    @hookimpl
    def lsgsfw_register(self, registry):
        registry.add("dataset", "listed", lambda cfg: load_transforms_json_dataset_dir(cfg.root, name="listed"), ListedDatasetConfig)


def test_a_third_party_dataset_is_loaded_by_name(monkeypatch, capture_dir):
    system = create_plugin_system(extra_plugins=(ThirdPartyDatasetPlugin(),), store_in_hydra=False)
    monkeypatch.setattr(manager, "get_plugin_system", lambda: system)
    dataset = load_dataset(OmegaConf.create({"name": "listed", "root": str(capture_dir)}))
    assert isinstance(dataset, Dataset) and dataset.name == "listed"


def test_a_factory_that_returns_no_dataset_is_refused(monkeypatch):
    system = create_plugin_system(store_in_hydra=False)
    system.registry.add("dataset", "listed", lambda cfg: [], ListedDatasetConfig)
    monkeypatch.setattr(manager, "get_plugin_system", lambda: system)
    with pytest.raises(TypeError, match="not a Dataset"):
        load_dataset(OmegaConf.create({"name": "listed"}))


def test_blocking_the_plugin_removes_the_datasets(monkeypatch, capture_dir):
    monkeypatch.setenv(BLOCK_ENV_VAR, "dataset_builtin")
    system = create_plugin_system(store_in_hydra=False)
    monkeypatch.setattr(manager, "get_plugin_system", lambda: system)
    with pytest.raises(UnknownComponentError, match="no dataset named 'transforms_json'.*dataset_builtin: blocked"):
        load_dataset(OmegaConf.create({"name": "transforms_json", "root": str(capture_dir)}))
