from __future__ import annotations

import numpy as np
import pytest

from flexjoint import ConfigError, ParameterError, paper_preset
from flexjoint.controllers import GAIN_FIELDS
from flexjoint.tuning import (
    DEFAULT_BOUNDS,
    SearchSpace,
    controller_parameters,
    default_space,
    flr_space,
)


def test_default_spaces_follow_spec_section5():
    assert default_space("pd-pd").bounds == {
        "kp1": (0.0, 150.0), "kd1": (0.0, 30.0), "kp2": (0.0, 150.0), "kd2": (0.0, 30.0)}
    assert default_space("single-pd").bounds == {"kp": (0.0, 150.0), "kd": (0.0, 30.0)}
    assert default_space("fuzzy-fuzzy").dim == 12
    assert DEFAULT_BOUNDS["flr1_kp_l"] == (0.1, 20.0)
    assert DEFAULT_BOUNDS["flr2_kp_u"] == (-20.0, -0.1)
    assert DEFAULT_BOUNDS["flr1_kd_l"] == (0.1, 5.0)
    assert DEFAULT_BOUNDS["flr2_kd_u"] == (-5.0, -0.1)


def test_flr_spaces_fix_stage1_gains():
    gains = paper_preset("pd-pd")
    s8 = flr_space("fuzzy-fuzzy", gains)
    assert s8.dim == 8 and set(s8.fixed) == {"kp1", "kd1", "kp2", "kd2"}
    s4 = flr_space("fuzzy-pd", gains)
    assert s4.names == ("flr1_kp_l", "flr1_kp_u", "flr1_kd_l", "flr1_kd_u")
    s4b = flr_space("pd-fuzzy", gains)
    assert s4b.names == ("flr2_kp_l", "flr2_kp_u", "flr2_kd_l", "flr2_kd_u")
    p = s4b.from_vector(s4b.lower)
    spec = s4b.spec(p)
    assert spec.name == "pd-fuzzy" and spec.kp1 == 52.19 and spec.flr2 is not None
    with pytest.raises(ConfigError):
        flr_space("pd-pd", gains)


def test_free_parameters_are_in_gain_field_order():
    s = SearchSpace("pd-pd", {"kd2": (0, 1), "kp1": (0, 1), "kp2": (0, 1), "kd1": (0, 1)})
    assert s.names == ("kp1", "kd1", "kp2", "kd2")
    assert controller_parameters("single-pd") == ("kp", "kd")


@pytest.mark.parametrize(
    ("bounds", "fixed", "match"),
    [
        ({"kp1": (0, 1), "kd1": (0, 1), "kp2": (0, 1)}, {}, "needs bounds"),
        ({"kp1": (0, 1), "kd1": (0, 1), "kp2": (0, 1), "kd2": (0, 1), "kp": (0, 1)}, {}, "not used"),
        ({"kp1": (0, 1), "kd1": (0, 1), "kp2": (0, 1), "kd2": (1, 1)}, {}, "lower < upper"),
        ({"kp1": (0, 1), "kd1": (0, 1), "kp2": (0, 1), "kd2": (0, 1)}, {"kd2": 1.0}, "both free"),
        ({"kp1": (0, 1), "kd1": (0, 1), "kp2": (0, 1), "bogus": (0, 1)}, {}, "unknown"),
        ({}, {"kp1": 1, "kd1": 1, "kp2": 1, "kd2": 1}, "no free"),
        ({"kp1": (0, 1, 2), "kd1": (0, 1), "kp2": (0, 1), "kd2": (0, 1)}, {}, "pair"),
    ],
)
def test_invalid_spaces_are_config_errors(bounds, fixed, match):
    with pytest.raises(ConfigError, match=match):
        SearchSpace("pd-pd", bounds, fixed)


def test_non_finite_bound_is_rejected():
    with pytest.raises(ParameterError):
        SearchSpace("single-pd", {"kp": (0, float("inf")), "kd": (0, 1)})


def test_round_trip_and_gains_array():
    s = default_space("fuzzy-pd", fixed={"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636}).with_bounds(
        {"kp1": (10.0, 60.0)})
    again = SearchSpace.from_dict(s.to_dict())
    assert again == s and again.to_json() == s.to_json()
    p = s.from_vector(np.linspace(0.2, 0.3, s.dim))
    g = s.gains_array([p, p])
    assert g.shape == (2, len(GAIN_FIELDS))
    assert g[0, GAIN_FIELDS.index("kp1")] == p["kp1"]
    assert g[0, GAIN_FIELDS.index("kp2")] == 144.5
    assert g[0, GAIN_FIELDS.index("flr2_kp_l")] == 0.0  # unused slot
    assert s.contains(p) is False  # 0.2 is outside kp1's [10, 60]
    with pytest.raises(ConfigError, match="missing"):
        s.check_params({"kp1": 1.0})


def test_space_file(tmp_path):
    f = tmp_path / "space.toml"
    f.write_text('[bounds]\nkp1 = [10.0, 100.0]\n[fixed]\nkd2 = 5.0\n', encoding="utf-8")
    s = SearchSpace.from_toml(f, "pd-pd")
    assert s.bounds["kp1"] == (10.0, 100.0) and s.fixed == {"kd2": 5.0} and s.dim == 3
    f.write_text('[bound]\nkp1 = [1, 2]\n', encoding="utf-8")
    with pytest.raises(ConfigError, match="unknown key"):
        SearchSpace.from_toml(f, "pd-pd")
    with pytest.raises(ConfigError, match="not found"):
        SearchSpace.from_toml(tmp_path / "nope.toml", "pd-pd")


def test_a_parameter_in_both_bounds_and_fixed_is_refused(tmp_path):
    f = tmp_path / "space.toml"
    f.write_text("[bounds]\nkp1 = [10, 20]\nkd1 = [1, 2]\n[fixed]\nkp1 = 15\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"'kp1' is in both \[bounds\] and \[fixed\]"):
        SearchSpace.from_toml(f, "pd-pd")
    f.write_text("[bounds]\nkp1 = [10, 20]\n[fixed]\nkd1 = 1.5\n", encoding="utf-8")
    space = SearchSpace.from_toml(f, "pd-pd")  # each name in one table: fine
    assert space.bounds["kp1"] == (10.0, 20.0) and space.fixed == {"kd1": 1.5}
