"""Turning whatever a component is given as its config into an instance of its schema."""

from __future__ import annotations

from typing import Any, TypeVar

from omegaconf import OmegaConf

Schema = TypeVar("Schema")


def to_schema(schema: type[Schema], cfg: Any) -> Schema:
    """A checked ``schema`` instance from ``None`` (defaults), an instance, a dict or a DictConfig.

    Merging onto the structured schema applies Hydra's checks: an unknown key or a wrong type
    raises with the key's name, also when a component is built outside a Hydra app (tests, scripts).
    """
    if cfg is None:
        return schema()
    if isinstance(cfg, schema):
        return cfg
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), cfg))
