"""Monte Carlo statistics and batches (flexjoint.robustness) against direct computations.

* CVaR against Rockafellar and Uryasev's minimization ``min_c c + E[(X - c)+] / (1 - α)``
  done by brute force over the sample (hypothesis), and by hand;
* the ensemble statistics against NumPy on the kernel's per-episode outputs;
* the failure threshold ``J₀`` against the plain-Python loop of ``tests/test_kernel.py``;
* common random numbers: every set of a Monte Carlo run sees the plants NumPy draws from
  the seeds, and one set alone gives the numbers it gives among others;
* the stability check against the scalar linearization of the analysis (``linearize`` +
  ``discretize``), plant by plant; the Wilson interval against SciPy's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import PlantParams, paper_preset, simulate_batch
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.plant import PLANT_FIELDS
from flexjoint.robustness import (
    FAIL_BAND,
    cvar,
    evaluation_seeds,
    failed_episodes,
    local_stability,
    monte_carlo,
    run_batch,
    summarize,
    uncontrolled_cost,
    wilson_interval,
)
from flexjoint.scenarios import Randomization, Scenario
from test_kernel import PLANT_DEFAULT, ref_step, reference_episode


def ru_cvar(x: np.ndarray, level: float) -> float:
    """Rockafellar–Uryasev: min over c of c + mean((x - c)+) / (1 - level), c over the sample."""
    return min(c + np.mean(np.maximum(x - c, 0.0)) / (1.0 - level) for c in x)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=40),
       st.sampled_from([0.0, 0.5, 0.8, 0.9, 0.95, 0.99]))
def test_cvar_is_the_rockafellar_uryasev_minimum(values, level):
    x = np.array(values)
    assert cvar(x, level) == pytest.approx(ru_cvar(x, level), rel=1e-9, abs=1e-9)


def test_cvar_by_hand_and_with_failures():
    x = np.arange(1.0, 101.0)  # 100 values: the worst 5 % are 96 … 100
    assert cvar(x, 0.95) == pytest.approx(98.0)
    assert cvar(x, 0.0) == pytest.approx(x.mean())
    assert cvar([3.0, 1.0, 2.0], 0.99) == 3.0  # tail mass below one value: the maximum
    assert cvar(np.r_[x[:99], np.inf], 0.95) == math.inf
    assert cvar(np.r_[np.full(99, 1.0), np.inf], 0.0) == math.inf
    for bad in (1.0, -0.1, math.nan):
        with pytest.raises(ParameterError):
            cvar(x, bad)
    with pytest.raises(ParameterError):
        cvar([1.0, math.nan])


def test_failure_threshold_is_the_uncontrolled_plain_python_loop():
    ref = reference_episode("single-pd", {"kp": 0.0, "kd": 0.0}, PLANT_DEFAULT, [0, 0, 0, 0], ref_step, None)
    assert uncontrolled_cost() == pytest.approx(ref.cost, rel=1e-12)


def test_failed_episodes_each_criterion():
    cost = np.array([5.0, math.inf, 900.0, 5.0, 5.0])
    div = np.array([False, True, False, False, False])
    err = np.array([0.0, 0.0, 0.0, 0.5, FAIL_BAND])
    np.testing.assert_array_equal(failed_episodes(cost, div, 800.0, err), [False, True, True, True, False])
    np.testing.assert_array_equal(failed_episodes(cost, div, 800.0), [False, True, True, False, False])


def test_summary_statistics_against_numpy():
    seeds = evaluation_seeds(3, 400)
    sc = Scenario.preset("hard")  # failures, saturation and noise: every statistic is exercised
    spec = paper_preset("pd-pd")
    mc = monte_carlo({"pd": spec}, sc, seeds=seeds)["pd"]
    res = simulate_batch(spec, seeds=seeds, scenario=sc)
    np.testing.assert_array_equal(mc.cost, res.cost)
    np.testing.assert_array_equal(mc.peak_torque, res.peak_torque)
    j0 = uncontrolled_cost()
    err = np.abs(1.0 - res.final_state[:, 0])
    fail = res.diverged | (res.cost >= j0) | (err > FAIL_BAND)
    assert 0 < fail.sum() < fail.size
    ok = ~fail
    st_ = mc.stats
    assert st_.episodes == 400
    assert st_.failure_rate == fail.mean()
    assert st_.divergence_rate == res.diverged.mean()
    assert st_.mean_cost == pytest.approx(res.cost[ok].mean(), rel=1e-12)
    tail = np.sort(np.where(fail, np.inf, res.cost))[::-1][:20]  # the worst 5 % of 400
    assert st_.cvar95_cost == (math.inf if np.isinf(tail).any() else pytest.approx(tail.mean()))
    assert st_.worst_cost == math.inf
    assert st_.peak_torque == pytest.approx(res.peak_torque[ok].mean(), rel=1e-12)
    assert st_.max_peak_torque == res.peak_torque[ok].max()
    assert st_.mean_effort == pytest.approx(res.effort[ok].mean(), rel=1e-12)
    assert st_.mean_energy == pytest.approx(res.energy[ok].mean(), rel=1e-12)
    # every episode finite: CVaR is the mean of the 20 largest costs
    st2 = summarize(res.cost[ok], np.zeros(ok.sum(), bool), threshold=j0)
    assert st2.cvar95_cost == pytest.approx(cvar(res.cost[ok], 0.95))
    assert st2.worst_cost == res.cost[ok].max()


def test_monte_carlo_is_common_random_numbers():
    seeds = evaluation_seeds(0, 48)
    sc = Scenario.preset("randomized")
    a, b = paper_preset("fuzzy-fuzzy"), paper_preset("pd-pd")
    both = monte_carlo({"a": a, "b": b, "a again": a}, sc, seeds=seeds)
    alone = monte_carlo({"b": b}, sc, seeds=seeds)
    np.testing.assert_array_equal(both["a"].cost, both["a again"].cost)
    np.testing.assert_array_equal(both["b"].cost, alone["b"].cost)
    # the plants behind the episodes are NumPy's draws from each seed (spawn key 2)
    nominal = PlantParams().to_array()
    for k in (0, 17):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seeds[k]), spawn_key=(2,))))
        plant = nominal.copy()
        for i, name in enumerate(PLANT_FIELDS):
            if name != "g":
                plant[i] = rng.uniform(nominal[i] * 0.8, nominal[i] * 1.2)
        one = simulate_batch(b, plant=plant, seeds=[int(seeds[k])], scenario=Scenario(model_plant=PlantParams()))
        assert one.cost[0] == both["b"].cost[k]


def test_monte_carlo_default_seeds_and_rows():
    mc = monte_carlo({"pd": paper_preset("pd-pd")}, episodes=8, seed=5)
    again = monte_carlo({"pd": paper_preset("pd-pd")}, episodes=8, seed=5)
    np.testing.assert_array_equal(mc["pd"].cost, again["pd"].cost)
    assert not np.array_equal(mc["pd"].seeds, monte_carlo({"pd": paper_preset("pd-pd")}, episodes=8,
                                                           seed=6)["pd"].seeds)
    assert np.all(mc["pd"].seeds >= 0)


def test_run_batch_is_simulate_batch_and_refuses_bad_input():
    spec = paper_preset("pd-pd")
    g = np.tile(spec.to_array(), (6, 1))
    seeds = np.arange(6)
    out = run_batch({"gains": g, "seeds": seeds}, {"controller": "pd-pd", "disturbance": "uniform"})
    ref = simulate_batch("pd-pd", g, seeds=seeds, disturbance="uniform")
    np.testing.assert_array_equal(out.cost, ref.cost)
    np.testing.assert_array_equal(out.energy, ref.energy)
    np.testing.assert_array_equal(out.final_state, ref.final_state)
    with pytest.raises(ConfigError, match="both per episode and shared"):
        run_batch({"seeds": seeds}, {"seeds": seeds, "controller": spec})
    with pytest.raises(ConfigError, match="scheduler"):
        run_batch({"seeds": seeds}, {"controller": spec}, scheduler="tcp://x:1")
    with pytest.raises(ConfigError, match="record"):
        run_batch({"seeds": seeds}, {"controller": spec, "record": True})


def test_local_stability_matches_the_scalar_linearization():
    from flexjoint.analysis import discretize, linearize

    plants = Randomization.percent(30).draw(PlantParams().to_array(), np.arange(6))
    sets = {"pd": paper_preset("pd-pd"), "ff": paper_preset("fuzzy-fuzzy"),
            "edge": paper_preset("pd-pd").with_flat(kp2=150.0, kd2=2.0)}
    est = local_stability(sets, plants)
    seen = set()
    for label, spec in sets.items():
        for m, row in enumerate(plants):
            p = PlantParams(**dict(zip(PLANT_FIELDS, row.tolist(), strict=True)))
            lin = linearize(spec, p)  # stable on both the simulator's (Euler) and the exact ZOH map
            rho = max(discretize(lin, "euler").spectral_radius, discretize(lin, "zoh").spectral_radius)
            assert est[label].stable[m] == (rho < 1.0), (label, m, rho)
            seen.add(bool(rho < 1.0))
    assert seen == {True, False}  # both verdicts occur
    assert est["pd"].plants == 6 and 0.0 <= est["pd"].probability <= 1.0


def test_local_stability_is_na_without_a_check(monkeypatch):
    import flexjoint.robustness as rb

    monkeypatch.setattr(rb, "_CHECKS", {})
    est = local_stability({"pd": paper_preset("pd-pd")}, PlantParams().to_array())
    assert est["pd"].stable is None and est["pd"].probability is None and est["pd"].interval is None


def test_wilson_interval_is_scipys():
    from scipy.stats import binomtest

    for k, n in ((0, 50), (7, 20), (64, 64), (333, 1000)):
        ci = binomtest(k, n).proportion_ci(method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
