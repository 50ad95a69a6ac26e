"""The simulated plant's configuration as commands take it: a file, a variant, overrides.

Every failure is a ConfigError of one line naming the key (``plant.variants.low.ps_bar``)
and what to change, instead of pydantic's dump.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from learner.errors import ConfigError
from learner.plant_keys import format_plant_error
from learner.validation import read_toml
from sim_plant.config import BUILTIN_VARIANTS, PlantCatalog, PlantConfig


def plant_catalog(table: Mapping[str, Any], source: str) -> PlantCatalog:
    """A catalog from a ``[plant]`` table (base keys and ``variants``), each key checked by name."""
    data = dict(table)
    variants = data.pop("variants", {})
    if not isinstance(variants, dict) or not all(isinstance(v, dict) for v in variants.values()):
        raise ConfigError(f"{source}: plant.variants must be tables, e.g. [plant.variants.low_supply]")
    try:
        base = PlantConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {format_plant_error(exc, 'plant', '.')}") from None
    for name, overrides in variants.items():
        try:
            base.with_overrides(**overrides)
        except ValidationError as exc:
            prefix = f"plant.variants.{name}"
            raise ConfigError(f"{source}: {format_plant_error(exc, prefix, '.')}") from None
    return PlantCatalog(base=base, variants=variants)


def resolve_plant(
    path: str | Path | None,
    variant: str = "default",
    overrides: Mapping[str, Any] | None = None,
    override_prefix: str = "",
) -> PlantConfig:
    """The plant of ``variant`` in the ``[plant]`` table of ``path`` (defaults if None), then overrides."""
    source = f"plant file {str(path)!r}" if path is not None else "the plant defaults"
    if path is None:
        catalog = PlantCatalog()
    else:
        catalog = plant_catalog(read_toml(path, "plant file").get("plant", {}), source)
    if variant not in catalog.variants and variant not in BUILTIN_VARIANTS:
        raise ConfigError(
            f"unknown plant variant {variant!r} in {source}; known variants: {', '.join(catalog.names)}"
        )
    config = catalog.resolve(variant)
    if overrides:
        try:
            config = config.with_overrides(**overrides)
        except ValidationError as exc:
            prefix, separator = override_prefix.rstrip(), " " if override_prefix.endswith(" ") else "."
            raise ConfigError(format_plant_error(exc, prefix, separator)) from None
    return config


def plant_differences(path: str | Path | None, variant: str = "default") -> dict[str, Any]:
    """The keys of the resolved plant that differ from the defaults (lists as lists)."""
    resolved = resolve_plant(path, variant).model_dump()
    defaults = PlantConfig().model_dump()
    return {
        name: list(value) if isinstance(value, tuple) else value
        for name, value in resolved.items()
        if value != defaults[name]
    }
