"""The classical baselines (flexjoint.baselines) against independent computations.

* the LQR gain against python-control's ``dlqr`` and SciPy's Riccati solver on matrices
  built here (Jacobian typed from the plant equations, zero-order hold by ``expm``);
* each family's kernel episodes against a plain-Python sampled-data loop with the laws
  typed again from docs/baselines.md (in the style of tests/test_kernel.py);
* the feedback-linearizing torque against SymPy's Lie derivatives of ``y = x1``, and its
  tracking error against the linear error ODE solved by ``solve_ivp``, converging as
  ``Tc → 0``;
* model mismatch: the laws use the controller's model, not the plant;
* specs, gains files, the registry, search spaces and the command line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import (
    ConfigError,
    ParameterError,
    PlantParams,
    Reference,
    SimConfig,
    load_gains,
    simulate,
    simulate_batch,
)
from flexjoint.baselines import (
    BASELINES,
    COMPOSITE_FIELDS,
    FL_FIELDS,
    LQR_FIELDS,
    CompositeSpec,
    FeedbackLinearizationSpec,
    LQRSpec,
    default_spec,
    kernel_rows,
    law_output,
    lqr_design,
    lqr_gains_batch,
    plant_jacobians,
)
from flexjoint.cli import main
from flexjoint.families import controller_family, controller_names
from flexjoint.scenarios import Scenario

PAPER = {"g": 9.8, "m": 1.2756, "l": 0.4, "I_l": 1.0, "I_m": 0.3, "k": 100.0, "mu": 0.1}
OTHER = {"g": 9.81, "m": 1.4, "l": 0.35, "I_l": 0.8, "I_m": 0.37, "k": 120.0, "mu": 0.25}


# ------------------------------------------------------------------ independent formulas


def ref_rhs(x, u, d1, d2, p):
    """The plant, typed from docs/conventions.md."""
    x1, x2, x3, x4 = x
    mgl = p["m"] * p["g"] * p["l"]
    return [x2, -(mgl / p["I_l"]) * math.cos(x1) - (p["k"] / p["I_l"]) * (x1 - x3) + d1,
            x4, (p["k"] / p["I_m"]) * (x1 - x3) - (p["mu"] / p["I_m"]) * x4 + u / p["I_m"] + d2]


def ref_jacobians(x1, p):
    """A, B at the rest state with link angle x1 (typed from the equations, no code shared)."""
    il, im, k, mu = p["I_l"], p["I_m"], p["k"], p["mu"]
    mgl = p["m"] * p["g"] * p["l"]
    a = np.array([[0, 1, 0, 0], [mgl / il * math.sin(x1) - k / il, 0, k / il, 0],
                  [0, 0, 0, 1], [k / im, 0, -k / im, -mu / im]], dtype=float)
    b = np.array([0, 0, 0, 1 / im], dtype=float)
    return a, b


def ref_zoh(a, b, tc):
    import scipy.linalg

    e = scipy.linalg.expm(np.block([[a, b[:, None]], [np.zeros((1, 5))]]) * tc)
    return e[:4, :4], e[:4, 4]


def ref_lqr_gain(weights, p, r, tc):
    """K by python-control's dlqr on the matrices built here."""
    import control

    mgl = p["m"] * p["g"] * p["l"]
    a, b = ref_jacobians(r, p)
    phi, gam = ref_zoh(a, b, tc)
    k, _, _ = control.dlqr(phi, gam[:, None], np.diag(10.0 ** np.array(weights[:4])), [[10.0 ** weights[4]]])
    return np.asarray(k).reshape(4), (r, r + mgl * math.cos(r) / p["k"], mgl * math.cos(r))


