"""Tuning the arm: search spaces, the safe tuner's arm hook, the objective and the in-memory study.

Independent references: the packed layout of ``ArmGains.to_array``, the arm's batch
spectral radius per configuration (``arm_spectral_radius_batch``), and ``simulate``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexjoint import SimConfig, simulate
from flexjoint.arm import ArmGains, ArmParams
from flexjoint.arm.analysis import arm_spectral_radius_batch
from flexjoint.arm.tuning import (
    ARM_SAFE_BO_HORIZON,
    SWEEP_ANGLES,
    ArmObjective,
    ArmSearchSpace,
    arm_default_space,
    arm_flr_space,
    arm_parameters,
    run_arm_study,
    sweep_configurations,
)
from flexjoint.errors import ConfigError
from flexjoint.tuning import default_space
from flexjoint.tuning.safe import SafeBOTuner
from flexjoint.tuning.tuners import make_tuner

TWO = ArmParams.preset("two-link")
SHORT = SimConfig(duration=2.0)


def test_default_spaces_have_the_documented_dimensions():
    pd = arm_default_space("pd-pd", 2)
    assert pd.dim == 8 and pd.names == arm_parameters("pd-pd", 2)
    assert pd.bounds["kp2_j2"] == (0.0, 150.0) and pd.bounds["kd1_j1"] == (0.0, 30.0)
    flr = arm_flr_space("fuzzy-fuzzy", ArmGains.preset("pd-pd"))
    assert flr.dim == 16 and flr.fixed["kp1_j2"] == 50.0 and flr.bounds["flr1_kp_l_j1"] == (0.1, 20.0)
    assert arm_flr_space("pd-fuzzy", ArmGains.preset("pd-pd")).dim == 8
    assert arm_default_space("fuzzy-fuzzy", 3).dim == 36


def test_gains_array_is_the_packed_layout():
    space = arm_flr_space("fuzzy-fuzzy", ArmGains.preset("pd-pd"))
    rng = np.random.default_rng(0)
    x = space.lower + rng.random(space.dim) * (space.upper - space.lower)
    params = space.from_vector(x)
    np.testing.assert_array_equal(space.gains_array([params])[0], space.spec(params).to_array())
    assert space.spec(params).flr2[1].kd == (params["flr2_kd_l_j2"], params["flr2_kd_u_j2"])


def test_space_validation_and_round_trips(tmp_path):
    with pytest.raises(ConfigError, match="not used"):
        ArmSearchSpace("pd-pd", {"flr1_kp_l_j1": (0.1, 1.0)}, n=2)
    with pytest.raises(ConfigError, match="unknown parameter"):
        ArmSearchSpace("pd-pd", {"kp1": (0.0, 1.0)}, n=2)
    with pytest.raises(ConfigError, match="needs bounds or fixed"):
        ArmSearchSpace("pd-pd", {"kp1_j1": (0.0, 1.0)}, n=2)
    with pytest.raises(ConfigError, match="lower < upper"):
        arm_default_space("pd-pd", 2, bounds={"kp1_j1": (5.0, 5.0)})
    with pytest.raises(ConfigError, match="single-pd"):
        arm_default_space("single-pd", 2)
    space = arm_default_space("pd-pd", 2).fix({"kd2_j1": 8.0})
    assert space.dim == 7 and ArmSearchSpace.from_dict(space.to_dict()) == space
    f = tmp_path / "space.toml"
    f.write_text("[bounds]\nkp1_j1 = [10.0, 20.0]\n[fixed]\nkd2_j2 = 8.0\n")
    loaded = ArmSearchSpace.from_toml(f, "pd-pd")
    assert loaded.bounds["kp1_j1"] == (10.0, 20.0) and loaded.fixed == {"kd2_j2": 8.0}


def test_stability_check_is_the_batch_check_at_every_configuration():
    space = arm_default_space("pd-pd", 2)
    rng = np.random.default_rng(1)
    x = space.lower + rng.random((300, space.dim)) * (space.upper - space.lower)
    x[:3] = [[50, 10, 100, 8, 50, 10, 100, 8], [95, 14, 150, 9.8, 80, 11, 142, 9.3], [50, 10, 100, 30, 50, 10, 100, 8]]
    gains = space.gains_array([space.from_vector(r) for r in x])
    configs = sweep_configurations([1.0, 0.5])
    assert configs.shape == (1 + len(SWEEP_ANGLES), 2) and np.all(configs[:, 0] == 1.0)
    rho = np.stack([arm_spectral_radius_batch("pd-pd", gains, TWO, q) for q in configs])
    want = np.all(rho < 0.95, axis=0)
    got = space.stability_check(x, 0.05, plant=TWO, set_point=(1.0, 0.5))
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(space.stability_check(x, 0.05, plant=TWO, set_point=(1.0, 0.5), sweep=False),
                                  rho[0] < 0.95)
    assert got[0] and got[1] and not got[2]


#: A gain set stable at the set point (ρ = 0.91) but not at (1.0, 1.5) (ρ = 1.18): its step diverges.
SWEEP_CATCHES = {"kp1_j1": 116.99202604585001, "kd1_j1": 16.84608554401352, "kp2_j1": 150.0,
                 "kd2_j1": 13.611598802844359, "kp1_j2": 48.619239957406066, "kd1_j2": 5.662218389520751,
                 "kp2_j2": 110.51583946335998, "kd2_j2": 10.419760279720728}
#: An underdamped high-gain set every swept linearization passes, whose one-radian step still diverges.
SWEEP_MISSES = {"kp1_j1": 144.01836545702955, "kd1_j1": 6.226477462279984, "kp2_j1": 146.34836036419776,
                "kd2_j1": 6.3039773728766315, "kp1_j2": 140.96215579537042, "kd1_j2": 7.849391330783333,
                "kp2_j2": 81.6236658540122, "kd2_j2": 8.096940523306525}


def test_the_sweep_and_its_limit():
    space = arm_default_space("pd-pd", 2)
    for params, swept in ((SWEEP_CATCHES, False), (SWEEP_MISSES, True)):
        x = space.to_vector(params)[None, :]
        assert space.stability_check(x, 0.05, plant=TWO, sweep=False)[0]
        assert space.stability_check(x, 0.05, plant=TWO)[0] == swept
        assert simulate(space.spec(params), plant=TWO).diverged
    g = space.gains_array([SWEEP_CATCHES])
    assert arm_spectral_radius_batch("pd-pd", g, TWO, [1.0, 0.5])[0] < 0.92
    assert arm_spectral_radius_batch("pd-pd", g, TWO, [1.0, 1.5])[0] > 1.1


def test_safe_bo_asks_only_certified_arm_gains():
    space = arm_default_space("pd-pd", 2)
    tuner = make_tuner("safe-bo", space, seed=3, budget=20)
    tuner.bind(plant=TWO, config=SimConfig(), set_point=(1.0, 0.5))
    for _ in range(4):
        p = tuner.ask()
        assert space.stability_check(space.to_vector(p)[None, :], 0.05, plant=TWO, set_point=(1.0, 0.5))[0]
        tuner.tell(p, 6.0)
    assert tuner.rejected > 0  # the arm's check turned candidates down


def test_the_space_sets_safe_bos_horizon_unless_the_option_is_given():
    pd2 = arm_default_space("pd-pd", 2)
    assert ARM_SAFE_BO_HORIZON == 500 and pd2.safe_bo_horizon == 500
    assert arm_flr_space("fuzzy-fuzzy", ArmGains.preset("pd-pd")).safe_bo_horizon == 500
    single = SafeBOTuner.defaults["horizon"]
    assert single == 150 and not hasattr(default_space("pd-pd"), "safe_bo_horizon")
    assert arm_default_space("pd-pd", 1).safe_bo_horizon == single  # 4-D: the single link's
    few = pd2.fix(dict.fromkeys(pd2.names[:4], 10.0))
    assert few.dim == 4 and few.safe_bo_horizon == single

    def asks(space: ArmSearchSpace, options: dict) -> tuple[int, int, list[dict[str, float]]]:
        tuner = make_tuner("safe-bo", space, seed=1, budget=20, options={"n_init": 2, **options})
        tuner.bind(plant=TWO, config=SimConfig(), set_point=(1.0, 0.5))
        out = []
        for k in range(4):
            p = tuner.ask()
            out.append(p)
            tuner.tell(p, 6.0 + float(np.sum(space.to_vector(p))) / 100.0 + k)
        return tuner.options["horizon"], tuner._engine.budget, out

    h, engine, own = asks(pd2, {})
    assert h == engine == 500
    assert asks(pd2, {"horizon": 500})[2] == own  # the space's value is the option's
    h, engine, short = asks(pd2, {"horizon": 150})  # an explicit option wins
    assert h == engine == 150 and short != own
    assert make_tuner("safe-bo", default_space("pd-pd"), 0, 10).options["horizon"] == single


def test_objective_is_the_simulated_cost():
    space = arm_default_space("pd-pd", 2)
    obj = ArmObjective(space, plant=TWO, disturbance="uniform", config=SHORT)
    params = space.from_vector([50, 10, 100, 8, 50, 10, 100, 8])
    out = obj.evaluate(params, seeds=(4, 5))
    costs = [simulate(space.spec(params), plant=TWO, disturbance="uniform", seed=s, config=SHORT).cost for s in (4, 5)]
    assert out.costs == tuple(costs) and out.cost == pytest.approx(np.mean(costs))
    bad = obj.evaluate(space.from_vector([50, 10, 100, 30, 50, 10, 100, 8]))
    assert bad.diverged and math.isinf(bad.cost) and bad.objective == obj.penalty
    assert obj.to_dict()["plant"] == {"arm": TWO.to_dict()}
    with pytest.raises(ConfigError, match="ArmParams of 2 links"):
        ArmObjective(space, plant=ArmParams.from_single_link())


def test_in_memory_study_is_reproducible_and_certified():
    space = arm_default_space("pd-pd", 2)
    a = run_arm_study(space, tuner="safe-bo", budget=6, seed=2, config=SHORT)
    b = run_arm_study(space, tuner="safe-bo", budget=6, seed=2, config=SHORT)
    assert a.params == b.params and np.array_equal(a.cost, b.cost)
    assert a.episodes == 6 and a.unstable_episodes == 0 and a.stable.all()
    assert a.best_gains is not None and a.best_gains.n == 2
    d = a.to_dict(history=True)
    assert d["space"]["n"] == 2 and len(d["history"]["cost"]) == 6 and "best_params" in d
    de = run_arm_study(space, tuner="de", budget=130, seed=0, config=SHORT)  # one generation is 120 members
    assert de.episodes == 130 and de.unstable_episodes > 0
    assert de.best_cost >= 0.0 and math.isfinite(de.best_cost)
