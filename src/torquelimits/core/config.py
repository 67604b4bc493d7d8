"""The workflow configuration: its schema, with every default, and completed sections.

``config.schema.yaml`` beside this module is the schema of ``config.yaml`` and the one place
where defaults live (every key has a ``default``). The Snakefile validates the config against
it with Snakemake's ``validate``, which fills the defaults in; library code and tests get the
same completed config from :func:`complete_config` and single sections from
:func:`config_section`, so a settings object is built straight from its section.
"""

from __future__ import annotations

import copy
import difflib
import functools
import json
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


#: Errors reported by one ConfigError; the rest are counted.
MAX_REPORTED = 10
_TYPE_WORDS = {"string": "a string", "number": "a number", "integer": "an integer", "boolean": "true or false",
               "null": "null", "object": "a mapping", "array": "a list"}


def _plain(value: Any, width: int = 60) -> str:
    """A config value as the user wrote it in YAML: null, true, 'text', 1.5, [a, b]."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (dict, list)):
        text = json.dumps(value, default=str)
    else:
        text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _key_path(where: str, parts: Any) -> str:
    """``corpora[0].length_unit`` from a section prefix and a jsonschema error path."""
    path = where
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else f".{part}" if path else str(part)
    return path


def _suggestion(word: Any, choices: Any) -> str:
    """" (did you mean x?)" for the closest of ``choices`` (difflib), or ""."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def _allowed(schema: Mapping[str, Any]) -> str:
    """What a subschema allows, in words (for oneOf alternatives)."""
    if "enum" in schema:
        return "one of " + ", ".join(_plain(v) if not isinstance(v, str) else v for v in schema["enum"])
    kinds = schema.get("type", [])
    kinds = [kinds] if isinstance(kinds, str) else list(kinds)
    if kinds == ["object"] and "properties" in schema:
        return f"a mapping with keys {', '.join(schema['properties'])}"
    return " or ".join(_TYPE_WORDS.get(k, k) for k in kinds) or "a valid value"


def _error_lines(error: jsonschema.ValidationError, where: str) -> list[str]:
    """One line per problem of a validation error: key path, value, what is allowed."""
    key = _key_path(where, error.absolute_path)
    value, schema, kind = error.instance, error.schema, error.validator
    if kind == "additionalProperties" and isinstance(value, dict):
        known = list(schema.get("properties", {}))
        unknown = [name for name in value if name not in known]
        return [f"config: unknown key {_key_path(key, [name])} = {_plain(value[name])}{_suggestion(name, known)}; "
                f"allowed in {key or 'the top level'}: {', '.join(known)}" for name in unknown]
    if kind == "required":
        missing = [name for name in error.validator_value if name not in value]
        return [f"config: required key {_key_path(key, [name])} is missing" for name in missing]
    limit = error.validator_value
    if kind in ("oneOf", "anyOf"):
        # The value has the type of one alternative: what is wrong inside it.
        inside = [e for e in error.context if len(e.absolute_path) > len(error.absolute_path)
                  or e.validator not in ("type", "enum")]
        if inside:
            return [line for e in inside for line in _error_lines(e, where)]
    rules = {"enum": lambda: "must be " + _allowed(schema) + _suggestion(value, limit),
             "type": lambda: "must be " + _allowed({"type": limit}),
             "oneOf": lambda: "must be " + " or ".join(_allowed(s) for s in limit)
             + _suggestion(value, [v for s in limit for v in s.get("enum", [])]),
             "minimum": lambda: f"must be >= {_plain(limit)}",
             "exclusiveMinimum": lambda: f"must be > {_plain(limit)}",
             "maximum": lambda: f"must be <= {_plain(limit)}",
             "exclusiveMaximum": lambda: f"must be < {_plain(limit)}",
             "pattern": lambda: f"must match the regular expression {limit}",
             "minItems": lambda: f"must have at least {limit} item(s)",
             "maxItems": lambda: f"must have at most {limit} item(s)"}
    rules["anyOf"] = rules["oneOf"]
    allowed = rules[kind]() if kind in rules else error.message.splitlines()[0][:200]
    if kind == "type" and "boolean" in limit and str(value).lower() in ("true", "false"):
        # Snakemake's --config reads only True and False as booleans, true is text.
        allowed += f" (on the command line: --config {key}={str(value).capitalize()})"
    return [f"config {key or 'file'} = {_plain(value)}: {allowed}"]


def config_problems(instance: Any, schema: Mapping[str, Any], where: str = "") -> list[str]:
    """Every way ``instance`` (changed: defaults filled in) breaks ``schema``, one line each."""
    errors = sorted(_FILLING_VALIDATOR(schema).iter_errors(instance),
                    key=lambda e: [str(p) for p in e.absolute_path])
    return [line for error in errors for line in _error_lines(error, where)]


def _raise_problems(problems: list[str]) -> None:
    if problems:
        more = len(problems) - MAX_REPORTED
        raise ConfigError("\n".join(problems[:MAX_REPORTED] + ([f"and {more} more"] if more > 0 else [])))


def _validated(instance: Any, schema: Mapping[str, Any], where: str) -> Any:
    instance = copy.deepcopy(instance)
    _raise_problems(config_problems(instance, schema, where))
    return instance


def validate_config(config: dict[str, Any]) -> None:
    """Validate the workflow's config against the schema and fill the defaults in, in place
    (what the Snakefile does at start-up, like Snakemake's ``validate`` on the same schema file).

    Raises
    ------
    ConfigError
        One line per problem (at most :data:`MAX_REPORTED`): the key path, the value and what
        is allowed, with the closest known key for an unknown one.
    """
    config.update(complete_config(config))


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
        raise ConfigError(f"config {name}: unknown section{_suggestion(name, properties)}; "
                          f"allowed: {', '.join(properties)}")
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
