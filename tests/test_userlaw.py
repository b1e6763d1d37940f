"""User-written control laws: the compiled and the Python path against the built-in laws."""

from __future__ import annotations

import math
import warnings

import numba
import numpy as np
import pytest

from flexjoint import Scenario, SimConfig, UserLaw, paper_preset, simulate, simulate_batch
from flexjoint.errors import ConfigError
from flexjoint.userlaw import PythonLawWarning

CFG = SimConfig(duration=3.0)


def single_pd(x, r, params):
    return params[0] * (r[0] - x[0]) + params[1] * (r[1] - x[1])


def cascade_pd(x, r, params):
    # The paper's cascaded PD written by a user (paper plant constants typed in).
    kp1, kd1, kp2, kd2 = params[0], params[1], params[2], params[3]
    mgl = 1.2756 * 9.8 * 0.4
    u1 = kp1 * (r[0] - x[0]) + kd1 * (r[1] - x[1])
    gravity = mgl * math.cos(x[0])
    x3d = u1 * 1.0 / 100.0 + x[0] + gravity / 100.0
    return kp2 * (x3d - x[2]) + kd2 * (-x[3]) + u1 * 1.0 + gravity


# A numba dispatcher is accepted as well as a plain function (flexjoint inlines its py_func).
COMPILED = UserLaw(numba.njit(cascade_pd), param_names=("kp1", "kd1", "kp2", "kd2"), name="test:cascade")
with warnings.catch_warnings():
    warnings.simplefilter("ignore", PythonLawWarning)
    SINGLE = UserLaw(single_pd, param_names=("kp", "kd"), name="test:single", defaults={"kd": 29.99},
                     compiled=False)


def test_compiled_user_law_equals_the_builtin_law_bit_for_bit():
    spec = paper_preset("pd-pd")
    mine = COMPILED.spec(spec.kp1, spec.kd1, spec.kp2, spec.kd2)
    seeds = np.arange(6)
    a = simulate_batch([mine] * 6, seeds=seeds, disturbance="uniform", config=CFG)
    b = simulate_batch(spec, seeds=seeds, disturbance="uniform", config=CFG)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.peak_torque, b.peak_torque)
    ta, tb = simulate(mine, config=CFG), simulate(spec, config=CFG)
    np.testing.assert_array_equal(ta.states, tb.states)
    assert ta.controller == mine and ta.controller.params == mine.params


def test_python_law_defaults_and_scenarios():
    spec = SINGLE.spec(kp=117.0)  # kd from the defaults
    assert spec.params == (117.0, 29.99)
    sc = Scenario(torque_limit=50.0, sensor_noise=(1e-3, 1e-2, 1e-3, 1e-2))
    a = simulate_batch(spec, seeds=[1, 2], scenario=sc, config=CFG)
    b = simulate_batch(paper_preset("single-pd"), seeds=[1, 2], scenario=sc, config=CFG)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.diverged, b.diverged)


def test_python_path_agrees_and_says_it_is_slow():
    with pytest.warns(PythonLawWarning, match="Python path"):
        law = UserLaw(lambda x, r, p: float(p[0] * (r[0] - x[0]) + p[1] * (r[1] - x[1])),
                      param_names=("kp", "kd"), name="test:python", compiled=False)
    a = simulate_batch([law.spec(40.0, 8.0)] * 3, seeds=np.arange(3), disturbance="uniform", config=CFG)
    b = simulate_batch(paper_preset("single-pd").with_flat(kp=40.0, kd=8.0), seeds=np.arange(3),
                       disturbance="uniform", config=CFG)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.diverged, b.diverged)


def test_python_law_that_raises_ends_the_episode_as_diverged():
    def broken(x, r, p):
        raise RuntimeError("boom")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PythonLawWarning)
        law = UserLaw(broken, param_names=(), name="test:broken", compiled=False)
    res = simulate_batch(law.spec(), seeds=[0], config=CFG)
    assert res.diverged[0] and res.cost[0] == math.inf


def test_user_law_errors():
    with pytest.raises(ConfigError, match="callable"):
        UserLaw(3.0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="distinct"):
        UserLaw(single_pd, param_names=("kp", "kp"))
    with pytest.raises(ConfigError, match="needs kp"):
        UserLaw(single_pd, param_names=("kp", "kd"), name="test:x").spec()
    with pytest.raises(ConfigError, match="takes 2 parameters"):
        SINGLE.spec(1.0)
    with pytest.raises(ConfigError, match="unknown parameters"):
        SINGLE.spec(kp=1.0, gain=2.0)


def test_redefining_a_law_under_the_same_name_replaces_it():
    from flexjoint.families import controller_family, controller_names

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PythonLawWarning)
        first = UserLaw(single_pd, param_names=("kp", "kd"), name="test:again", compiled=False)
        law = UserLaw(single_pd, param_names=("kp", "kd"), name="test:again", compiled=False)
    assert controller_family("test:again") is law.family is not first.family
    assert controller_names().count("test:again") == 1
    assert simulate_batch(law.spec(117.0, 29.99), seeds=[0], config=CFG).cost.shape == (1,)


def test_a_user_law_is_tuned_like_a_builtin_one():
    """A study over a user law's parameters: the same episodes as the built-in pd-pd over the same box."""
    from flexjoint.tuning import SearchSpace, Study, default_space

    box = {"kp1": (40.0, 110.0), "kd1": (8.0, 14.0), "kp2": (120.0, 150.0), "kd2": (8.0, 11.0)}  # mostly stable
    mine = SearchSpace("test:cascade", box)
    builtin = default_space("pd-pd").with_bounds(box)
    results = []
    for space in (mine, builtin):
        with Study(None, space, tuner="random", budget=6, seed=3, config=CFG) as study:
            results.append(study.run(progress=False))
    a, b = results
    assert a.params == b.params and np.isfinite(b.cost).any()
    np.testing.assert_array_equal(a.cost, b.cost)
    assert a.best_params == b.best_params and a.stable is None and b.stable is not None
    with pytest.raises(ConfigError, match="no linearization"):
        Study(None, mine, tuner="safe-bo", budget=6, seed=3, config=CFG).run(progress=False)
