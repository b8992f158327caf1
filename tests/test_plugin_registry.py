"""The plugin manager factory and the registry."""

from __future__ import annotations

import sys
import textwrap
from dataclasses import dataclass

import pytest
import torch

from lsgsfw.interfaces import Refiner
from lsgsfw.plugin import BLOCK_ENV_VAR, Registry, UnknownComponentError, create_plugin_system, hookimpl
from lsgsfw.types import RefineResult

BUILTIN_PLUGINS = {"dataset_builtin", "renderer_torch", "retrieval_anyloc", "relpose_opencv", "relpose_reloc3r", "search_photometric", "refine_laplacian"}


@dataclass
class KeepPoseConfig:
    name: str = "keep_pose"


class KeepPoseRefiner(Refiner):
    """Returns the initial pose (the 'phase 2 only' baseline), used here to exercise the registry."""

    def refine(self, query, camera, init_cam_from_world, scene, renderer):
        return RefineResult(init_cam_from_world, 0.0, init_cam_from_world[None], torch.zeros(1))


class ExtraPlugin:
    __name__ = "extra_test_plugin"

    @hookimpl
    def lsgsfw_register(self, registry):
        registry.add("refiner", "keep_pose", lambda cfg: KeepPoseRefiner(), KeepPoseConfig)


def _fake_distribution(tmp_path, monkeypatch, module_source: str, ep_name: str = "broken_plugin") -> None:
    """Install (on sys.path) a distribution with one `lsgsfw` entry point pointing at a module."""
    dist_info = tmp_path / f"{ep_name}-0.3.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {ep_name}\nVersion: 0.3\n")
    (dist_info / "entry_points.txt").write_text(f"[lsgsfw]\n{ep_name} = {ep_name}_module\n")
    (tmp_path / f"{ep_name}_module.py").write_text(textwrap.dedent(module_source))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(f"{ep_name}_module", None)


def test_builtin_plugins_are_loaded_through_entry_points():
    system = create_plugin_system(store_in_hydra=False)
    loaded = {name for name, _ in system.manager.list_name_plugin()}
    assert BUILTIN_PLUGINS <= loaded | {f.name for f in system.failures}
    for entry in system.registry.entries():
        assert entry.distribution == "lsgsfw" or entry.plugin not in BUILTIN_PLUGINS


def test_unknown_name_lists_available_ones():
    system = create_plugin_system(extra_plugins=(ExtraPlugin(),), store_in_hydra=False)
    with pytest.raises(UnknownComponentError) as info:
        system.registry.get("refiner", "does_not_exist")
    message = str(info.value)
    assert "does_not_exist" in message and "keep_pose" in message


def test_registry_creates_and_checks_the_interface():
    system = create_plugin_system(extra_plugins=(ExtraPlugin(),), store_in_hydra=False)
    from omegaconf import OmegaConf

    refiner = system.registry.create("refiner", OmegaConf.structured(KeepPoseConfig))
    assert isinstance(refiner, KeepPoseRefiner)
    registry = Registry(store_in_hydra=False)
    registry.add("refiner", "not_a_refiner", lambda cfg: object(), _schema("not_a_refiner"))
    with pytest.raises(TypeError, match="not a Refiner"):
        registry.create("refiner", OmegaConf.create({"name": "not_a_refiner"}))


def _schema(name: str) -> type:
    return dataclass(type(f"Schema_{name}", (), {"__annotations__": {"name": str}, "name": name}))


def test_schema_must_name_the_component():
    registry = Registry(store_in_hydra=False)
    with pytest.raises(ValueError, match="needs a field `name: str = 'other'`"):
        registry.add("refiner", "other", lambda cfg: None, KeepPoseConfig)
    with pytest.raises(ValueError, match="unknown component kind"):
        registry.add("painter", "keep_pose", lambda cfg: None, KeepPoseConfig)


def test_duplicate_registration_is_refused():
    registry = Registry(store_in_hydra=False)
    registry.add("refiner", "keep_pose", lambda cfg: None, KeepPoseConfig)
    with pytest.raises(ValueError, match="registered twice"):
        registry.add("refiner", "keep_pose", lambda cfg: None, KeepPoseConfig)


