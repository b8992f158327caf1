"""Readable run-folder names: Hydra's ``override_dirname`` with every path shortened.

``hydra.run.dir`` and the sweep subdir are named after the command's overrides. A value that holds
a path (``dataset.root=/data/scenes/garden``) would put slashes into the name, i.e. a folder tree
that repeats the path. Such a value becomes its last part and a short hash of the whole value
(``dataset.root=garden-3f9c2a``), so two scenes called ``garden`` stay apart. Without a path the
name is exactly Hydra's ``override_dirname``, so runs made before resume in the same folder.
"""

from __future__ import annotations

import hashlib
from typing import Iterable

RESOLVER = "lsgsfw_run_name"
ITEM_SEP = ","
HASH_LENGTH = 6


def _key_of(line: str) -> str:
    """The key or group of an override line (``+a.b=c`` -> ``a.b``), as Hydra's ``key_or_group``."""
    return line.split("=", 1)[0].lstrip("+~")


def shorten_path_value(line: str) -> str:
    """``key=<last part>-<hash>`` when the value of ``key=value`` holds a path, else ``line`` unchanged."""
    if "=" not in line:
        return line
    key, value = line.split("=", 1)
    if "/" not in value and "\\" not in value:
        return line
    parts = [part for part in value.replace("\\", "/").split("/") if part]
    digest = hashlib.sha1(value.encode("utf-8")).hexdigest()[:HASH_LENGTH]
    return f"{key}={(parts[-1] if parts else 'root')}-{digest}"


def run_name(overrides: Iterable[str], exclude_keys: Iterable[str] = ()) -> str:
    """The folder name of a run's overrides: Hydra's ``override_dirname`` (the lines minus the
    excluded keys, sorted, joined by ``,``) with :func:`shorten_path_value` applied to each."""
    excluded = set(exclude_keys)
    lines = sorted(str(line) for line in overrides if _key_of(str(line)) not in excluded)
    return ITEM_SEP.join(shorten_path_value(line) for line in lines)


def register_run_name_resolver() -> None:
    """Make ``${lsgsfw_run_name:${hydra.overrides.task},EXCLUDE_KEYS}`` available to the configs."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, lambda overrides, exclude=(): run_name(overrides, exclude or ()))


__all__ = ["run_name", "shorten_path_value", "register_run_name_resolver", "RESOLVER"]
