"""Simulation front end: SimConfig, simulate, simulate_batch, divergence."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexjoint import (
    CONTROLLERS,
    ControllerSpec,
    Disturbance,
    PlantParams,
    SimConfig,
    paper_preset,
    simulate,
    simulate_batch,
)
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.simulate import CONTROL_SIGNALS


def _euler_step(x, u, p: PlantParams):
    x1, x2, x3, x4 = x
    return np.array([
        x1 + 0.005 * x2,
        x2 + 0.005 * (-(p.m * p.g * p.l / p.I_l) * math.cos(x1) - (p.k / p.I_l) * (x1 - x3)),
        x3 + 0.005 * x4,
        x4 + 0.005 * ((p.k / p.I_m) * (x1 - x3) - (p.mu / p.I_m) * x4 + u / p.I_m),
    ])


# ---- SimConfig ------------------------------------------------------------------------

def test_default_grid():
    cfg = SimConfig()
    assert (cfg.dt, cfg.control_period, cfg.duration) == (0.005, 0.05, 10.0)
    assert (cfg.steps_per_control, cfg.n_control, cfg.n_steps) == (10, 200, 2000)
    assert cfg.integrator == "euler" and cfg.divergence_limit == 1e6


@pytest.mark.parametrize("kwargs", [
    {"dt": 0.003},                                 # 0.05 / 0.003 = 16.67 steps
    {"dt": 0.005, "control_period": 0.0525},
    {"dt": 0.01, "control_period": 0.005},         # fewer than one step
    {"duration": 10.01},                           # 200.2 control periods
    {"duration": 0.01},
    {"control_period": 0.07, "duration": 10.0},
    {"dt": -0.005}, {"dt": 0.0}, {"dt": math.nan}, {"duration": math.inf},
    {"divergence_limit": 0.0},
    {"e_domain": (1.0, -1.0)}, {"de_domain": (0.0, 0.0)},
])
def test_bad_grid_is_parameter_error(kwargs):
    with pytest.raises(ParameterError):
        SimConfig(**kwargs)


def test_unknown_integrator_is_config_error():
    with pytest.raises(ConfigError, match="rk45"):
        SimConfig(integrator="rk45")


def test_other_valid_grids():
    cfg = SimConfig(dt=0.001, control_period=0.02, duration=1.0)
    assert (cfg.steps_per_control, cfg.n_control, cfg.n_steps) == (20, 50, 1000)
    traj = simulate(paper_preset("pd-pd"), config=cfg)
    assert traj.states.shape == (1001, 4) and traj.t_control.shape == (50,)
    np.testing.assert_allclose(traj.t, np.arange(1001) * 0.001)


# ---- Trajectory -----------------------------------------------------------------------

def test_trajectory_layout():
    traj = simulate(paper_preset("fuzzy-fuzzy"), disturbance="uniform", seed=3)
    assert traj.states.shape == (2001, 4)
    assert traj.t.shape == (2001,) and traj.t[-1] == pytest.approx(10.0)
    assert traj.t_control.shape == (200,) and traj.t_control[-1] == pytest.approx(9.95)
    assert traj.disturbance_values.shape == (2000, 2)
    assert set(traj.signals) == set(CONTROL_SIGNALS)
    assert all(v.shape == (200,) for v in traj.signals.values())
    np.testing.assert_array_equal(traj.u, traj.signals["u"])  # attribute access
    np.testing.assert_array_equal(traj.states[0], 0.0)
    assert traj.cost == pytest.approx(np.abs(traj.signals["e1"]).sum(), rel=1e-14)
    json.dumps(traj.to_dict(), allow_nan=False)
    assert "fuzzy-fuzzy" in traj.summary()


def test_x3d_nan_for_single_pd_only():
    sp = simulate(ControllerSpec("single-pd", kp=10.0, kd=0.0))
    assert np.all(np.isnan(sp.signals["x3d"]))
    for name in ("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"):
        assert np.all(np.isfinite(simulate(paper_preset(name)).signals["x3d"]))


def test_flr_outputs_zero_where_regulator_unused():
    tr = {n: simulate(paper_preset(n)) for n in ("pd-pd", "fuzzy-pd", "pd-fuzzy", "fuzzy-fuzzy")}
    for k in ("dkp1", "dkd1", "dkp2", "dkd2"):
        assert np.all(tr["pd-pd"].signals[k] == 0.0)
    assert np.all(tr["fuzzy-pd"].signals["dkp2"] == 0) and np.any(tr["fuzzy-pd"].signals["dkp1"] != 0)
    assert np.all(tr["pd-fuzzy"].signals["dkd1"] == 0) and np.any(tr["pd-fuzzy"].signals["dkd2"] != 0)
    assert np.all(tr["fuzzy-fuzzy"].signals["dkp1"] != 0)


def test_csv_round_trip(tmp_path):
    traj = simulate(paper_preset("fuzzy-fuzzy"), disturbance="uniform", seed=1)
    data = np.genfromtxt(traj.to_csv(tmp_path / "c.csv"), delimiter=",", names=True)
    np.testing.assert_array_equal(data["u"], traj.signals["u"])
    np.testing.assert_array_equal(data["x1"], traj.states[::10, 0][:200])
    s = np.genfromtxt(traj.states_to_csv(tmp_path / "s.csv"), delimiter=",", names=True)
    np.testing.assert_array_equal(s["x4"], traj.states[:, 3])
    np.testing.assert_array_equal(s["d1"][:-1], traj.disturbance_values[:, 0])


def test_simulate_argument_errors():
    with pytest.raises(ConfigError):
        simulate("pd-pd")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        simulate(paper_preset("pd-pd"), seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        simulate(paper_preset("pd-pd"), seed=-1)
    with pytest.raises(ParameterError):
        simulate(paper_preset("pd-pd"), seed=2**63)
    with pytest.raises(ParameterError):
        simulate(paper_preset("pd-pd"), x0=[0.0, math.nan, 0.0, 0.0])


# ---- divergence -----------------------------------------------------------------------

def test_single_pd_paper_gains_diverge_cleanly():
    traj = simulate(paper_preset("single-pd"))
    assert traj.diverged and traj.cost == math.inf
    n = traj.states.shape[0]
    assert 1 < n < 2001  # truncated
    assert np.all(np.isfinite(traj.states)) and np.max(np.abs(traj.states)) <= 1e6
    assert traj.t.shape == (n,) and traj.disturbance_values.shape == (n - 1, 2)
    nc = traj.t_control.size
    assert nc == (n - 1) // 10 + 1  # the control step during which it diverged is recorded
    # the next Euler step from the last recorded state leaves the 1e6 box
    nxt = _euler_step(traj.states[-1], traj.signals["u"][-1], PlantParams())
    assert np.max(np.abs(nxt)) > 1e6 or not np.all(np.isfinite(nxt))
    m = traj.metrics
    assert m.iae == math.inf and m.final_error is None and m.overshoot_pct is None
    assert m.to_dict()["cost"] is None
    json.dumps(traj.to_dict(), allow_nan=False)
    res = simulate_batch(paper_preset("single-pd"))
    assert res.diverged[0] and res.cost[0] == math.inf
    np.testing.assert_array_equal(res.final_state[0], traj.states[-1])


def test_divergence_at_the_first_control_step():
    spec = ControllerSpec("pd-pd", kp1=1e12, kd1=0.0, kp2=1e3, kd2=0.0)
    traj = simulate(spec)
    assert traj.diverged and traj.cost == math.inf
    assert traj.states.shape == (1, 4) and traj.t_control.shape == (1,)
    assert traj.disturbance_values.shape == (0, 2)
    res = simulate_batch(spec)
    assert res.n_control_done[0] == 1 and res.n_states[0] == 1
    np.testing.assert_array_equal(res.final_state[0], 0.0)


def test_divergence_limit_is_the_threshold():
    cfg = SimConfig(divergence_limit=0.5)
    traj = simulate(paper_preset("pd-pd"), config=cfg)  # x1 -> 1 must cross 0.5
    assert traj.diverged
    assert np.max(np.abs(traj.states)) <= 0.5
    nxt = _euler_step(traj.states[-1], traj.signals["u"][-1], PlantParams())
    assert np.max(np.abs(nxt)) > 0.5
    # with the default limit the same episode is fine
    assert not simulate(paper_preset("pd-pd")).diverged


def test_diverged_and_fine_episodes_in_one_batch():
    specs = [paper_preset("single-pd"), paper_preset("pd-pd"), paper_preset("single-pd")]
    res = simulate_batch(specs, disturbance="uniform", seeds=[1, 2, 3])
    np.testing.assert_array_equal(res.diverged, [True, False, True])
    assert np.isinf(res.cost[[0, 2]]).all() and np.isfinite(res.cost[1])


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_gains_are_parameter_errors(bad):
    with pytest.raises(ParameterError):
        ControllerSpec("pd-pd", kp1=bad, kd1=1.0, kp2=1.0, kd2=1.0)
    g = paper_preset("pd-pd").to_array()
    g[2] = bad
    with pytest.raises(ParameterError, match="finite"):
        simulate_batch("pd-pd", g)


# ---- simulate_batch -------------------------------------------------------------------

@pytest.fixture(scope="module")
def mixed_batch(request):
    rng = np.random.default_rng(0)
    specs = [paper_preset(n) for n in CONTROLLERS] * 2
    specs[0] = ControllerSpec("single-pd", kp=10.0, kd=0.0)
    B = len(specs)
    plants = [PlantParams(k=float(k), I_m=float(im), mu=float(mu))
              for k, im, mu in zip(rng.uniform(80, 120, B), rng.uniform(0.2, 0.4, B),
                                   rng.uniform(0, 0.3, B), strict=True)]
    x0 = rng.uniform(-0.3, 0.3, size=(B, 4))
    seeds = rng.integers(0, 2**63 - 1, size=B)
    return specs, plants, x0, seeds


@pytest.mark.parametrize("reference", ["step", "sine"])
def test_batch_equals_per_episode(mixed_batch, reference):
    specs, plants, x0, seeds = mixed_batch
    res = simulate_batch(specs, plant=plants, x0=x0, seeds=seeds, reference=reference,
                         disturbance="uniform", record=True)
    assert len(res) == len(specs)
    for b, spec in enumerate(specs):
        one = simulate(spec, plant=plants[b], x0=x0[b], seed=int(seeds[b]), reference=reference,
                       disturbance="uniform")
        assert res.cost[b] == one.cost
        tb = res.trajectory(b)
        assert tb.states.tobytes() == one.states.tobytes()
        for k in CONTROL_SIGNALS:
            assert tb.signals[k].tobytes() == one.signals[k].tobytes()
        # the trajectory keeps the gains its controller uses (unused preset fields dropped)
        assert tb.controller.name == spec.name
        assert tb.controller.flat().items() <= spec.flat().items()
        assert tb.controller.required_fields(spec.name) == spec.required_fields(spec.name)
        assert tb.plant == plants[b] and tb.seed == seeds[b]
        assert tb.metrics == one.metrics


def test_parallel_equals_serial(mixed_batch):
    specs, plants, x0, seeds = mixed_batch
    specs = specs * 8  # more episodes than threads
    kw = dict(plant=plants * 8, x0=np.tile(x0, (8, 1)), seeds=np.tile(seeds, 8),
              disturbance="uniform", record=True)
    par = simulate_batch(specs, parallel=True, **kw)
    ser = simulate_batch(specs, parallel=False, **kw)
    for attr in ("cost", "diverged", "n_control_done", "n_states", "final_state", "states",
                 "signals", "disturbance_values"):
        assert getattr(par, attr).tobytes() == getattr(ser, attr).tobytes(), attr


def test_record_false_gives_same_numbers(mixed_batch):
    specs, plants, x0, seeds = mixed_batch
    a = simulate_batch(specs, plant=plants, x0=x0, seeds=seeds, disturbance="uniform")
    b = simulate_batch(specs, plant=plants, x0=x0, seeds=seeds, disturbance="uniform", record=True)
    assert a.states is None and a.signals is None and a.disturbance_values is None
    assert a.cost.tobytes() == b.cost.tobytes()
    assert a.final_state.tobytes() == b.final_state.tobytes()
    with pytest.raises(ConfigError, match="record"):
        a.trajectory(0)


def test_broadcasting_rules():
    spec = paper_preset("fuzzy-fuzzy")
    res = simulate_batch(spec, seeds=[1, 2, 3], disturbance="uniform")
    assert len(res) == 3 and res.controllers == ("fuzzy-fuzzy",) * 3
    assert res.x0.shape == (3, 4) and res.plants.shape == (3, 7) and res.gains.shape == (3, 14)
    assert len(set(res.cost.tolist())) == 3
    # one x0 row, one plant, one seed broadcast against 4 gain rows
    g = np.tile(spec.to_array(), (4, 1))
    g[:, 0] = [40.0, 50.0, 60.0, 70.0]
    res = simulate_batch("fuzzy-fuzzy", g, x0=[0.1, 0, 0, 0], plant=PlantParams(k=90.0), seeds=7)
    assert len(res) == 4
    for b in range(4):
        one = simulate(spec.with_flat(kp1=float(g[b, 0])), x0=[0.1, 0, 0, 0],
                       plant=PlantParams(k=90.0), seed=7)
        assert res.cost[b] == one.cost
    # a name with a single gain vector; a plant array
    res = simulate_batch("pd-pd", spec.to_array(), plant=np.tile(PlantParams().to_array(), (2, 1)))
    assert len(res) == 2 and res.cost[0] == res.cost[1]
    assert res.cost[0] == simulate(paper_preset("pd-pd")).cost


@pytest.mark.parametrize("kwargs", [
    dict(seeds=[1, 2, 3], x0=np.zeros((2, 4))),                  # incompatible lengths
    dict(seeds=[1, 2], plant=[PlantParams()] * 3),
    dict(x0=np.zeros(3)), dict(x0=np.zeros((2, 5))), dict(x0=np.zeros((2, 2, 4))),
    dict(plant=np.ones((2, 6))), dict(plant=np.ones((1, 7)) * -1.0),
    dict(plant=np.array([[9.8, 1.2756, 0.4, 1.0, 0.0, 100.0, 0.1]])),  # I_m = 0
    dict(seeds=[[1, 2]]), dict(seeds=[-1]), dict(seeds=[2**63]), dict(seeds=[0.5]),
    dict(seeds=["a"]), dict(seeds=[True]),
])
def test_bad_batch_inputs_are_parameter_errors(kwargs):
    with pytest.raises(ParameterError):
        simulate_batch(paper_preset("pd-pd"), **kwargs)


def test_bad_gain_shapes_and_controller_arguments():
    spec = paper_preset("pd-pd")
    with pytest.raises(ParameterError, match="shape"):
        simulate_batch("pd-pd", np.zeros(13))
    with pytest.raises(ParameterError, match="shape"):
        simulate_batch("pd-pd", np.zeros((2, 3, 14)))
    with pytest.raises(ConfigError):
        simulate_batch("pd-pd")  # name without gains
    with pytest.raises(ConfigError):
        simulate_batch(spec, spec.to_array())  # both
    with pytest.raises(ConfigError):
        simulate_batch("pid", spec.to_array())
    with pytest.raises(ConfigError):
        simulate_batch([])
    with pytest.raises(ConfigError):
        simulate_batch(["pd-pd"])  # type: ignore[list-item]


def test_integral_float_seeds_accepted():
    a = simulate_batch(paper_preset("pd-pd"), seeds=[3.0], disturbance="uniform")
    b = simulate_batch(paper_preset("pd-pd"), seeds=[3], disturbance="uniform")
    assert a.cost[0] == b.cost[0]


def test_rk4_option_runs_and_differs():
    e = simulate(paper_preset("pd-pd"))
    r = simulate(paper_preset("pd-pd"), config=SimConfig(integrator="rk4"))
    assert not r.diverged and r.cost != e.cost and abs(r.cost - e.cost) < 0.5


def test_uniform_disturbance_object_in_batch_matches_sample():
    dist = Disturbance("uniform", amplitude=4.0, redraw="control")
    res = simulate_batch(paper_preset("pd-pd"), seeds=[10, 11], disturbance=dist, record=True)
    for b, s in enumerate([10, 11]):
        np.testing.assert_array_equal(res.disturbance_values[b][::10], dist.sample(s, 200))


# ---- results: names, time bases, pandas, python-control, plots, indexing, equality -------
import csv  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

from flexjoint import Reference  # noqa: E402
from flexjoint.simulate import SIGNAL_UNITS, STATE_NAMES, TIME_BASES, EpisodeRecord, Trajectory  # noqa: E402


@pytest.fixture(scope="module")
def fuzzy_uniform() -> Trajectory:
    return simulate(paper_preset("fuzzy-fuzzy"), disturbance="uniform", seed=3)


def test_states_and_signals_by_name_on_their_time_bases(fuzzy_uniform: Trajectory) -> None:
    tr = fuzzy_uniform
    for i, name in enumerate(STATE_NAMES):
        np.testing.assert_array_equal(getattr(tr, name), tr.states[:, i])
        assert tr.time_of(name) is tr.t
    np.testing.assert_array_equal(tr.d1, tr.disturbance_values[:, 0])
    np.testing.assert_array_equal(tr.d2, tr.disturbance_values[:, 1])
    for name in CONTROL_SIGNALS:
        np.testing.assert_array_equal(getattr(tr, name), tr.signals[name])
    for name in TIME_BASES:  # every signal has exactly as many values as its time base has points
        assert getattr(tr, name).shape == tr.time_of(name).shape, name
        assert name in dir(tr) and name in SIGNAL_UNITS
    np.testing.assert_array_equal(tr.time_of("d1"), tr.t[:-1])
    assert tr.time_of("u") is tr.t_control
    with pytest.raises(AttributeError, match="x5"):
        tr.x5  # noqa: B018
    with pytest.raises(ConfigError, match="unknown signal"):
        tr.time_of("x5")


def test_to_pandas_matches_the_csv_files(fuzzy_uniform: Trajectory, tmp_path) -> None:
    tr = fuzzy_uniform
    df = tr.to_pandas()
    with tr.to_csv(tmp_path / "t.csv").open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert ["t", *df.columns] == rows[0]
    np.testing.assert_array_equal(df.index.to_numpy(), [float(r[0]) for r in rows[1:]])
    np.testing.assert_array_equal(df.to_numpy(), [[float(v) for v in r[1:]] for r in rows[1:]])
    assert df.index.name == "t" and df.attrs["units"]["u"] == "N·m"
    full = tr.to_pandas("integration")
    with tr.states_to_csv(tmp_path / "s.csv").open(encoding="utf-8") as fh:
        srows = list(csv.reader(fh))
    cols = srows[0][1:]
    np.testing.assert_array_equal(full[cols].to_numpy(), [[float(v) for v in r[1:]] for r in srows[1:]])
    # control signals held (zero-order hold): a plain loop over the grid
    spc = tr.config.steps_per_control
    for j in range(0, tr.t.size, 7):
        n = min(j // spc, tr.t_control.size - 1)
        assert full["u"].iloc[j] == tr.u[n] and full["x1d"].iloc[j] == tr.x1d[n]
    with pytest.raises(ConfigError, match="grid"):
        tr.to_pandas("euler")


def test_to_pandas_without_pandas_says_how_to_install(fuzzy_uniform: Trajectory, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ConfigError, match=r"pip install 'flexjoint\[pandas\]'"):
        fuzzy_uniform.to_pandas()


def test_to_response_is_python_controls_time_response(fuzzy_uniform: Trajectory) -> None:
    import control

    tr = fuzzy_uniform
    r = tr.to_response()
    assert isinstance(r, control.TimeResponseData)
    assert r.output_labels == ["x1", "x2", "x3", "x4", "u"]
    assert r.state_labels == ["x1", "x2", "x3", "x4"] and r.input_labels == ["x1d", "d1", "d2"]
    np.testing.assert_array_equal(r.time, tr.t)
    np.testing.assert_array_equal(r.states, tr.states.T)
    np.testing.assert_array_equal(r.outputs[:4], tr.states.T)
    spc = tr.config.steps_per_control
    np.testing.assert_array_equal(r.outputs[4, :-1:spc], tr.u)  # held torque at each t_n
    np.testing.assert_array_equal(r.inputs[1:, :-1], tr.disturbance_values.T)
    df = r.to_pandas()  # python-control's own export works on it
    assert list(df.columns) == ["time", "x1d", "d1", "d2", "x1", "x2", "x3", "x4", "u"]


def test_plot_returns_a_figure_and_writes_nothing(fuzzy_uniform: Trajectory, tmp_path, monkeypatch) -> None:
    from matplotlib.figure import Figure

    monkeypatch.chdir(tmp_path)
    fig = fuzzy_uniform.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    line = fig.axes[0].get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), fuzzy_uniform.t)
    np.testing.assert_array_equal(line.get_ydata(), fuzzy_uniform.x1)
    assert list(tmp_path.iterdir()) == []


def test_batch_is_indexable_and_iterable() -> None:
    specs = [paper_preset("pd-pd"), paper_preset("fuzzy-fuzzy"), paper_preset("single-pd")]
    seeds = [4, 5, 6]
    rec = simulate_batch(specs, seeds=seeds, disturbance="uniform", record=True)
    plain = simulate_batch(specs, seeds=seeds, disturbance="uniform")
    for b, (spec, seed) in enumerate(zip(specs, seeds, strict=True)):
        one = simulate(spec, disturbance="uniform", seed=seed)  # an independent run of episode b
        assert rec[b] == one and rec[b - 3] == one
        ep = plain[b]
        assert isinstance(ep, EpisodeRecord) and ep.index == b and ep.controller == one.controller
        assert ep.seed == seed and ep.diverged == one.diverged
        assert ep.cost == one.cost and ep.final_state == tuple(one.states[-1].tolist())
        assert ep.n_states == one.t.size and ep.n_control_done == one.t_control.size
    assert [t.controller.name for t in rec] == [s.name for s in specs]
    assert [e.seed for e in plain] == seeds and len(list(plain)) == 3
    assert [e.index for e in plain[1:]] == [1, 2] and plain[::-1][0].index == 2
    with pytest.raises(IndexError):
        plain[3]
    with pytest.raises(TypeError):
        plain[1.0]  # type: ignore[index]
    assert plain.episode(-1) == plain[2] and rec.episode(0).cost == rec[0].cost


def test_equality_never_raises_and_compares_values() -> None:
    a = simulate(paper_preset("single-pd"))  # x3d is NaN throughout, and the episode diverges
    b = simulate(paper_preset("single-pd"))
    assert np.isnan(a.x3d).all() and a == b and (a != b) is False
    c = simulate(paper_preset("pd-pd"))
    assert a != c and a != "a trajectory" and (a == 1) is False
    moved = dataclasses.replace(c, states=c.states + 0.0)
    assert moved == c
    moved.states[5, 2] += 1e-12
    assert moved != c
    with pytest.raises(TypeError):
        hash(c)
    r1 = simulate_batch(paper_preset("pd-pd"), seeds=[1, 2], disturbance="uniform", record=True)
    r2 = simulate_batch(paper_preset("pd-pd"), seeds=[1, 2], disturbance="uniform", record=True)
    r3 = simulate_batch(paper_preset("pd-pd"), seeds=[1, 2], disturbance="uniform")
    assert r1 == r2 and r1 != r3 and r3 == r3 and r1 != [1, 2]


# ---- seeds: checked exactly, before any conversion -----------------------------------------
@pytest.mark.parametrize("seeds", [
    [2.0**63], 2.0**63, np.array([2.0**63]), [1.0, 2.0**64], np.float64(2.0**63), [math.nan], [math.inf],
    np.array([-1.0]), [2**64], np.array([2**63], dtype=np.uint64), [np.uint64(2**63)], [-1], [0.5], [True],
])
def test_out_of_range_or_fractional_seeds_are_refused_without_a_warning(seeds) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError, match=r"seeds must (lie in \[0, 2\*\*63 - 1\]|be integers)"):
            simulate_batch(paper_preset("pd-pd"), seeds=seeds)


def test_largest_seeds_are_accepted_exactly() -> None:
    big = [2**63 - 1, float(2**63 - 1024), np.uint64(2**63 - 1)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate_batch(paper_preset("pd-pd"), seeds=big, disturbance="uniform")
    assert res.seeds.tolist() == [2**63 - 1, 2**63 - 1024, 2**63 - 1]
    assert res.cost[0] == res.cost[2] != res.cost[1]


# ---- simulate() refuses batch-shaped input ------------------------------------------------
@pytest.mark.parametrize(("kwargs", "exc", "needle"), [
    (dict(x0=np.zeros((2, 4))), ParameterError, "use simulate_batch"),
    (dict(x0=[[0, 0, 0, 0], [0.1, 0, 0, 0]]), ParameterError, "use simulate_batch"),
    (dict(x0=np.zeros((0, 4))), ParameterError, "shape (0, 4): no initial state"),
    (dict(x0=np.zeros((1, 4))), ParameterError, "use simulate_batch"),
    (dict(plant=[PlantParams(), PlantParams(k=90.0)]), ConfigError, "use simulate_batch"),
    (dict(plant=np.tile(PlantParams().to_array(), (2, 1))), ConfigError, "use simulate_batch"),
    (dict(seed=[1, 2]), ParameterError, "use simulate_batch"),
])
def test_simulate_refuses_batch_shaped_input(kwargs, exc, needle) -> None:
    with pytest.raises(exc) as info:
        simulate(paper_preset("pd-pd"), **kwargs)
    assert needle in str(info.value)


def test_simulate_refuses_a_list_of_specs_and_takes_one_plant_row() -> None:
    with pytest.raises(ConfigError, match="use simulate_batch"):
        simulate([paper_preset("pd-pd")] * 2)  # type: ignore[arg-type]
    p = PlantParams(k=90.0)
    assert simulate(paper_preset("pd-pd"), plant=p.to_array()) == simulate(paper_preset("pd-pd"), plant=p)


def test_a_step_that_never_switches_back() -> None:
    cfg = SimConfig(duration=30.0)
    never = simulate(paper_preset("pd-pd"), reference=Reference("step", switch_time=math.inf), config=cfg)
    assert (never.x1d == 1.0).all()
    pulse = simulate(paper_preset("pd-pd"), config=cfg)  # the dataclass default: back to 0 at 10 s
    assert pulse.x1d[pulse.t_control >= 10.0].max() == 0.0
    data = never.to_dict()
    assert data["reference"]["switch_time"] is None
    assert Reference.from_mapping(json.loads(json.dumps(data["reference"]))).switch_time == math.inf
    for bad in (math.nan, -math.inf):
        with pytest.raises(ParameterError, match="switch_time"):
            Reference("step", switch_time=bad)
