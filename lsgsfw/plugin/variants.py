"""Named variants inside one component (hloc's ``confs = {...}``): a mask of the refiner, a backbone
of the retriever. Each variant is a dataclass schema (first field ``name: str = "<name>"``) and a
builder; the component's config holds the selected variant's node.

A variant is chosen in two equivalent ways on the command line:

* ``refiner/mask=none`` — the nested config group (the variant's schema is stored in Hydra's
  ConfigStore as ``refiner/mask/none`` by :meth:`Variants.store`), so its keys are checked at
  composition (``refiner.mask.tau=0.5``);
* ``refiner.mask=none`` — the name alone, which takes the variant's defaults (the form older
  configs used).

A new variant is one file (schema and builder) and one :meth:`Variants.add`; no dispatch to edit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Generic, TypeVar

from .schema import to_schema

if TYPE_CHECKING:
    from .registry import Registry

Built = TypeVar("Built")


@dataclass(frozen=True)
class Variant(Generic[Built]):
    name: str
    schema: type
    build: Callable[..., Built]  # called with an instance of ``schema`` (and the component's context)


class Variants(Generic[Built]):
    """The variants of one config key (``key`` names it in errors, e.g. ``"refiner.mask"``)."""

    def __init__(self, key: str) -> None:
        self.key = key
        self._variants: dict[str, Variant[Built]] = {}

    def add(self, schema: type, build: Callable[..., Built]) -> None:
        """Register ``build(cfg)`` for the variant named by ``schema``'s ``name`` default."""
        fields = {f.name: f for f in dataclasses.fields(schema)} if dataclasses.is_dataclass(schema) else {}
        name = fields["name"].default if "name" in fields else None
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.key}: the schema {getattr(schema, '__name__', schema)!r} needs a field `name: str = '<variant>'`")
        if name in self._variants:
            raise ValueError(f"{self.key}={name} is registered twice")
        self._variants[name] = Variant(name, schema, build)

    def remove(self, name: str) -> None:
        """Forget the variant ``name`` (a test's or an unloaded plugin's); unknown names raise."""
        self.get(name)
        del self._variants[name]

    def names(self) -> list[str]:
        """Registration order (the built-in ones first)."""
        return list(self._variants)

    def get(self, name: str) -> Variant[Built]:
        try:
            return self._variants[name]
        except KeyError:
            raise ValueError(f"{self.key} must be one of {', '.join(self._variants)}, got {name!r}") from None

    def config(self, value: Any) -> Any:
        """The checked schema instance of ``value``: a variant name (its defaults), a schema
        instance, or a mapping / DictConfig with a ``name`` (unknown keys and wrong types raise)."""
        if isinstance(value, str):
            return self.get(value).schema()
        name = getattr(value, "name", None) if not hasattr(value, "get") else value.get("name")
        if name is None:
            raise ValueError(f"{self.key} needs a name (one of {', '.join(self._variants)}), got {value!r}")
        return to_schema(self.get(str(name)).schema, value)

    def build(self, value: Any, *context: Any) -> Built:
        """The variant of ``value`` (see :meth:`config`) built with ``build(cfg, *context)``."""
        cfg = self.config(value)
        return self.get(cfg.name).build(cfg, *context)

    def store(self, registry: Registry, group: str) -> None:
        """Make every variant an option of the nested config group ``group`` (``"refiner/mask"``)."""
        for variant in self._variants.values():
            registry.add_config_option(group, variant.name, variant.schema)


__all__ = ["Variant", "Variants"]
