"""The plant (docs/method.md §1): parameter validation, dynamics, equilibria."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import PlantParams, dynamics
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.plant import PLANT_FIELDS, plant_rhs

SETTINGS = settings(max_examples=100, deadline=None)
FIELDS = ("g", "m", "l", "I_l", "I_m", "k", "mu")
ZERO_OK = ("g", "mu")

finite = st.floats(-50.0, 50.0)
positive = st.floats(0.05, 200.0)
plants = st.builds(
    PlantParams, g=st.floats(0.0, 20.0), m=positive, l=positive, I_l=positive, I_m=positive,
    k=positive, mu=st.floats(0.0, 5.0),
)


def spec_rhs(x, u, d, p: PlantParams):
    x1, x2, x3, x4 = x
    return np.array([
        x2,
        -(p.m * p.g * p.l / p.I_l) * math.cos(x1) - (p.k / p.I_l) * (x1 - x3) + d[0],
        x4,
        (p.k / p.I_m) * (x1 - x3) - (p.mu / p.I_m) * x4 + u / p.I_m + d[1],
    ])


def test_defaults_are_the_papers():
    p = PlantParams()
    assert p.to_dict() == {"g": 9.8, "m": 1.2756, "l": 0.4, "I_l": 1.0, "I_m": 0.3,
                           "k": 100.0, "mu": 0.1}
    assert PLANT_FIELDS == FIELDS
    np.testing.assert_array_equal(p.to_array(), [9.8, 1.2756, 0.4, 1.0, 0.3, 100.0, 0.1])
    assert p.mgl == pytest.approx(1.2756 * 9.8 * 0.4)


@pytest.mark.parametrize("name", FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1.0, -1e-300, "1.0", None, True])
def test_invalid_parameter_rejected_with_its_name(name, bad):
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        PlantParams(**{name: bad})


@pytest.mark.parametrize("name", [f for f in FIELDS if f not in ZERO_OK])
def test_zero_rejected_for_inertias_stiffness_mass_length(name):
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        PlantParams(**{name: 0.0})


def test_zero_gravity_and_friction_allowed():
    p = PlantParams(g=0.0, mu=0.0)
    assert p.g == 0.0 and p.mu == 0.0 and p.mgl == 0.0


def test_numpy_scalars_and_ints_accepted_as_floats():
    p = PlantParams(k=np.float32(120.0), m=2)
    assert isinstance(p.k, float) and p.k == 120.0 and isinstance(p.m, float)


def test_mapping_and_replace_validate():
    assert PlantParams.from_mapping({"k": 50.0}).k == 50.0
    with pytest.raises(ConfigError, match="kk"):
        PlantParams.from_mapping({"kk": 50.0})
    with pytest.raises(ParameterError, match="I_m"):
        PlantParams().replace(I_m=-0.3)
    with pytest.raises(ConfigError):
        PlantParams().replace(Im=0.3)
    assert PlantParams().replace(mu=0.0).mu == 0.0


def test_frozen():
    with pytest.raises(AttributeError):
        PlantParams().k = 1.0  # type: ignore[misc]


@SETTINGS
@given(x=st.tuples(finite, finite, finite, finite), u=st.floats(-500, 500),
       d=st.tuples(finite, finite), p=plants)
def test_dynamics_equals_spec_formula(x, u, d, p):
    got = dynamics(x, u, d, p)
    want = spec_rhs(x, u, d, p)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13 * (1 + np.abs(want).max()))
    assert plant_rhs(*x, u, *d, p.to_array()) == tuple(got)


def test_dynamics_default_arguments():
    # No disturbance by default and the paper's plant: x2' = -m g l / I_l at rest.
    np.testing.assert_allclose(dynamics([0, 0, 0, 0], 0.0), [0, -1.2756 * 9.8 * 0.4, 0, 0])
    np.testing.assert_allclose(dynamics([0, 0, 0, 0], 0.3, (1.0, 2.0)), [0, -5.000352 + 1, 0, 3.0])


@SETTINGS
@given(x1=st.floats(-math.pi, math.pi), p=plants)
def test_gravity_equilibrium(x1, p):
    x3 = x1 + p.m * p.g * p.l * math.cos(x1) / p.k
    u = p.m * p.g * p.l * math.cos(x1)
    f = dynamics([x1, 0.0, x3, 0.0], u, (0.0, 0.0), p)
    scale = 1.0 + p.m * p.g * p.l / min(p.I_l, p.I_m)
    np.testing.assert_allclose(f, 0.0, atol=1e-12 * scale)
    # ... and it is not an equilibrium with a different torque
    f2 = dynamics([x1, 0.0, x3, 0.0], u + 1.0, (0.0, 0.0), p)
    assert f2[3] == pytest.approx(1.0 / p.I_m, rel=1e-9)


@SETTINGS
@given(x=st.tuples(finite, finite, finite, finite), p=plants)
def test_momentum_balance_without_gravity_friction_input(x, p):
    # With g = mu = u = d = 0 the spring forces are equal and opposite.
    q = p.replace(g=0.0, mu=0.0)
    f = dynamics(x, 0.0, (0.0, 0.0), q)
    assert abs(q.I_l * f[1] + q.I_m * f[3]) <= 1e-12 * (1 + q.k * abs(x[0] - x[2]))


def test_dynamics_shape_errors():
    with pytest.raises(ValueError):
        dynamics([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError):
        dynamics([0.0, 0.0, 0.0, 0.0], 0.0, (1.0,))
