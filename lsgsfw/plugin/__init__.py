"""Plugin system: pluggy hookspecs, the plugin-manager factory and the component registry."""

from .hookspecs import hookimpl, hookspec
from .manager import BLOCK_ENV_VAR, ENTRY_POINT_GROUP, PluginSystem, create_plugin_system, get_plugin_system, get_registry
from .registry import KINDS, ComponentEntry, Registry, StageNotAvailableError, UnknownComponentError

__all__ = [
    "hookimpl", "hookspec", "BLOCK_ENV_VAR", "ENTRY_POINT_GROUP", "PluginSystem", "create_plugin_system",
    "get_plugin_system", "get_registry", "KINDS", "ComponentEntry", "Registry", "StageNotAvailableError",
    "UnknownComponentError",
]
