from __future__ import annotations

import math

import numpy as np
import pytest

from flexjoint import ConfigError, ParameterError, paper_preset, simulate_batch
from flexjoint.tuning import DEFAULT_PENALTY_PER_SAMPLE, Objective, default_space, episode_seeds, tuner_seed


def test_seed_rule_is_documented_seedsequence():
    seeds = episode_seeds(7, 3, repeats=2)
    expected = np.random.SeedSequence(7, spawn_key=(0, 3)).generate_state(2, dtype=np.uint64) >> np.uint64(1)
    assert seeds == [int(v) for v in expected]
    assert all(0 <= s < 2**63 for s in seeds)
    assert episode_seeds(7, 3) != episode_seeds(7, 4) != episode_seeds(8, 3)
    assert episode_seeds(7, 5, 2, noise="common") == episode_seeds(7, 0, 2)
    assert tuner_seed(7) == int(np.random.SeedSequence(7, spawn_key=(1,)).generate_state(1, np.uint32)[0])
    with pytest.raises(ParameterError):
        episode_seeds(-1, 0)
    with pytest.raises(ConfigError):
        episode_seeds(0, 0, noise="sometimes")


def test_objective_matches_simulator_and_penalty():
    space = default_space("pd-pd")
    obj = Objective(space)
    assert obj.penalty == DEFAULT_PENALTY_PER_SAMPLE * 200 == 1e4
    paper = {k: v for k, v in paper_preset("pd-pd").flat().items() if k in space.names}
    out = obj.evaluate(paper, [0])
    ref = simulate_batch(paper_preset("pd-pd"), parallel=False).cost[0]
    assert out.cost == ref and out.objective == ref and not out.diverged
    # A box corner that diverges: finite penalty, raw cost inf.
    bad = {"kp1": 150.0, "kd1": 0.0, "kp2": 0.0, "kd2": 30.0}
    res = obj.evaluate(bad, [0])
    assert res.diverged and math.isinf(res.cost) and res.objective == obj.penalty


def test_repeats_average_and_uniform_noise_depends_on_seed():
    space = default_space("pd-pd")
    obj = Objective(space, disturbance="uniform")
    p = {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636}
    a = obj.evaluate(p, [1, 2, 3])
    assert len(a.costs) == 3 and a.cost == pytest.approx(np.mean(a.costs))
    assert a.costs[0] != a.costs[1]
    assert obj.evaluate(p, [1]).cost == a.costs[0]
    many = obj.evaluate_many([p, p], [[1], [2]])
    assert [m.cost for m in many] == [a.costs[0], a.costs[1]]


# ---- robust objective: scenarios, plant ensembles, common random numbers, CVaR ----------------

def _free(space, spec):
    return {k: v for k, v in spec.flat().items() if k in space.names}


def test_robust_objective_scores_the_drawn_plants_with_common_random_numbers():
    """Every candidate is scored on the same R plants: those NumPy draws from the R seeds."""
    from flexjoint import PlantParams
    from flexjoint.scenarios import Scenario

    space = default_space("pd-pd")
    sc = Scenario.preset("randomized")
    obj = Objective(space, scenario=sc, disturbance="uniform")
    seeds = episode_seeds(4, 0, repeats=5, noise="common")
    assert seeds == episode_seeds(4, 9, repeats=5, noise="common")  # the same for every candidate
    a = _free(space, paper_preset("pd-pd"))
    b = {**a, "kp2": 90.0, "kd2": 6.0}
    out_a, out_b = obj.evaluate_many([a, b], [seeds, seeds])
    plants = sc.randomize.draw(PlantParams().to_array(), seeds)
    assert len({tuple(p) for p in plants}) == 5  # five different plants
    for params, out in ((a, out_a), (b, out_b)):
        spec = space.spec(params)
        # the same episodes with each drawn plant given explicitly and the nominal model
        direct = simulate_batch(spec, plant=plants, seeds=seeds, disturbance="uniform",
                                scenario=Scenario(model_plant=PlantParams()), parallel=False).cost
        assert out.costs == tuple(direct)
        assert out.objective == pytest.approx(np.minimum(direct, obj.penalty).mean(), rel=1e-15)
    assert out_a.costs != out_b.costs


