"""The workflow configuration: its schema, with every default, and completed sections.

``config.schema.yaml`` beside this module is the schema of ``config.yaml`` and the one place
where defaults live (every key has a ``default``). The Snakefile validates the config against
it with Snakemake's ``validate``, which fills the defaults in; library code and tests get the
same completed config from :func:`complete_config` and single sections from
:func:`config_section`, so a settings object is built straight from its section.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any, Mapping

import jsonschema
import yaml

#: The schema file, shipped as package data (the Snakefile validates against it).
SCHEMA_PATH = Path(__file__).with_name("config.schema.yaml")


class ConfigError(ValueError):
    """A config that does not match the schema; the message names the key."""


@functools.cache
def _schema() -> dict[str, Any]:
    with open(SCHEMA_PATH, encoding="utf-8") as handle:
        return yaml.safe_load(handle)


def config_schema() -> dict[str, Any]:
    """A copy of the config schema (a JSON-schema dict)."""
    return copy.deepcopy(_schema())


def _with_defaults(validator_class: type) -> type:
    """A validator class that fills each missing property's ``default`` before validating it.

    The jsonschema FAQ recipe, as Snakemake's ``validate`` uses it, except that defaults are
    copied: filling a nested default never changes the schema itself.
    """
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):  # noqa: ANN001 - jsonschema's signature
        if isinstance(instance, dict):
            for name, subschema in properties.items():
                if "default" in subschema:
                    instance.setdefault(name, copy.deepcopy(subschema["default"]))
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


_FILLING_VALIDATOR = _with_defaults(jsonschema.Draft202012Validator)


def _validated(instance: Any, schema: Mapping[str, Any], where: str) -> Any:
    instance = copy.deepcopy(instance)
    error = jsonschema.exceptions.best_match(_FILLING_VALIDATOR(schema).iter_errors(instance))
    if error is None:
        return instance
    key = ".".join(str(part) for part in (where, *error.absolute_path) if part != "")
    if error.validator == "additionalProperties" and isinstance(error.instance, dict):
        known = error.schema.get("properties", {})
        unknown = sorted(str(name) for name in error.instance if name not in known)
        names = ", ".join(f"{key}.{name}" if key else name for name in unknown)
        raise ConfigError(f"config: unknown key {names} (known: {', '.join(sorted(known))})")
    raise ConfigError(f"config {key or 'file'}: {error.message}")


def complete_config(config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The whole config, validated, with every missing key set to its default.

    Parameters
    ----------
    config : mapping or None
        As read from ``config.yaml`` (None or ``{}``: every default).

    Returns
    -------
    dict
        A new dict; ``config`` is not changed.

    Raises
    ------
    ConfigError
        An unknown key or a value outside the schema, naming the key.
    """
    return _validated(dict(config or {}), _schema(), "")


def config_section(name: str, values: Any = None) -> Any:
    """One top-level section (``body``, ``dynamics``, ``qp``, ``limits``, ...) with defaults filled.

    Parameters
    ----------
    name : str
        The section's key in the config.
    values : the section as given (None: every default)

    Returns
    -------
    The completed section (a new object).

    Raises
    ------
    ConfigError
        Unknown section, unknown key or a value outside the schema.
    """
    properties = _schema()["properties"]
    if name not in properties:
        raise ConfigError(f"config: unknown section {name!r} (known: {sorted(properties)})")
    schema = properties[name]
    if values is None:
        values = copy.deepcopy(schema["default"])
    return _validated(values, schema, name)


def corpus_config(entry: Mapping[str, Any]) -> dict[str, Any]:
    """One ``corpora`` entry with its defaults filled (format, length_unit, up_axis, ...).

    ``name`` and ``path`` may be absent here (reading one clip needs neither); the workflow's
    validation requires them.
    """
    schema = {k: v for k, v in _schema()["properties"]["corpora"]["items"].items() if k != "required"}
    return _validated(dict(entry), schema, "corpora[]")