def test_a_plugin_that_fails_to_import_is_reported_not_fatal(tmp_path, monkeypatch):
    _fake_distribution(tmp_path, monkeypatch, "raise ImportError('needs the package frobnicate')\n")
    system = create_plugin_system(store_in_hydra=False)
    failure = next(f for f in system.failures if f.name == "broken_plugin")
    assert "frobnicate" in failure.error and failure.version == "0.3"
    assert system.registry.names("renderer")  # the others still registered


class SpecnamePlugin:
    """Implements the hook under another function name; only pluggy's hook caller finds it."""

    __name__ = "specname_test_plugin"

    @hookimpl(specname="lsgsfw_register")
    def register(self, registry):
        registry.add("refiner", "keep_pose", lambda cfg: KeepPoseRefiner(), KeepPoseConfig)


class RaisingPlugin:
    __name__ = "raising_test_plugin"

    @hookimpl
    def lsgsfw_register(self, registry):
        raise RuntimeError("registry exploded")


class MisspeltHookPlugin:
    __name__ = "misspelt_test_plugin"

    @hookimpl
    def lsgsfw_regster(self, registry):  # no such hookspec
        registry.add("refiner", "keep_pose", lambda cfg: KeepPoseRefiner(), KeepPoseConfig)


def test_a_specname_hookimpl_registers_and_is_attributed_to_its_plugin():
    system = create_plugin_system(extra_plugins=(SpecnamePlugin(),), store_in_hydra=False)
    entry = system.registry.get("refiner", "keep_pose")
    assert entry.plugin == "specname_test_plugin"


def test_a_plugin_whose_register_hook_raises_is_reported_by_name():
    system = create_plugin_system(extra_plugins=(RaisingPlugin(), ExtraPlugin()), store_in_hydra=False)
    failure = next(f for f in system.failures if f.name == "raising_test_plugin")
    assert "registry exploded" in failure.error and "lsgsfw_register" in failure.error
    assert [f.name for f in system.failures if "registry exploded" in f.error] == ["raising_test_plugin"]
    assert "keep_pose" in system.registry.names("refiner")  # the other plugins still registered
    assert system.registry.names("renderer")
    assert "raising_test_plugin" in system.registry.unavailable


def test_a_plugin_with_an_unknown_hook_is_reported_not_fatal():
    system = create_plugin_system(extra_plugins=(MisspeltHookPlugin(),), store_in_hydra=False)
    failure = next(f for f in system.failures if f.name == "misspelt_test_plugin")
    assert "lsgsfw_regster" in failure.error
    assert not system.manager.has_plugin("misspelt_test_plugin")
    assert system.registry.names("renderer")


def test_hookspec_arguments_are_typed():
    import inspect

    from lsgsfw.plugin import hookspecs

    for hook in (hookspecs.lsgsfw_register, hookspecs.lsgsfw_configure):
        for parameter in inspect.signature(hook).parameters.values():
            assert parameter.annotation is not inspect.Parameter.empty, f"{hook.__name__}({parameter.name}) is untyped"
    assert inspect.signature(hookspecs.lsgsfw_register).parameters["registry"].annotation == "Registry"


def test_environment_variable_blocks_named_plugins(monkeypatch):
    monkeypatch.setenv(BLOCK_ENV_VAR, "refine_laplacian, relpose_reloc3r")
    system = create_plugin_system(store_in_hydra=False)
    assert set(system.blocked) == {"refine_laplacian", "relpose_reloc3r"}
    assert "laplacian" not in system.registry.names("refiner")
    assert "reloc3r" not in system.registry.names("relpose")


def test_plugins_command_lists_failures(tmp_path, monkeypatch, capsys):
    _fake_distribution(tmp_path, monkeypatch, "raise RuntimeError('boom at import')\n")
    from lsgsfw.cli import main

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "KIND" in out and "DISTRIBUTION" in out
    assert "broken_plugin" in out and "boom at import" in out
