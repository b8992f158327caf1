"""Checks of a composed config that Hydra's types cannot express, run before anything is built.

Hydra refuses unknown keys and wrong types at composition; it does not know that ``pipeline.allocator``
takes two values, and it skips a misspelt option of an optional group (``experiment=papper``)
silently. These checks refuse both with the valid values, before a run writes or loads anything.
A schema field declares its values with :func:`choice`; the framework's own schemas do, and so can a
plugin's.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Callable, Mapping

from .errors import ConfigError, unknown_option_line

#: config groups that Hydra treats as ``optional``: a misspelt option would be skipped silently
OPTIONAL_GROUPS = ("experiment",)


def choice(default: Any, choices: tuple | Callable[[], Any]) -> Any:
    """A dataclass field whose value must be one of ``choices`` (a tuple, or a callable giving them)."""
    return dataclasses.field(default=default, metadata={"choices": choices})


def check_choices(cfg: Any, schemas: Mapping[str, type]) -> None:
    """Refuse a value outside the :func:`choice` of its field, in every node of ``schemas``.

    ``cfg`` is the composed ``LocalizeConfig``; ``schemas`` maps a top-level key to the schema of
    its node (``{"pipeline": PipelineConfig, "refiner": LaplacianRefinerConfig, ...}``).
    Raises ConfigError naming the option and the valid values.
    """
    for key, schema in schemas.items():
        if key in cfg and cfg[key] is not None:
            _check_node(cfg[key], schema, key)


def framework_schemas(cfg: Any) -> dict[str, type]:
    """Schemas of the framework's own nodes of ``cfg``: pipeline, query, eval and a built-in dataset."""
    from .config import ColmapDatasetConfig, EvalConfig, PipelineConfig, QueryConfig, SyntheticUAVConfig

    schemas: dict[str, type] = {"pipeline": PipelineConfig, "query": QueryConfig, "eval": EvalConfig}
    builtin_datasets = {"colmap": ColmapDatasetConfig, "synthetic_uav": SyntheticUAVConfig}
    dataset_name = cfg.dataset.get("name") if "dataset" in cfg else None
    if dataset_name in builtin_datasets:
        schemas["dataset"] = builtin_datasets[dataset_name]
    return schemas


def _check_node(node: Any, schema: type, prefix: str) -> None:
    try:
        types = typing.get_type_hints(schema)  # annotations are strings under `from __future__ import annotations`
    except (NameError, TypeError):
        types = {}
    for field in dataclasses.fields(schema):
        if field.name not in node:
            continue
        value = node[field.name]
        nested = types.get(field.name)
        if dataclasses.is_dataclass(nested) and value is not None:
            _check_node(value, nested, f"{prefix}.{field.name}")
            continue
        choices = field.metadata.get("choices")
        if choices is None or value is None:
            continue
        valid = list(choices() if callable(choices) else choices)
        if value not in valid:
            raise ConfigError(f"{prefix}.{field.name}={value}: not a valid value; valid: {', '.join(map(str, valid))}")


def check_optional_groups(choices: Mapping[str, Any], options_of: Callable[[str], list[str]]) -> None:
    """Refuse an option of an optional group (``experiment=...``) that does not exist.

    ``choices`` are Hydra's ``hydra.runtime.choices``; ``options_of(group)`` lists a group's options.
    """
    for group in OPTIONAL_GROUPS:
        option = choices.get(group)
        if option is not None and option not in options_of(group):
            raise ConfigError(unknown_option_line(group, str(option), options_of(group)))


__all__ = ["OPTIONAL_GROUPS", "check_choices", "check_optional_groups", "choice", "framework_schemas"]
