"""The config schema is the one place of defaults: every key has one, and the Snakefile's
validation and the library's completed sections agree."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from torquelimits.core.config import (SCHEMA_PATH, ConfigError, complete_config, config_schema, config_section,
                                      corpus_config, validate_config)
from torquelimits.dynamics.qp import QP_SOLVER_KEYS, QPSolverSettings
from torquelimits.dynamics.shard import DynamicsSettings
from torquelimits.limits.fit import resolve_limits_config

ROOT = Path(__file__).resolve().parents[1]


def _keys_without_default(schema: dict, where: str = "") -> list[str]:
    missing = []
    for name, sub in schema.get("properties", {}).items():
        key = f"{where}.{name}" if where else name
        if "default" not in sub and name not in schema.get("required", ()):
            missing.append(key)
        missing += _keys_without_default(sub, key)
    if "items" in schema:
        missing += _keys_without_default(schema["items"], f"{where}[]")
    return missing


def test_every_key_has_a_default():
    schema = config_schema()
    assert _keys_without_default(schema) == []
    # The only required keys are those of a corpus entry, which has no meaningful default.
    assert "required" not in schema
    assert schema["properties"]["corpora"]["items"]["required"] == ["name", "path"]


def test_snakemake_validation_and_complete_config_agree():
    from snakemake.utils import validate

    for given in ({}, yaml.safe_load((ROOT / "config.yaml").read_text())):
        filled, ours = dict(given), dict(given)
        validate(filled, str(SCHEMA_PATH))  # Snakemake's: fills the defaults in place
        validate_config(ours)  # the Snakefile's, the same in place
        assert complete_config(given) == filled == ours
    # The Snakefile validates with it, against the package's schema file.
    assert "\n    validate_config(config)\n" in (ROOT / "Snakefile").read_text()


def _misplaced_keywords(node, where: str = "") -> list[str]:
    """Keys of a (sub)schema that are no JSON-schema keyword (an unquoted ', ' in a YAML flow
    mapping turns the rest of a description into a key of its own)."""
    from jsonschema import Draft202012Validator

    keywords = set(Draft202012Validator.VALIDATORS) | {"$schema", "description", "default", "title"}
    found = [f"{where}: {key!r}" for key in node if key not in keywords]
    for name, sub in node.get("properties", {}).items():
        found += _misplaced_keywords(sub, f"{where}.{name}")
    for key in ("items", "additionalProperties"):
        if isinstance(node.get(key), dict):
            found += _misplaced_keywords(node[key], f"{where}[{key}]")
    for sub in node.get("oneOf", []):
        found += _misplaced_keywords(sub, f"{where}(oneOf)")
    return found


def test_the_schema_has_no_stray_keys():
    assert _misplaced_keywords(config_schema()) == []


def test_defaults_fill_nested_sections_without_changing_the_schema():
    before = config_schema()
    full = complete_config({"limits": {"grid": {"angle_bins": 5}}})
    assert full["limits"]["grid"]["angle_bins"] == 5 and full["limits"]["grid"]["velocity_bins"] == 24
    assert full["limits"]["training"]["hidden_lower"] == [10, 5]
    assert full["dynamics"] == {"cutoff_hz": 6.0, "filter_order": 2, "gravity": 9.81, "ballistic_flight": True,
                                "flight_min_s": 0.04, "flight_cutoff_hz": 4.0,
                                "flight_gravity_rtol": 0.3}
    assert complete_config({})["limits"]["grid"]["angle_bins"] == 29
    assert config_schema() == before


def test_errors_name_the_key():
    with pytest.raises(ConfigError, match="unknown key qp.epsilon"):
        complete_config({"qp": {"epsilon": 1.0}})
    with pytest.raises(ConfigError, match="dynamics.gravity"):
        config_section("dynamics", {"gravity": -1.0})
    with pytest.raises(ConfigError, match="unknown section"):
        config_section("dynamic")
    with pytest.raises(ConfigError, match="corpora"):
        corpus_config({"format": "c3d"})


def _message(config) -> str:
    with pytest.raises(ConfigError) as error:
        validate_config(config)
    return str(error.value)


@pytest.mark.parametrize("config,expected", [
    ({"corpora": [{"name": "cmu", "path": "p", "lenght_unit": 0.056444}]},
     "config: unknown key corpora[0].lenght_unit = 0.056444 (did you mean length_unit?); allowed in corpora[0]: "
     "name, path, format, length_unit, up_axis, frame_rate, drop_first_frame, body_model, skeleton, joint_map, "
     "subjects, subject_pattern, shards"),
    ({"qp": {"epsilon": 1e-3}}, "config: unknown key qp.epsilon = 0.001 (did you mean eps?); allowed in qp: solver, eps,"),
    ({"strickt": True}, "config: unknown key strickt = true (did you mean strict?); allowed in the top level: results,"),
    ({"corpora": [{"name": "c", "path": "p", "format": "bhv"}]},
     "config corpora[0].format = 'bhv': must be one of bvh, amass, asf (did you mean bvh?)"),
    ({"corpora": [{"name": "c", "path": "p", "joint_map": "cmu_cgsped"}]},
     "config corpora[0].joint_map = 'cmu_cgsped': must be one of auto, none, cmu_cgspeed,"),
    ({"corpora": [{"name": "c", "path": "p", "joint_map": {"bse": "mixamo"}}]},
     "config: unknown key corpora[0].joint_map.bse = 'mixamo' (did you mean base?); allowed in corpora[0].joint_map: "
     "base, joints"),
    ({"corpora": [{"path": "p"}]}, "config: required key corpora[0].name is missing"),
    ({"corpora": [{"name": "my corpus", "path": "p"}]},
     "config corpora[0].name = 'my corpus': must match the regular expression ^[A-Za-z0-9_-]+$"),
    ({"dynamics": {"gravity": -9.81}}, "config dynamics.gravity = -9.81: must be > 0"),
    ({"dynamics": {"cutoff_hz": "6 Hz"}}, "config dynamics.cutoff_hz = '6 Hz': must be a number or null"),
    ({"limits": {"qp_status_used": ["ok", "bad"]}},
     "config limits.qp_status_used[1] = 'bad': must be one of ok, no_contact, infeasible"),
    ({"rehash": "yes"}, "config rehash = 'yes': must be true or false"),
    ({"rehash": "true"}, "config rehash = 'true': must be true or false (on the command line: --config rehash=True)"),
])
def test_config_errors_are_one_line_with_key_value_and_what_is_allowed(config, expected):
    message = _message(config)
    assert message.startswith(expected) and "\n" not in message, message


def test_every_problem_is_reported_once_each_on_its_line():
    lines = _message({"strict": 1, "qp": {"epsilon": 1, "eps": -1}, "model": {"version": "one"}}).splitlines()
    assert [line.split(":")[0].split(" = ")[0] for line in lines] == [
        "config model.version", "config", "config qp.eps", "config strict"]
    many = _message({"qp": {f"key{k}": k for k in range(12)}}).splitlines()
    assert len(many) == 11 and many[-1] == "and 2 more"


def test_settings_are_built_from_their_sections():
    settings = DynamicsSettings.from_config({"qp": {"eps": 1e-3}, "results": "elsewhere"}, threads=3)
    assert settings.qp_solver.eps == 1e-3 and settings.qp_solver.threads == 3
    assert settings.qp_solver == QPSolverSettings.from_config({"qp": {"eps": 1e-3}}, threads=3)
    for name in ("dynamics", "contacts", "qp"):
        for key, value in config_section(name).items():
            if key != "eps":  # every key has its field, the QP solver's in qp_solver
                holder = settings.qp_solver if name == "qp" and key in QP_SOLVER_KEYS else settings
                assert getattr(holder, key) == value, key
    limits = resolve_limits_config({"training": {"max_epochs": 7}})
    assert limits["training"]["max_epochs"] == 7 and limits["grid"] == config_section("limits")["grid"]
    assert set(limits["joints"]) >= {"knee", "hip"}  # joints: null is the built-in set
