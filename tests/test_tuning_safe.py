"""flexjoint's default tuner ``safe-bo``: certified, deterministic, resumable."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from flexjoint import ControllerSpec, PlantParams, control, dynamics
from flexjoint.analysis import is_stable_batch, spectral_radius_batch
from flexjoint.cli import main
from flexjoint.errors import ConfigError, StudyError
from flexjoint.tuning import DEFAULT_TUNER, SearchSpace, Study, default_space, make_tuner
from flexjoint.tuning.safe import NoCertifiedGainsError

SPACE = default_space("pd-pd")

#: pd-pd gains at the stability edge: stable under the simulator's Euler map, unstable
#: under the exact zero-order hold (the machine's sampled-data loop).
EDGE = {"kp1": 30.19, "kd1": 1.107, "kp2": 142.34, "kd2": 11.46}
#: A small box around EDGE in which the Euler check alone passes many ZOH-unstable gains.
EDGE_BOX = {"kp1": (28.19, 32.19), "kd1": (0.907, 1.307), "kp2": (137.34, 147.34), "kd2": (10.46, 12.46)}


def independent_maps(gains: dict[str, float], set_point: float = 1.0, tc: float = 0.05, dt: float = 0.005):
    """Spectral radii (Euler, exact ZOH) of the pd-pd loop, computed without flexjoint.analysis.

    The linearization is a central finite difference of the public ``dynamics`` and
    ``control`` at the equilibrium; the ZOH map is ``scipy.linalg.expm`` of the
    augmented continuous matrix ``[[A, B], [0, 0]] Tc``, the Euler map 10 explicit steps.
    """
    p = PlantParams()
    spec = ControllerSpec("pd-pd", **gains)
    xs = np.array([set_point, 0.0, set_point + p.mgl * math.cos(set_point) / p.k, 0.0])
    us = control(xs, set_point, 0.0, spec).u
    h = 1e-6
    eye = np.eye(4)
    a = np.column_stack([(dynamics(xs + h * e, us) - dynamics(xs - h * e, us)) / (2 * h) for e in eye])
    b = (dynamics(xs, us + h) - dynamics(xs, us - h)) / (2 * h)
    k = np.array([(control(xs + h * e, set_point, 0.0, spec).u - control(xs - h * e, set_point, 0.0, spec).u)
                  / (2 * h) for e in eye])
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = a * tc, b * tc
    e = scipy.linalg.expm(aug)
    zoh = e[:4, :4] + np.outer(e[:4, 4], k)
    n = round(tc / dt)
    phi, gam = eye.copy(), np.zeros(4)
    for _ in range(n):
        gam = (eye + dt * a) @ gam + dt * b
        phi = (eye + dt * a) @ phi
    euler = phi + np.outer(gam, k)
    rho = [float(np.max(np.abs(np.linalg.eigvals(m)))) for m in (euler, zoh)]
    return rho[0], rho[1]


def edge_space() -> SearchSpace:
    return SearchSpace("pd-pd", EDGE_BOX)


def run(budget: int, seed: int = 0, path=None, **kw):
    with Study(path, SPACE, tuner="safe-bo", seed=seed, budget=budget, **kw) as st:
        return st.run(progress=False)


def test_is_the_default():
    assert DEFAULT_TUNER == "safe-bo"


def test_never_runs_an_uncertified_gain_set():
    res = run(30)
    assert res.unstable_episodes == 0
    assert not res.diverged.any()
    rho = spectral_radius_batch("pd-pd", res.gains())
    assert np.all(rho < 1 - 0.05), rho.max()  # the default margin


def test_margin_is_honoured():
    with Study(None, SPACE, tuner="safe-bo", seed=1, budget=14, tuner_options={"margin": 0.3}) as st:
        res = st.run(progress=False)
    assert np.all(spectral_radius_batch("pd-pd", res.gains()) < 0.7)


def test_finds_low_cost_quickly():
    # The paper's published pd-pd gains cost 5.275 rad; the box optimum is about 3.231.
    res = run(40)
    assert res.best_cost < 3.6


def test_same_seed_same_study_different_seed_differs():
    a, b, c = run(16, seed=3), run(16, seed=3), run(16, seed=4)
    np.testing.assert_array_equal(a.gains(), b.gains())
    np.testing.assert_array_equal(a.cost, b.cost)
    assert not np.array_equal(a.gains(), c.gains())


def test_resume_and_extension_equal_uninterrupted(tmp_path):
    # A study stopped after 12 episodes, reopened with a larger budget, replays its history
    # and continues exactly as one uninterrupted 20-episode study.
    path = tmp_path / "s.sqlite"
    run(12, path=path)
    resumed = run(20, path=path)
    whole = run(20)
    np.testing.assert_array_equal(resumed.gains(), whole.gains())
    np.testing.assert_array_equal(resumed.cost, whole.cost)


def test_fuzzy_space_certified():
    from flexjoint import paper_preset
    from flexjoint.tuning import flr_space

    space = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    with Study(None, space, tuner="safe-bo", seed=0, budget=18) as st:
        res = st.run(progress=False)
    assert res.unstable_episodes == 0
    assert np.all(is_stable_batch("fuzzy-fuzzy", res.gains(), margin=0.05))


def test_no_certified_gains_runs_nothing(tmp_path):
    # No single-PD gain of the paper's box gives a stable simulated (Euler) loop.
    space = default_space("single-pd")
    with Study(None, space, tuner="safe-bo", budget=5) as st, pytest.raises(NoCertifiedGainsError):
        st.run(progress=False)
    assert issubclass(NoCertifiedGainsError, StudyError)


def test_cli_single_pd_exit_2(tmp_path, capsys):
    rc = main(["tune", "--controller", "single-pd", "--study", str(tmp_path / "x.sqlite"), "--budget", "4",
               "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "passes the stability check" in err and len(err.strip().splitlines()) == 1


def test_edge_example_refused_by_default_accepted_on_the_simulator_map():
    euler, zoh = independent_maps(EDGE)
    assert round(euler, 3) == 0.948 and round(zoh, 3) == 1.074  # the numbers the docs quote
    row = np.array([[EDGE[n] for n in SPACE.names]])
    default = make_tuner("safe-bo", SPACE, 0, 10)
    euler_only = make_tuner("safe-bo", SPACE, 0, 10, {"stability_maps": "simulator"})
    zoh_only = make_tuner("safe-bo", SPACE, 0, 10, {"stability_maps": "zoh"})
    assert default.options["stability_maps"] == "both"
    assert not default.certify(row)[0]
    assert euler_only.certify(row)[0]
    assert not zoh_only.certify(row)[0]
    # the analysis' fast check agrees with the independent computation
    g = SPACE.gains_array([EDGE])
    np.testing.assert_allclose(spectral_radius_batch("pd-pd", g, method="euler"), euler, atol=1e-6)
    np.testing.assert_allclose(spectral_radius_batch("pd-pd", g, method="zoh"), zoh, atol=1e-6)
    np.testing.assert_allclose(spectral_radius_batch("pd-pd", g, method=("euler", "zoh")), zoh, atol=1e-6)
    assert not is_stable_batch("pd-pd", g)[0] and is_stable_batch("pd-pd", g, maps="simulator")[0]


def test_edge_box_is_a_real_test():
    # Inside the box, a good share of the gains the Euler check alone passes are unstable on the machine.
    rng = np.random.default_rng(5)
    lo = np.array([EDGE_BOX[n][0] for n in SPACE.names])
    hi = np.array([EDGE_BOX[n][1] for n in SPACE.names])
    rows = lo + rng.random((150, 4)) * (hi - lo)
    rho = np.array([independent_maps(dict(zip(SPACE.names, r, strict=True))) for r in rows])
    euler_pass = rho[:, 0] < 0.95
    machine_unstable = rho[:, 1] >= 1.0
    assert (euler_pass & machine_unstable).sum() >= 0.2 * euler_pass.sum() > 0
    assert (euler_pass & (rho[:, 1] < 0.95)).any()


def _edge_study(**options):
    with Study(None, edge_space(), tuner="safe-bo", seed=2, budget=16, tuner_options=options) as st:
        return st.run(progress=False)


def test_edge_box_study_runs_no_machine_unstable_episode():
    res = _edge_study()
    assert res.episodes == 16 and res.unstable_episodes == 0
    for prm in res.params:
        euler, zoh = independent_maps(prm)
        assert euler < 0.95 and zoh < 0.95, (prm, euler, zoh)


def test_edge_box_simulator_only_runs_machine_unstable_episodes():
    # What the default prevents: certified on the Euler map only, the same study runs gains
    # whose exact sampled-data loop is unstable; the study reports them as unstable episodes.
    res = _edge_study(stability_maps="simulator")
    rho = np.array([independent_maps(prm) for prm in res.params])
    assert np.all(rho[:, 0] < 0.95)
    bad = rho[:, 1] >= 1.0
    assert bad.any()
    assert res.unstable_episodes == int(bad.sum())


@pytest.mark.parametrize("options", [{"margin": 1.5}, {"margin": -0.1}, {"n_init": 0}, {"n_candidates": 2},
                                     {"horizon": 0}, {"bogus": 1}, {"stability_maps": "euler"}])
def test_bad_options(options):
    with pytest.raises(ConfigError):
        make_tuner("safe-bo", SPACE, 0, 10, options)


def test_cli_single_pd_on_the_exact_map(tmp_path, capsys):
    # --integrator exact makes the simulator's map the exact ZOH map: the single PD, refused
    # under Euler, has certified gains there (margin 0: none reaches rho < 0.95).
    import json

    rc = main(["tune", "--controller", "single-pd", "--integrator", "exact", "--tuner-option", "margin=0",
               "--study", str(tmp_path / "s.sqlite"), "--budget", "4", "--no-progress", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["config"]["sim"]["integrator"] == "exact" and out["unstable_episodes"] == 0
    kp, kd = out["best_params"]["kp"], out["best_params"]["kd"]
    g = np.zeros((1, 14))
    g[0, 12:14] = kp, kd
    assert spectral_radius_batch("single-pd", g, method="zoh")[0] < 1 < spectral_radius_batch("single-pd", g)[0]


# --------------------------------------------------------------------------- noise-aware search


def _noisy_run(budget: int, seed: int = 0, path=None, space=SPACE, **kw):
    with Study(path, space, tuner="safe-bo", seed=seed, budget=budget, disturbance="uniform", **kw) as st:
        return st.run(progress=False)


@pytest.mark.parametrize(("disturbance", "noise", "option", "expect"), [
    ("uniform", "fresh", "auto", True), ("uniform", "common", "auto", False), ("none", "fresh", "auto", False),
    ("step", "fresh", "auto", False), ("none", "fresh", "on", True), ("uniform", "fresh", "off", False),
])
def test_noise_aware_search_follows_the_objective(disturbance, noise, option, expect):
    st = Study(None, SPACE, tuner="safe-bo", budget=1, disturbance=disturbance, noise=noise,
               tuner_options={"noise": option})
    with st:
        tuner = make_tuner("safe-bo", SPACE, 0, 1, st.tuner_options)
        tuner.bind(plant=None, config=None, noisy=st.objective.disturbance.is_random and st.noise == "fresh")
        assert tuner.noisy is expect


def test_noisy_study_recommends_its_best_estimated_mean(tmp_path, capsys):
    import json

    path = tmp_path / "n.sqlite"
    res = _noisy_run(40, path=path)
    assert res.unstable_episodes == 0
    rec = res.recommendation
    assert rec is not None and rec.source == "tuner" and rec.estimate_source == "model"
    assert rec.params in [dict(p) for p in res.params]  # one of the evaluated parameter sets, exactly
    assert rec.cost_stderr is not None and 0 < rec.cost_stderr < 0.1 * rec.cost_estimate
    # the recommendation is the tuner's: replaying the history into a fresh tuner agrees
    from flexjoint.tuning.objective import tuner_seed

    tuner = make_tuner("safe-bo", SPACE, tuner_seed(0), 40)
    tuner.bind(noisy=True)
    for p, c in zip(res.params, res.objective, strict=True):
        tuner.tell(p, c)
    assert tuner.recommend() == rec.params
    est, se = tuner.recommendation_estimate()
    assert (est, se) == (rec.cost_estimate, rec.cost_stderr)
    # best_cost stays the best single episode; best_params is the recommendation
    assert res.best_cost == float(np.min(res.cost)) and res.best_params == rec.full
    # read back from the file without the tuner: the same recommendation and estimate
    from flexjoint.tuning import load_study

    back = load_study(path)
    assert back.recommendation == rec
    # flexjoint tune --json reports it (the study resumes: nothing is rerun)
    assert main(["tune", "--controller", "pd-pd", "--disturbance", "uniform", "--study", str(path),
                 "--budget", "40", "--no-progress", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best_params"] == rec.full and out["best_cost"] == res.best_cost
    assert out["best_cost_estimate"] == rec.cost_estimate and out["best_cost_stderr"] == rec.cost_stderr
    assert out["best_cost_estimate_source"] == "model" and out["recommendation_source"] == "tuner"
    assert out["recommended_episodes"] == list(rec.episodes)


def test_noisy_resume_and_extension_equal_uninterrupted(tmp_path):
    path = tmp_path / "r.sqlite"
    _noisy_run(24, path=path)
    resumed = _noisy_run(34, path=path)
    whole = _noisy_run(34)
    np.testing.assert_array_equal(resumed.gains(), whole.gains())
    np.testing.assert_array_equal(resumed.cost, whole.cost)
    assert resumed.recommendation == whole.recommendation


def test_noisy_search_is_as_safe():
    res = _noisy_run(16, seed=2, space=edge_space())
    assert res.unstable_episodes == 0
    for prm in res.params:
        euler, zoh = independent_maps(prm)
        assert euler < 0.95 and zoh < 0.95


def test_noisy_search_reevaluates_within_the_budget():
    # the knowledge gradient re-evaluates promising parameter sets; every episode counts
    tuner_opts = {"intensify": 10}
    res = _noisy_run(30, seed=1, tuner_options=tuner_opts)
    assert res.episodes == 30
    distinct = {tuple(p.values()) for p in res.params}
    assert len(distinct) < 30
    rec = res.recommendation
    assert rec.n_samples >= 2 and rec.episodes_stderr is not None  # intensified: its own episodes too
    costs = [c for i in rec.episodes for c in res.repeat_costs[i]]
    assert rec.episodes_mean == pytest.approx(np.mean(costs))
    assert rec.episodes_stderr == pytest.approx(np.std(costs, ddof=1) / np.sqrt(len(costs)))


def test_study_estimate_from_repeats_without_a_model():
    # a tuner without a recommendation: the best episode; its estimate is the mean of its repeats
    with Study(None, SPACE, tuner="random", seed=3, budget=6, disturbance="uniform", repeats=3) as st:
        res = st.run(progress=False)
    rec = res.recommendation
    i = res.best_index
    assert rec.source == "best episode" and rec.estimate_source == "episodes" and rec.episodes == (i,)
    c = np.array(res.repeat_costs[i])
    assert rec.cost_estimate == pytest.approx(c.mean()) and rec.cost_estimate == pytest.approx(res.cost[i])
    assert rec.cost_stderr == pytest.approx(c.std(ddof=1) / np.sqrt(3))
    # common random numbers, one repeat: a single realization, no standard error
    with Study(None, SPACE, tuner="random", seed=3, budget=4, disturbance="uniform", noise="common") as st:
        one = st.run(progress=False)
    assert one.best_cost_stderr is None and one.to_dict()["best_cost_stderr"] is None


@pytest.mark.parametrize("options", [{"noise": "maybe"}, {"incumbents": 0}, {"intensify": -1}, {"intensify": 1.5}])
def test_bad_noise_options(options):
    with pytest.raises(ConfigError):
        make_tuner("safe-bo", SPACE, 0, 10, options)
