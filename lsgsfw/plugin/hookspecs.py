"""Hook specifications of lsgsfw (pluggy), modelled on pytest's ``hookspec.py``.

A plugin is a module (or object) that implements one or more of the hooks below, marked with
:data:`lsgsfw.plugin.hookimpl`, and is announced through the ``lsgsfw`` entry-point group::

    [project.entry-points.lsgsfw]
    my_plugin = "my_package.plugin_module"

Hooks only *register* components; the config selects an implementation by name. Never rely
on the order in which pluggy calls the hooks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:  # annotations only, as in pytest's hookspec.py: the specs import nothing at run time
    from omegaconf import DictConfig

    from .registry import Registry

PROJECT_NAME = "lsgsfw"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def lsgsfw_register(registry: Registry) -> None:
    """Register components with the registry.

    :param lsgsfw.plugin.Registry registry: call ``registry.add(kind, name, factory, schema)``
        for every component the plugin provides. ``kind`` is one of :data:`lsgsfw.plugin.KINDS`
        (``renderer``, ``retriever``, ``relpose``, ``searcher``, ``refiner``, ``dataset``);
        ``factory(cfg)`` builds the component from its config, which :meth:`Registry.create` has
        merged onto ``schema`` (a dataclass whose ``name`` field defaults to ``name``), so ``cfg``
        is a typed DictConfig whatever the caller passed. The schema is stored in Hydra's
        ConfigStore under group ``kind``, so ``kind=name`` selects it on the command line. Named
        variants inside a component (the refiner's masks) are options of a nested group, stored
        with ``registry.add_config_option`` (see :class:`lsgsfw.plugin.variants.Variants`).

    Called once per plugin; an exception is reported as that plugin's failure and the other plugins
    still register. The implementation may have another name if it is marked
    ``@hookimpl(specname="lsgsfw_register")``.

    Keep heavy imports (torch models, OpenCV) inside the factory so that listing plugins stays fast
    and a missing optional dependency only breaks that component when it is selected.
    """


@hookspec
def lsgsfw_configure(config: DictConfig) -> None:
    """Called once with the composed run config (an OmegaConf DictConfig) before a run starts.

    :param omegaconf.DictConfig config: read-only; use it to set up logging or warn about
        combinations the plugin does not support.
    """