def ref_law(name, x, rr, params, p, k_lqr=None):
    """docs/baselines.md laws in plain Python: ``rr`` = (r, r', r'', r''', r'''')."""
    x1, x2, x3, x4 = x
    r0, r1, r2, r3, r4 = rr
    mgl = p["m"] * p["g"] * p["l"]
    il, im, k, mu = p["I_l"], p["I_m"], p["k"], p["mu"]
    if name == "lqr":
        u_ff = mgl * math.cos(r0)
        x3e = r0 + u_ff / k
        dx = (x1 - r0, x2, x3 - x3e, x4)
        return u_ff - sum(ki * di for ki, di in zip(k_lqr, dx, strict=True))
    if name == "composite":
        kp, kd, kv = params
        return (il + im) * (r2 + kd * (r1 - x2) + kp * (r0 - x1)) + mgl * math.cos(x1) + mu * x2 + kv * (x2 - x4)
    w1, z1, w2, z2 = params
    # (s² + 2 z1 w1 s + w1²)(s² + 2 z2 w2 s + w2²) expanded by numpy
    _c4, c3, c2, c1, c0 = np.polymul([1, 2 * z1 * w1, w1 * w1], [1, 2 * z2 * w2, w2 * w2])
    f = ref_rhs(x, 0.0, 0.0, 0.0, p)
    y2 = f[1]
    y3 = mgl / il * math.sin(x1) * x2 - k / il * (x2 - x4)
    # y'''' = d/dt y''' along the plant: chain rule on y3(x) written out
    alpha = (mgl / il * math.cos(x1) * x2 * x2 + (mgl / il * math.sin(x1) - k / il) * y2
             + k / il * f[3])
    beta = k / (il * im)
    v = r4 + c3 * (r3 - y3) + c2 * (r2 - y2) + c1 * (r1 - x2) + c0 * (r0 - x1)
    return (v - alpha) / beta


def ref_episode(name, params, p_plant, p_model, x0, ref, *, dt=0.005, spc=10, n_control=200, d=None, k_lqr=None):
    """Plain-Python sampled-data loop: control at t_n from x(t_n), held over spc Euler steps."""
    x = [float(v) for v in x0]
    states, torques, cost = [tuple(x)], [], 0.0
    j = 0
    for n in range(n_control):
        rr = tuple(float(v) for v in ref.derivatives(n * spc * dt))
        cost += abs(rr[0] - x[0])
        u = ref_law(name, x, rr, params, p_model, k_lqr)
        torques.append(u)
        for _ in range(spc):
            d1, d2 = (0.0, 0.0) if d is None else (float(d[j, 0]), float(d[j, 1]))
            f = ref_rhs(x, u, d1, d2, p_plant)
            x = [x[i] + dt * f[i] for i in range(4)]
            states.append(tuple(x))
            j += 1
    return cost, np.array(states), np.array(torques)


# ------------------------------------------------------------------ specs and registry


def test_registry_lists_the_baselines_after_the_papers_controllers():
    names = controller_names()
    assert names[:5] == ("single-pd", "pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")
    # user laws registered by other tests of this process may follow
    assert names[5:8] == BASELINES == ("lqr", "feedback-linearization", "composite")
    for name, fields in zip(BASELINES, (LQR_FIELDS, FL_FIELDS, COMPOSITE_FIELDS), strict=True):
        fam = controller_family(name)
        assert fam.name == name and fam.param_names == fields
        assert set(fam.signal_units) == set(fam.signal_names)


