"""Registry of components: kind -> name -> (factory, config schema)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

from ..interfaces import INTERFACES

KINDS = tuple(INTERFACES)


class UnknownComponentError(KeyError):
    """A config names a component that no loaded plugin registered."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly
        return str(self.args[0])


class StageNotAvailableError(RuntimeError):
    """A stage was selected whose plugin is not available (missing or failed to import)."""


@dataclass(frozen=True)
class ComponentEntry:
    """One registered component."""

    kind: str
    name: str
    factory: Callable[[Any], Any]
    schema: type
    plugin: str = ""  # name of the plugin that registered it
    distribution: str = ""
    version: str = ""


class Registry:
    """Maps ``kind -> name -> ComponentEntry``; filled by the ``lsgsfw_register`` hook.

    Adding an entry also stores its config schema in Hydra's ConfigStore as
    ``<kind>/<name>_schema`` (extended by the YAML option ``conf/<kind>/<name>.yaml`` where it
    exists) and, for components without a YAML option (third-party plugins), as ``<kind>/<name>``.
    """

    def __init__(self, yaml_options: dict[str, set[str]] | None = None, store_in_hydra: bool = True) -> None:
        self._entries: dict[str, dict[str, ComponentEntry]] = {kind: {} for kind in KINDS}
        self._yaml_options = yaml_options if yaml_options is not None else {}
        self._store_in_hydra = store_in_hydra
        self.current_plugin: tuple[str, str, str] = ("", "", "")  # (plugin, distribution, version)
        self.unavailable: dict[str, str] = {}  # plugin name -> why it is not loaded (failed/blocked)

    def add(self, kind: str, name: str, factory: Callable[[Any], Any], schema: type) -> None:
        """Register ``factory`` (called with the config node) and its dataclass ``schema``."""
        if kind not in self._entries:
            raise ValueError(f"unknown component kind {kind!r}; kinds are {', '.join(KINDS)}")
        if not dataclasses.is_dataclass(schema):
            raise TypeError(f"config schema of {kind}/{name} must be a dataclass, got {schema!r}")
        fields = {f.name: f for f in dataclasses.fields(schema)}
        if "name" not in fields or fields["name"].default != name:
            raise ValueError(f"config schema {schema.__name__} of {kind}/{name} needs a field `name: str = {name!r}`")
        if name in self._entries[kind]:
            other = self._entries[kind][name]
            raise ValueError(f"{kind}/{name} is registered twice: by {other.plugin!r} and by {self.current_plugin[0]!r}")
        plugin, dist, version = self.current_plugin
        self._entries[kind][name] = ComponentEntry(kind, name, factory, schema, plugin, dist, version)
        if self._store_in_hydra:
            from hydra.core.config_store import ConfigStore

            cs = ConfigStore.instance()
            cs.store(group=kind, name=f"{name}_schema", node=schema)
            if name not in self._yaml_options.get(kind, set()):
                cs.store(group=kind, name=name, node=schema)

    def get(self, kind: str, name: str) -> ComponentEntry:
        """The entry ``kind/name``; an unknown name fails with the available names."""
        if kind not in self._entries:
            raise UnknownComponentError(f"unknown component kind {kind!r}; kinds are {', '.join(KINDS)}")
        try:
            return self._entries[kind][name]
        except KeyError:
            available = ", ".join(sorted(self._entries[kind])) or "(none)"
            unavailable = "; ".join(f"{plugin}: {why}" for plugin, why in sorted(self.unavailable.items()))
            raise UnknownComponentError(
                f"no {kind} named {name!r} is registered; available {kind}s: {available}"
                + (f". Plugins not loaded: {unavailable}" if unavailable else "")
            ) from None

    def default_config(self, kind: str, name: str) -> Any:
        """An instance of the schema of ``kind/name`` with its defaults (its YAML option may set others)."""
        return self.get(kind, name).schema()

    def create(self, kind: str, cfg: Any) -> Any:
        """Build a component and check it implements its interface: the one way to build one.

        ``cfg`` is a component name (its schema's defaults), a schema instance, or a mapping /
        DictConfig with a ``name``. The factory gets it merged onto the entry's schema (a typed
        DictConfig), so an unknown key or a wrong type raises here, with the key, whoever builds
        the component (pipeline, API, ``lsgsfw render``, tests); a mandatory value left unset
        (``???``) raises only when the component reads it.
        """
        from omegaconf import OmegaConf

        name = cfg if isinstance(cfg, str) else (cfg.get("name") if hasattr(cfg, "get") else getattr(cfg, "name", None))
        if name is None:
            raise UnknownComponentError(f"a {kind} config needs a name; available {kind}s: {', '.join(self.names(kind)) or '(none)'}")
        entry = self.get(kind, str(name))
        node = OmegaConf.structured(entry.schema)
        if not isinstance(cfg, str):
            node = OmegaConf.merge(node, cfg if OmegaConf.is_config(cfg) or hasattr(cfg, "get") else OmegaConf.structured(cfg))
        component = entry.factory(node)
        interface = INTERFACES[kind]
        if not isinstance(component, interface):
            raise TypeError(f"factory of {kind}/{name} returned {type(component).__name__}, not a {interface.__name__}")
        return component

    def add_config_option(self, group: str, name: str, schema: type) -> None:
        """Store ``schema`` as option ``name`` of a nested config group of a component
        (``"refiner/mask"``: the refiner's masks, see :class:`lsgsfw.plugin.variants.Variants`)."""
        kind = group.split("/", 1)[0]
        if kind not in self._entries or "/" not in group:
            raise ValueError(f"nested config group {group!r} must be <kind>/<key> with a kind of {', '.join(KINDS)}")
        if self._store_in_hydra:
            from hydra.core.config_store import ConfigStore

            ConfigStore.instance().store(group=group, name=name, node=schema)

    def store_missing_yaml_options(self) -> None:
        """Let YAML options of unavailable plugins compose, so that choosing one fails at build time
        with the registry's message (available names, why the plugin is missing) instead of a
        missing-schema error from Hydra."""
        from hydra.core.config_store import ConfigStore

        cs = ConfigStore.instance()
        for kind, names in self._yaml_options.items():
            if kind not in self._entries:
                continue
            for name in names - set(self._entries[kind]):
                cs.store(group=kind, name=f"{name}_schema", node={"name": name})

    def names(self, kind: str) -> list[str]:
        return sorted(self._entries[kind])

    def entries(self) -> list[ComponentEntry]:
        return [entry for kind in KINDS for _, entry in sorted(self._entries[kind].items())]
