"""Plugin manager factory: hookspecs -> entry points of group ``lsgsfw`` -> check -> registry."""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import traceback
from dataclasses import dataclass, field
from functools import lru_cache

import pluggy

from . import hookspecs
from .registry import Registry

ENTRY_POINT_GROUP = "lsgsfw"
#: comma-separated plugin (entry-point) names that are not loaded
BLOCK_ENV_VAR = "LSGSFW_DISABLE_PLUGINS"


@dataclass
class PluginFailure:
    name: str
    distribution: str
    version: str
    error: str


@dataclass
class PluginSystem:
    """The loaded plugins, the registry they filled, and the plugins that failed or were blocked."""

    manager: pluggy.PluginManager
    registry: Registry
    failures: list[PluginFailure] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)


def blocked_plugin_names() -> set[str]:
    return {name.strip() for name in os.environ.get(BLOCK_ENV_VAR, "").split(",") if name.strip()}


def yaml_options() -> dict[str, set[str]]:
    """Options that have a YAML file in the packaged configs (``lsgsfw_conf``), per group."""
    from importlib.resources import files

    root = files("lsgsfw_conf")
    options: dict[str, set[str]] = {}
    for group in root.iterdir():
        if group.is_dir():
            options[group.name] = {p.name[: -len(".yaml")] for p in group.iterdir() if p.name.endswith(".yaml")}
    return options


def create_plugin_system(extra_plugins: tuple[object, ...] = (), store_in_hydra: bool = True) -> PluginSystem:
    """Build a plugin manager and registry.

    1. add the hookspecs; 2. load every entry point of group ``lsgsfw`` that is not blocked by
    ``$LSGSFW_DISABLE_PLUGINS`` (an import error is recorded, not raised); 3. register
    ``extra_plugins`` (tests); 4. check the hook implementations against the specs (a plugin that
    fails the check is unregistered and recorded); 5. call ``lsgsfw_register`` plugin by plugin so
    that every entry records which plugin added it and an exception is blamed on its plugin.
    """
    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    system = PluginSystem(pm, Registry(yaml_options(), store_in_hydra=store_in_hydra))
    origins = _load_entry_points(system)
    for plugin in extra_plugins:
        name = getattr(plugin, "__name__", None) or type(plugin).__name__
        pm.register(plugin, name=name)
        origins[name] = ("", "")
    _unregister_invalid_plugins(system, origins)
    _call_register_hooks(system, origins)
    system.registry.unavailable = {f.name: f.error.splitlines()[0] for f in system.failures}
    system.registry.unavailable.update({name: f"blocked by ${BLOCK_ENV_VAR}" for name in system.blocked})
    if store_in_hydra:
        system.registry.store_missing_yaml_options()
    return system


def _load_entry_points(system: PluginSystem) -> dict[str, tuple[str, str]]:
    """Register the plugin of every entry point that is not blocked; ``{plugin: (distribution, version)}``."""
    pm = system.manager
    blocked = blocked_plugin_names()
    origins: dict[str, tuple[str, str]] = {}
    for ep in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        dist = ep.dist.name if ep.dist is not None else ""
        version = ep.dist.version if ep.dist is not None else ""
        if ep.name in blocked:
            pm.set_blocked(ep.name)
            system.blocked.append(ep.name)
            continue
        if pm.has_plugin(ep.name) or pm.is_blocked(ep.name):
            continue
        try:
            pm.register(ep.load(), name=ep.name)  # also validates each hookimpl against its spec
        except Exception as exc:  # a broken plugin is reported, not fatal
            system.failures.append(PluginFailure(ep.name, dist, version, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"))
            continue
        origins[ep.name] = (dist, version)
    return origins


def _unregister_invalid_plugins(system: PluginSystem, origins: dict[str, tuple[str, str]]) -> None:
    """``check_pending`` raises for the first hookimpl without a spec (a misspelt hook name); drop
    that plugin, record why, and check again, so one such plugin does not stop the others."""
    pm = system.manager
    while True:
        try:
            pm.check_pending()
            return
        except pluggy.PluginValidationError as exc:
            name = pm.get_name(exc.plugin) or repr(exc.plugin)
            pm.unregister(exc.plugin)
            system.failures.append(PluginFailure(name, *origins.pop(name, ("", "")), f"PluginValidationError: {exc}"))


def _call_register_hooks(system: PluginSystem, origins: dict[str, tuple[str, str]]) -> None:
    """Call ``lsgsfw_register`` through pluggy, one plugin at a time.

    Going through the hook caller (not ``getattr(plugin, "lsgsfw_register")``) means pluggy finds
    the implementations: ``@hookimpl(specname="lsgsfw_register")`` and several implementations in
    one plugin work. One subset caller per plugin lets an exception be blamed on its plugin
    without stopping the others.
    """
    pm = system.manager
    hook = pm.hook.lsgsfw_register
    plugins = {id(impl.plugin): impl.plugin for impl in reversed(hook.get_hookimpls())}  # pluggy's call order
    for plugin in plugins.values():
        name = pm.get_name(plugin)
        dist, version = origins.get(name, ("", ""))
        others = [other for other in plugins.values() if other is not plugin]
        system.registry.current_plugin = (name, dist, version)
        try:
            pm.subset_hook_caller("lsgsfw_register", remove_plugins=others)(registry=system.registry)
        except Exception as exc:
            system.failures.append(PluginFailure(name, dist, version, f"{type(exc).__name__} in lsgsfw_register: {exc}"))
    system.registry.current_plugin = ("", "", "")


@lru_cache(maxsize=1)
def get_plugin_system() -> PluginSystem:
    """The process-wide plugin system (built once; ConfigStore entries are global too)."""
    return create_plugin_system()


def get_registry() -> Registry:
    return get_plugin_system().registry
