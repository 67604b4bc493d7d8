"""The config schema is the one place of defaults: every key has one, and the Snakefile's
validation and the library's completed sections agree."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from torquelimits.core.config import (SCHEMA_PATH, ConfigError, complete_config, config_schema, config_section,
                                      corpus_config)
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
        filled = dict(given)
        validate(filled, str(SCHEMA_PATH))  # fills the defaults in place, as the Snakefile does
        assert complete_config(given) == filled
    # The Snakefile validates against the package's schema file.
    assert 'validate(config, "src/torquelimits/core/config.schema.yaml")' in (ROOT / "Snakefile").read_text()


def test_defaults_fill_nested_sections_without_changing_the_schema():
    before = config_schema()
    full = complete_config({"limits": {"grid": {"angle_bins": 5}}})
    assert full["limits"]["grid"]["angle_bins"] == 5 and full["limits"]["grid"]["velocity_bins"] == 24
    assert full["limits"]["training"]["hidden_lower"] == [10, 5]
    assert full["dynamics"] == {"cutoff_hz": 6.0, "filter_order": 2, "gravity": 9.81, "ballistic_flight": True,
                                "flight_min_s": 0.04,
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