def test_cvar_statistic_is_numpys_tail_mean():
    from flexjoint.scenarios import Scenario

    space = default_space("pd-pd")
    seeds = list(range(20))
    params = _free(space, paper_preset("pd-pd"))
    obj = Objective(space, scenario=Scenario.preset("randomized"), statistic="cvar", cvar_level=0.9)
    out = obj.evaluate(params, seeds)
    told = np.sort(np.minimum(np.array(out.costs), obj.penalty))[::-1]
    assert out.objective == pytest.approx(told[:2].mean(), rel=1e-12)  # the worst 10 % of 20
    mean = Objective(space, scenario=Scenario.preset("randomized")).evaluate(params, seeds)
    assert mean.costs == out.costs and mean.objective <= out.objective
    for bad in (1.0, -0.2):
        with pytest.raises(ParameterError, match="--cvar-level"):
            Objective(space, statistic="cvar", cvar_level=bad)
    with pytest.raises(ConfigError, match="statistic"):
        Objective(space, statistic="median")


def test_robust_settings_are_stored_only_when_used():
    from flexjoint.scenarios import Scenario

    space = default_space("pd-pd")
    plain = Objective(space).to_dict()
    assert "scenario" not in plain and "statistic" not in plain
    robust = Objective(space, scenario="medium", statistic="cvar").to_dict()
    assert robust["scenario"] == Scenario.preset("medium").to_dict()
    assert robust["statistic"] == "cvar" and robust["cvar_level"] == 0.95
    # a tier's disturbance applies unless one is given
    assert Objective(space, scenario="medium").disturbance.kind == "uniform"
    assert Objective(space, scenario="medium", disturbance="none").disturbance.kind == "none"
    with pytest.raises(ParameterError, match="--delay"):
        Objective(space, scenario=Scenario(delay=200))
def _no_torque_cost() -> float:
    """J of the unit step from rest with u ≡ 0: a plain forward-Euler loop of the plant equations."""
    g, m, l, il, im, k, mu = 9.8, 1.2756, 0.4, 1.0, 0.3, 100.0, 0.1
    x1 = x2 = x3 = x4 = 0.0
    cost = 0.0
    for _ in range(200):
        cost += abs(1.0 - x1)
        for _ in range(10):
            d2 = -(m * g * l / il) * math.cos(x1) - (k / il) * (x1 - x3)
            d4 = (k / im) * (x1 - x3) - (mu / im) * x4
            x1, x2, x3, x4 = x1 + 0.005 * x2, x2 + 0.005 * d2, x3 + 0.005 * x4, x4 + 0.005 * d4
    return cost


def test_doc_costs_of_doing_nothing():
    # docs/tuning.md and the objective's docstring put the penalty in scale with these two.
    from pathlib import Path

    from flexjoint import ControllerSpec, simulate

    no_torque = simulate(ControllerSpec("single-pd", kp=0.0, kd=0.0)).cost
    assert abs(no_torque - _no_torque_cost()) < 1e-9
    zero_gains = simulate(paper_preset("pd-pd").with_flat(kp1=0.0, kd1=0.0, kp2=0.0, kd2=0.0)).cost
    doc = (Path(__file__).resolve().parents[1] / "docs" / "tuning.md").read_text(encoding="utf-8")
    assert f"costs {no_torque:.1f} rad; pd-pd with all four gains zero costs {zero_gains:.0f} rad" in doc
    import flexjoint.tuning.objective as objective

    assert f"J = {no_torque:.1f} rad" in " ".join((objective.__doc__ or "").split())
    assert f"still acts, {zero_gains:.0f} rad" in " ".join((objective.__doc__ or "").split())


def test_doc_tuner_overhead_ratios():
    # docs/tuning.md quotes TPE's and CMA-ES's overhead as fractions of the paper tuner's,
    # from the recorded benchmark (benchmarks/results/tuning.json).
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    recorded = json.loads((root / "benchmarks" / "results" / "tuning.json").read_text())
    rows = {r["tuner"]: r for r in recorded["per_tuner"] if r["disturbance"] == "none"}
    paper = rows["paper"]["tuner_time_s"]
    doc = " ".join((root / "docs" / "tuning.md").read_text(encoding="utf-8").split())
    assert (f"at about 1/{paper / rows['tpe']['tuner_time_s']:.0f} and 1/{paper / rows['cmaes']['tuner_time_s']:.0f} "
            "of the paper tuner's overhead") in doc


def test_doc_episode_cost_spread_under_the_uniform_disturbance():
    # docs/tuning.md sizes the noise every tuner faces under the paper's disturbance
    from pathlib import Path

    doc = " ".join((Path(__file__).resolve().parents[1] / "docs" / "tuning.md").read_text(encoding="utf-8").split())
    cv = {}
    for name in ("pd-pd", "fuzzy-fuzzy"):
        c = simulate_batch(paper_preset(name), seeds=np.arange(100), disturbance="uniform").cost
        cv[name] = 100 * c.std(ddof=1) / c.mean()
    assert f"{cv['pd-pd']:.1f} % of the mean for pd-pd and {cv['fuzzy-fuzzy']:.1f} % for fuzzy-fuzzy" in doc