@pytest.mark.parametrize("name", BASELINES)
def test_default_specs_and_gains_files(name, tmp_path):
    spec = default_spec(name)
    assert load_gains("paper", name) == spec == load_gains("default", name)
    path = tmp_path / "g.toml"
    path.write_text(spec.to_toml(), encoding="utf-8")
    assert load_gains(path, name) == spec
    assert type(spec).from_array(name, spec.to_array()) == spec
    assert list(spec.to_mapping()) == list(controller_family(name).param_names)
    path.write_text(f"{spec.FIELDS[0]} = 1.5\nbogus = 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="bogus"):
        load_gains(path, name)
    path.write_text(f'{spec.FIELDS[0]} = "x"\n', encoding="utf-8")
    with pytest.raises(ConfigError, match=spec.FIELDS[0]):
        load_gains(path, name)
    path.write_text(f"{spec.FIELDS[0]} = 1.5\n", encoding="utf-8")  # missing keys take the defaults
    assert load_gains(path, name) == spec.with_flat(**{spec.FIELDS[0]: 1.5})


def test_specs_validate():
    with pytest.raises(ParameterError):
        FeedbackLinearizationSpec(omega1=-1.0)
    with pytest.raises(ParameterError):
        FeedbackLinearizationSpec(zeta2=0.0)
    with pytest.raises(ParameterError):
        CompositeSpec(kv=-0.1)
    with pytest.raises(ParameterError):
        LQRSpec(log10_q1=math.nan)
    with pytest.raises(ParameterError):
        LQRSpec(log10_r=13.0)
    with pytest.raises(ConfigError):
        LQRSpec(name="composite")
    with pytest.raises(ConfigError):
        LQRSpec.from_flat("lqr", {"log10_q1": 1.0})
    with pytest.raises(ConfigError):
        load_gains("paper", "no-such-controller")
    spec = LQRSpec.from_weights([1e4, 100.0, 1.0, 0.1], 0.01)
    np.testing.assert_allclose(np.diag(spec.Q), [1e4, 100.0, 1.0, 0.1], rtol=1e-13)
    assert pytest.approx(0.01, rel=1e-13) == spec.R
    poles = FeedbackLinearizationSpec(omega1=3.0, zeta1=0.5, omega2=4.0, zeta2=2.0).poles
    np.testing.assert_allclose(np.sort_complex(poles),
                               np.sort_complex(np.roots(np.polymul([1, 3.0, 9.0], [1, 16.0, 16.0]))), rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.01, 50.0), min_size=4, max_size=4), st.floats(0.0, 30.0))
def test_pack_unpack_round_trip(values, kv):
    fl = FeedbackLinearizationSpec(*(["feedback-linearization"] + values))
    assert FeedbackLinearizationSpec.from_array(fl.name, fl.to_array()) == fl
    cp = CompositeSpec(kp_s=values[0], kd_s=values[1], kv=kv)
    assert CompositeSpec.from_flat("composite", cp.flat()) == cp
    lq = LQRSpec(log10_q1=values[0] / 10, log10_q2=-values[1] / 10, log10_r=values[2] / 10)
    assert LQRSpec.from_mapping("lqr", lq.to_mapping()) == lq


# ------------------------------------------------------------------ LQR design


