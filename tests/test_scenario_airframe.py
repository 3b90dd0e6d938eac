"""The scenario's airframe error keys (navigation.wind_error_*, airspeed_scale_sigma, heading_bias_sigma_deg)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from mavplan.common.errors import ScenarioError
from mavplan.scenario.load import parse_scenario
from mavplan.scenario.types import Navigation

REPO = Path(__file__).resolve().parents[1]
KEYS = ("wind_error_sigma_mps", "wind_error_noise_mps_per_sqrt_s", "airspeed_scale_sigma", "heading_bias_sigma_deg")


def _two_towns(**nav) -> str:
    data = yaml.safe_load((REPO / "missions" / "two_towns.yaml").read_text())
    data["navigation"].update(nav)
    return yaml.safe_dump(data)


def test_the_keys_default_to_zero_and_the_model_stays_the_three_state_one():
    nav = parse_scenario(_two_towns(), "two_towns.yaml").navigation
    assert all(getattr(nav, key) == 0.0 for key in KEYS)
    assert not nav.has_airframe_errors
    assert not Navigation().has_airframe_errors


@pytest.mark.parametrize("key", KEYS)
def test_each_key_loads_and_switches_the_airframe_model_on(key):
    nav = parse_scenario(_two_towns(**{key: 0.01}), "two_towns.yaml").navigation
    assert getattr(nav, key) == 0.01 and nav.has_airframe_errors


@pytest.mark.parametrize("key, value, fragment", [
    ("wind_error_sigma_mps", -0.1, "navigation.wind_error_sigma_mps must be >= 0"),
    ("wind_error_sigma_mps", 1e6, "navigation.wind_error_sigma_mps must be <= 50"),
    ("wind_error_noise_mps_per_sqrt_s", -1.0, "must be >= 0"),
    ("wind_error_noise_mps_per_sqrt_s", 11.0, "must be <= 10"),
    ("airspeed_scale_sigma", 0.51, "navigation.airspeed_scale_sigma must be <= 0.5"),
    ("heading_bias_sigma_deg", 46.0, "navigation.heading_bias_sigma_deg must be <= 45"),
    ("heading_bias_sigma_deg", math.nan, "finite"),
    ("airspeed_scale_sigma", "five", "navigation.airspeed_scale_sigma"),
])
def test_out_of_range_values_are_refused_by_key(key, value, fragment):
    with pytest.raises(ScenarioError, match=fragment.replace(".", r"\.")):
        parse_scenario(_two_towns(**{key: value}), "two_towns.yaml")


def test_the_fix_gate_caps_the_bound_at_a_third_of_it():
    from mavplan.model.params import ModelParams
    from mavplan.scenario.load import load_scenario

    assert parse_scenario(_two_towns(), "t.yaml").navigation.fix_gate_m is None
    gated = parse_scenario(_two_towns(max_position_sigma_m=60, fix_gate_m=90), "t.yaml")
    assert gated.navigation.position_bound_m == 30.0 and gated.navigation.gate_binds
    assert ModelParams.from_scenario(gated).sigma_bound_m == 30.0
    loose = parse_scenario(_two_towns(max_position_sigma_m=60, fix_gate_m=600), "t.yaml")
    assert loose.navigation.position_bound_m == 60.0 and not loose.navigation.gate_binds
    assert ModelParams.from_scenario(loose).sigma_bound_m == ModelParams.from_scenario(
        load_scenario(REPO / "missions" / "two_towns.yaml")).sigma_bound_m == 60.0


@pytest.mark.parametrize("value, fragment", [(0, "navigation.fix_gate_m must be > 0"),
                                             (-5, "navigation.fix_gate_m must be > 0"),
                                             ("wide", "navigation.fix_gate_m")])
def test_a_bad_fix_gate_is_one_clear_error(value, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        parse_scenario(_two_towns(fix_gate_m=value), "t.yaml")


def test_plan_names_the_fix_gate_when_it_makes_the_scenario_infeasible(tmp_path, capsys):
    """two_towns is feasible at its 60 m bound (59.9 m); a gate of 90 m allows 30 m, which no path meets."""
    from mavplan.cli import main

    path = tmp_path / "gated.yaml"
    path.write_text(_two_towns(fix_gate_m=90))
    code = main(["plan", str(path), "-o", str(tmp_path / "gated.waypoints"), "-q"])
    err = capsys.readouterr().err
    assert code == 4, err
    assert "bound 30.00 m (navigation.fix_gate_m 90 m / 3" in err, err
    assert not (tmp_path / "gated.waypoints").exists()
