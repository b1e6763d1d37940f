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