@pytest.mark.parametrize(("weights", "plant", "r", "tc"), [
    ((4.0, 2.0, 0.0, 0.0, 0.0), PAPER, 1.0, 0.05),
    ((3.0, -1.0, 2.0, 1.0, -1.0), OTHER, -0.4, 0.02),
    ((6.0, 0.0, 4.0, -2.0, 0.0), PAPER, 0.0, 0.1),
])
def test_lqr_gain_is_dlqr_on_independently_built_matrices(weights, plant, r, tc):
    import scipy.linalg

    p = PlantParams(**plant)
    design = lqr_design(LQRSpec.from_array("lqr", weights), p, r, tc)
    k_ref, (x1e, x3e, ue) = ref_lqr_gain(weights, plant, r, tc)
    np.testing.assert_allclose(design.K, k_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(design.x_eq, [x1e, 0.0, x3e, 0.0], rtol=1e-15, atol=1e-15)
    assert design.u_eq == pytest.approx(ue, rel=1e-15)
    # the same Riccati equation by SciPy
    a, b = ref_jacobians(r, plant)
    phi, gam = ref_zoh(a, b, tc)
    q, rr = np.diag(10.0 ** np.array(weights[:4])), 10.0 ** weights[4]
    s = scipy.linalg.solve_discrete_are(phi, gam[:, None], q, [[rr]])
    k_scipy = (gam @ s @ phi) / (rr + gam @ s @ gam)
    np.testing.assert_allclose(design.K, k_scipy, rtol=1e-8)
    assert np.all(np.abs(design.eigs) < 1)
    # the batched doubling solver and the kernel rows give the same gain
    np.testing.assert_allclose(lqr_gains_batch(np.array(weights), p, r, tc)[0], k_ref, rtol=1e-9)
    row = kernel_rows("lqr", np.array(weights), p.to_array(), r, tc)[0]
    np.testing.assert_array_equal(row[:5], weights)
    np.testing.assert_array_equal(row[5:], design.K)


def test_plant_jacobians_are_exact():
    x = np.array([0.7, -0.3, 0.9, 0.2])
    a, b = plant_jacobians(x, 1.5, PlantParams(**OTHER))
    a_ref, b_ref = ref_jacobians(0.7, OTHER)
    np.testing.assert_allclose(a, a_ref, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(b, b_ref, rtol=1e-14)


def test_lqr_gains_batch_against_dlqr_on_random_weights():
    rng = np.random.default_rng(3)
    rows = np.column_stack([rng.uniform(0, 6, 40), rng.uniform(-2, 4, (40, 3)), rng.uniform(-2, 2, 40)])
    k = lqr_gains_batch(rows, PlantParams(), 0.8, 0.05)
    for i in range(0, 40, 7):
        np.testing.assert_allclose(k[i], ref_lqr_gain(rows[i], PAPER, 0.8, 0.05)[0], rtol=1e-8)


# ------------------------------------------------------------------ kernel episodes against plain Python


SPECS = {
    "lqr": LQRSpec(log10_q1=4.0, log10_q2=1.0, log10_q3=0.5, log10_q4=-0.5),
    "feedback-linearization": FeedbackLinearizationSpec(omega1=7.0, zeta1=0.8, omega2=9.0, zeta2=0.75),
    "composite": CompositeSpec(kp_s=30.0, kd_s=9.0, kv=5.0),
}


@pytest.mark.parametrize("name", BASELINES)
def test_kernel_episode_equals_plain_python_loop(name):
    ref = Reference("sine", amplitude=0.8, omega=1.3, phase=0.4)
    x0 = (0.1, -0.2, 0.15, 0.3)
    spec = SPECS[name]
    seed = 11
    res = simulate_batch(spec, plant=PlantParams(**OTHER), x0=x0, seeds=seed, reference=ref,
                         disturbance="uniform", record=True, parallel=False)
    traj = res.trajectory(0)
    assert traj.controller == spec
    d = np.random.default_rng(seed).uniform(-10.0, 10.0, size=(2000, 2))
    k_lqr = ref_lqr_gain(spec.to_array(), OTHER, 0.8, 0.05)[0] if name == "lqr" else None
    cost, states, torques = ref_episode(name, tuple(spec.to_array()), OTHER, OTHER, x0, ref, d=d, k_lqr=k_lqr)
    assert not traj.diverged
    scale = np.max(np.abs(states), axis=0)
    assert np.max(np.abs(traj.states - states) / scale) < 1e-8
    assert np.max(np.abs(traj.u - torques)) < 1e-8 * np.max(np.abs(torques))
    assert traj.cost == pytest.approx(cost, rel=1e-8)
    assert set(traj.signals) >= set(controller_family(name).signal_names)


def test_law_output_is_the_kernel_law():
    rng = np.random.default_rng(5)
    for name in BASELINES:
        spec = SPECS[name]
        for _ in range(5):
            x = rng.normal(size=4) * [0.5, 1.0, 0.5, 1.0]
            rr = rng.normal(size=5)
            k_lqr = ref_lqr_gain(spec.to_array(), OTHER, rr[0], 0.05)[0] if name == "lqr" else None
            u, sig = law_output(spec, x, rr, PlantParams(**OTHER))
            expected = ref_law(name, x, rr, tuple(spec.to_array()), OTHER, k_lqr)
            assert u == pytest.approx(expected, rel=1e-10, abs=1e-10)
            if name == "composite":
                assert sig["u_slow"] + sig["u_fast"] == pytest.approx(u, rel=1e-14)


def test_fl_torque_against_sympy_lie_derivatives():
    import sympy as sp

    x = sp.symbols("x1:5")
    u = sp.Symbol("u")
    g, m, l, il, im, k, mu = sp.symbols("g m l I_l I_m k mu", positive=True)
    f = sp.Matrix([x[1], -(m * g * l / il) * sp.cos(x[0]) - (k / il) * (x[0] - x[2]),
                   x[3], (k / im) * (x[0] - x[2]) - (mu / im) * x[3] + u / im])
    y = [x[0]]
    for _ in range(4):  # y, y', y'', y''', y'''' along the vector field
        y.append(sum(sp.diff(y[-1], xi) * fi for xi, fi in zip(x, f, strict=True)))
    assert all(sp.diff(y[i], u) == 0 for i in range(4))  # relative degree 4
    beta = sp.simplify(sp.diff(y[4], u))
    alpha = sp.simplify(y[4] - beta * u)
    rs = sp.symbols("r0:5")
    cs = sp.symbols("c0:4")
    v = rs[4] + sum(cs[i] * (rs[i] - y[i]) for i in range(4))
    u_law = sp.lambdify((*x, *rs, *cs, g, m, l, il, im, k, mu), (v - alpha) / beta, "math")
    spec = FeedbackLinearizationSpec(omega1=5.0, zeta1=0.6, omega2=11.0, zeta2=1.1)
    _c4, c3, c2, c1, c0 = np.polymul([1, 6.0, 25.0], [1, 2 * 1.1 * 11.0, 121.0])
    rng = np.random.default_rng(9)
    p = PlantParams(**OTHER)
    for _ in range(10):
        xv = rng.normal(size=4)
        rv = rng.normal(size=5)
        got, _ = law_output(spec, xv, rv, p)
        want = u_law(*xv, *rv, c0, c1, c2, c3, *p.to_array())
        assert got == pytest.approx(want, rel=1e-10, abs=1e-9)


# ------------------------------------------------------------------ FL: the error follows the linear dynamics


def _fl_error_gap(tc):
    """max |e(t_n) - e_lin(t_n)| over 2 s, exact plant = model, exact integrator, control period tc."""
    from scipy.integrate import solve_ivp

    spec = FeedbackLinearizationSpec(omega1=4.0, zeta1=0.8, omega2=6.0, zeta2=0.9)
    ref = Reference("sine", amplitude=0.5, omega=1.5)
    p = PlantParams()
    x10 = 0.3
    x0 = np.array([x10, 0.2, x10 + p.mgl * math.cos(x10) / p.k, -0.1])
    cfg = SimConfig(dt=tc, control_period=tc, duration=2.0, integrator="exact")
    traj = simulate(spec, reference=ref, x0=x0, config=cfg)
    # initial error and its derivatives from x0 (y'' and y''' of the model)
    f = ref_rhs(x0, 0.0, 0.0, 0.0, PAPER)
    y2 = f[1]
    y3 = p.mgl / p.I_l * math.sin(x0[0]) * x0[1] - p.k / p.I_l * (x0[1] - x0[3])
    r = ref.derivatives(0.0)
    e0 = [r[0] - x0[0], r[1] - x0[1], r[2] - y2, r[3] - y3]
    _c4, c3, c2, c1, c0 = np.polymul([1, 2 * 0.8 * 4.0, 16.0], [1, 2 * 0.9 * 6.0, 36.0])

    def ode(t, e):
        return [e[1], e[2], e[3], -c3 * e[3] - c2 * e[2] - c1 * e[1] - c0 * e[0]]

    sol = solve_ivp(ode, (0.0, 2.0), e0, t_eval=traj.t_control, rtol=1e-12, atol=1e-14, method="DOP853")
    return float(np.max(np.abs(traj.e1 - sol.y[0]))), float(np.max(np.abs(sol.y[0])))


def test_fl_tracking_error_follows_the_chosen_linear_dynamics_as_tc_shrinks():
    gap_coarse, size = _fl_error_gap(0.05)
    gap_fine, _ = _fl_error_gap(0.005)
    # Exact only in continuous time: the zero-order hold perturbs the error by O(Tc).
    assert gap_fine < 0.015 * size
    assert gap_fine < gap_coarse / 6.0  # first order: 10x smaller Tc, about 9x smaller gap


# ------------------------------------------------------------------ model mismatch


@pytest.mark.parametrize("name", BASELINES)
def test_the_laws_use_the_controllers_model_not_the_plant(name):
    spec = default_spec(name)
    model = PlantParams(**OTHER)
    x0 = (0.2, 0.0, 0.25, 0.0)
    ref = Reference("step", switch_time=math.inf)
    nominal = simulate_batch(spec, x0=x0, reference=ref, record=True, parallel=False)
    mism = simulate_batch(spec, x0=x0, reference=ref, record=True, parallel=False,
                          scenario=Scenario(model_plant=model))
    cfg = SimConfig()
    # the first torque is the law evaluated with the model (LQR: designed for the model)
    u_model, _ = law_output(spec, x0, 1.0, model, control_period=cfg.control_period)
    u_plant, _ = law_output(spec, x0, 1.0, PlantParams(), control_period=cfg.control_period)
    assert mism.signals[0, 0, 4] == pytest.approx(u_model, rel=1e-12)
    assert nominal.signals[0, 0, 4] == pytest.approx(u_plant, rel=1e-12)
    assert abs(u_model - u_plant) > 1e-3
    assert not np.array_equal(nominal.states, mism.states)
    np.testing.assert_array_equal(mism.model_plants[0], model.to_array())
    np.testing.assert_array_equal(mism.plants[0], PlantParams().to_array())


def test_lqr_kernel_gain_is_designed_for_the_model_and_the_reference():
    spec = LQRSpec()
    model = PlantParams(**OTHER)
    res = simulate_batch([spec, spec], x0=[(0, 0, 0, 0)] * 2, reference=Reference("step", amplitude=0.6),
                         scenario=Scenario(model_plant=model), record=True, parallel=False)
    k = lqr_design(spec, model, 0.6, 0.05).K
    u0 = res.signals[0, 0, 4]
    mgl = model.mgl
    x3e = 0.6 + mgl * math.cos(0.6) / model.k
    assert u0 == pytest.approx(mgl * math.cos(0.6) - (k[0] * (0 - 0.6) + k[2] * (0 - x3e)), rel=1e-12)
    np.testing.assert_array_equal(res.gains, np.stack([spec.to_array()] * 2))
    assert res.trajectory(1).controller == spec


# ------------------------------------------------------------------ tuning spaces


def test_search_spaces_are_family_aware():
    from flexjoint.tuning import default_space
    from flexjoint.tuning.space import SearchSpace

    s = default_space("lqr")
    assert s.names == LQR_FIELDS[:4] and s.fixed == {"log10_r": 0.0}
    assert s.parameter_names == LQR_FIELDS
    params = {"log10_q1": 5.0, "log10_q2": 1.0, "log10_q3": 0.0, "log10_q4": -1.0}
    assert s.spec(params) == LQRSpec(log10_q1=5.0, log10_q2=1.0, log10_q4=-1.0)
    np.testing.assert_array_equal(s.gains_array([params]), [[5.0, 1.0, 0.0, -1.0, 0.0]])
    fl = default_space("feedback-linearization", fixed={"zeta1": 0.7, "zeta2": 0.7})
    assert fl.names == ("omega1", "omega2")
    assert fl.spec({"omega1": 3.0, "omega2": 4.0}) == FeedbackLinearizationSpec(
        omega1=3.0, zeta1=0.7, omega2=4.0, zeta2=0.7)
    cp = default_space("composite").fix({"kv": 4.0})
    assert cp.names == ("kp_s", "kd_s") and cp.fixed == {"kv": 4.0}
    assert cp.spec({"kp_s": 1.0, "kd_s": 2.0}) == CompositeSpec(kp_s=1.0, kd_s=2.0, kv=4.0)
    with pytest.raises(ConfigError, match="no free parameter"):
        cp.fix(CompositeSpec())  # a spec fixes every parameter it has
    with pytest.raises(ConfigError, match="kp1"):
        SearchSpace("lqr", {"kp1": (0.0, 1.0)})
    with pytest.raises(ConfigError, match="needs bounds"):
        SearchSpace("composite", {"kp_s": (0.0, 1.0)})
    assert SearchSpace.from_dict(s.to_dict()) == s


def test_search_space_file_for_a_baseline(tmp_path):
    from flexjoint.tuning.space import SearchSpace

    path = tmp_path / "space.toml"
    path.write_text("[bounds]\nomega1 = [2.0, 3.0]\n[fixed]\nzeta2 = 0.9\n", encoding="utf-8")
    s = SearchSpace.from_toml(path, "feedback-linearization")
    assert s.bounds["omega1"] == (2.0, 3.0) and s.fixed == {"zeta2": 0.9}
    assert s.names == ("omega1", "zeta1", "omega2")


def test_safe_tuner_suggests_only_certified_baseline_parameters():
    from flexjoint.analysis import family_is_stable_batch
    from flexjoint.tuning import default_space
    from flexjoint.tuning.safe import SafeBOTuner

    for name in ("lqr", "composite"):
        space = default_space(name)
        tuner = SafeBOTuner(space, seed=1, budget=10, margin=0.05, n_init=3)
        tuner.bind(plant=PlantParams(), config=SimConfig(), set_point=1.0)
        rows = []
        for _ in range(3):
            params = tuner.ask()
            rows.append(space.gains_array([params])[0])
            tuner.tell(params, 5.0 + len(rows))
        assert np.all(family_is_stable_batch(name, np.array(rows), margin=0.05))


def test_objective_runs_baseline_parameter_sets():
    from flexjoint.tuning import default_space
    from flexjoint.tuning.objective import Objective

    space = default_space("composite")
    obj = Objective(space)
    out = obj.evaluate_many([{"kp_s": 25.0, "kd_s": 8.0, "kv": 6.0}], [[0]])
    assert out[0].cost == pytest.approx(simulate(CompositeSpec()).cost, rel=1e-15)


# ------------------------------------------------------------------ command line


def test_simulate_command_runs_each_baseline_with_its_defaults(capsys, tmp_path):
    for name in BASELINES:
        assert main(["simulate", "--controller", name, "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["controller"] == name
        assert data["cost"] == simulate(default_spec(name)).cost
    out = tmp_path / "run"
    assert main(["simulate", "--controller", "lqr", "--output", str(out)]) == 0
    capsys.readouterr()
    assert load_gains(out / "gains.toml", "lqr") == LQRSpec()
    run = json.loads((out / "run.json").read_text())
    assert run["controller"] == "lqr" and run["gains"] == LQRSpec().to_mapping()
    assert (out / "trajectory.png").stat().st_size > 0
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert {"x3d", "u_ff"} <= set(header)


def test_bad_baseline_gains_file_is_one_line_exit_2(capsys, tmp_path):
    path = Path(tmp_path / "g.toml")
    path.write_text("omega1 = -2.0\n", encoding="utf-8")
    assert main(["simulate", "--controller", "feedback-linearization", "--gains", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flexjoint: error:") and "omega1" in err and "\n" not in err


@settings(max_examples=30, deadline=None)
@given(st.floats(-1.5, 1.5), st.sampled_from(BASELINES), st.floats(0.5, 2.0))
def test_every_law_holds_the_equilibrium_with_the_exact_model(r, name, scale):
    """At x*(r), with a constant reference r, each law commands the holding torque m g l cos r."""
    spec = default_spec(name)
    spec = spec.with_flat(**{k: (v * scale if name != "lqr" else v + scale - 1.0) for k, v in spec.flat().items()})
    p = PlantParams(**OTHER)
    x_eq = (r, 0.0, r + p.mgl * math.cos(r) / p.k, 0.0)
    u, _ = law_output(spec, x_eq, r, p)
    assert u == pytest.approx(p.mgl * math.cos(r), rel=1e-9, abs=1e-9)
