"""Tests of flexjoint.analysis: every analysis against an independent computation."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexjoint.analysis import (
    JSON_KEYS,
    THEOREM1_NAMES,
    analyze,
    analyze_to_json,
    discretize,
    effective_gains_batch,
    equilibrium,
    fuzzy_corners,
    is_stable_batch,
    linearize,
    paper_jacobian,
    period_matrices,
    plot_regions,
    region_of_attraction,
    spectral_radius_batch,
    theorem1_conditions,
    transfer_function,
    worst_case_gains,
    zero_error_adjustments,
)
from flexjoint.analysis._symbolic import (
    equilibrium_jacobian_functions,
    error_jacobians,
    symbolic_model,
)
from flexjoint.analysis.report import ASSUMPTION_NOTE
from flexjoint.controllers import (
    CONTROLLERS,
    GAIN_FIELDS,
    ControllerSpec,
    control,
    control_law,
    fuzzy_domain_array,
    paper_preset,
)
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.plant import PlantParams, plant_rhs
from flexjoint.references import Reference
from flexjoint.simulate import SimConfig, simulate, simulate_batch

P = PlantParams()
PA = P.to_array()
DOM = fuzzy_domain_array()
HOLD = Reference(kind="step", amplitude=1.0, switch_time=1e12)


def closed_loop(spec: ControllerSpec, plant: PlantParams, ref):  # continuous-time law
    pa = plant.to_array()
    g = spec.to_array()

    def f(t, x):
        r, rd = ref(t)
        u = control_law(spec.mode, x[0], x[1], x[2], x[3], r, rd, g, pa, DOM)[0]
        return np.array(plant_rhs(x[0], x[1], x[2], x[3], u, 0.0, 0.0, pa))

    return f


def numeric_jacobian(fun, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((np.asarray(fun(x + dx)) - np.asarray(fun(x - dx))) / (2 * h))
    return np.array(cols).T


# ----------------------------------------------------------------- symbolic model = compiled


def test_symbolic_model_matches_compiled_functions() -> None:
    fns = equilibrium_jacobian_functions()
    rng = np.random.default_rng(1)
    spec = paper_preset("pd-pd")
    g = spec.to_array()
    for _ in range(20):
        x = rng.uniform(-3, 3, 4)
        u, d1, d2, r, rd = rng.uniform(-5, 5, 5)
        ref = np.array(plant_rhs(*x, u, d1, d2, PA))
        np.testing.assert_allclose(fns.plant_rhs(*x, u, d1, d2, *PA), ref, rtol=1e-13, atol=1e-12)
        uc = control_law(1, *x, r, rd, g, PA, DOM)[0]
        us = control_law(0, *x, r, rd, g, PA, DOM)[0]
        np.testing.assert_allclose(fns.u_cascade(*x, r, rd, *g[:4], *PA)[0], uc, rtol=1e-12)
        np.testing.assert_allclose(fns.u_single(*x, r, rd, *g[12:14], *PA)[0], us, rtol=1e-12)


# ----------------------------------------------------------------- 1. transfer function


def test_tf_coefficients_paper_preset() -> None:
    tf = transfer_function(paper_preset("pd-pd"))
    # den = s^4 + (mu+kd2)/Im s^3 + ((k+kp2)/Im + k/Il) s^2 + ... (monic), num = (k+kp2)/Im (kd1 s + kp1)
    np.testing.assert_allclose(tf.den, [1.0, 29.12, 915.0, 11208.7, 42534.85], rtol=1e-12)
    np.testing.assert_allclose(tf.num, [8296.7, 42534.85], rtol=1e-12)
    np.testing.assert_allclose(tf.num_step, [42534.85], rtol=1e-12)
    assert tf.dc_gain == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(tf.tf.poles(), np.roots(tf.den))
    for z, zeta, wn in zip(tf.poles, tf.damping, tf.natural_frequencies, strict=True):
        assert wn == pytest.approx(abs(z)) and zeta == pytest.approx(-z.real / abs(z))
    # fuzzy variants use the base gains
    tf2 = transfer_function(paper_preset("fuzzy-fuzzy"))
    assert tf2.num == tf.num and tf2.den == tf.den


@pytest.mark.parametrize("name", ["pd-pd", "single-pd"])
def test_tf_poles_equal_eigs_of_numeric_linear_loop(name: str) -> None:
    p0 = P.replace(g=0.0)
    spec = paper_preset(name)
    tf = transfer_function(spec, p0)
    f = closed_loop(spec, p0, lambda t: (0.0, 0.0))
    a_cl = numeric_jacobian(lambda x: f(0.0, x), np.zeros(4))
    eig = np.sort_complex(np.linalg.eigvals(a_cl))
    np.testing.assert_allclose(np.sort_complex(np.array(tf.poles)), eig, rtol=1e-6, atol=1e-6)


def test_tf_step_response_matches_simulated_linear_model() -> None:
    import control

    p0 = P.replace(g=0.0)
    spec = paper_preset("pd-pd")
    tf = transfer_function(spec, p0)
    t = np.linspace(0.0, 3.0, 601)
    # the simulator's step (x1d' = 0): TF num_step
    f = closed_loop(spec, p0, lambda t: (1.0, 0.0))
    sol = solve_ivp(f, (0, 3), np.zeros(4), t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853")
    _, y = control.step_response(tf.tf_step, t)
    np.testing.assert_allclose(sol.y[0], y, atol=1e-7)
    # the full TF (x1d' fed): the step's derivative is an impulse kicking x4 at 0+
    g = spec.to_array()
    du_dref_dot = (control_law(1, 0, 0, 0, 0, 1.0, 1.0, g, p0.to_array(), DOM)[0]
                   - control_law(1, 0, 0, 0, 0, 1.0, 0.0, g, p0.to_array(), DOM)[0])
    kick = np.array(plant_rhs(0, 0, 0, 0, du_dref_dot, 0, 0, p0.to_array())) - np.array(
        plant_rhs(0, 0, 0, 0, 0.0, 0, 0, p0.to_array()))
    sol = solve_ivp(f, (0, 3), kick, t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853")
    _, y = control.step_response(tf.tf, t)
    np.testing.assert_allclose(sol.y[0], y, atol=1e-7)


def test_tf_sine_response_matches_simulated_linear_model() -> None:
    import control

    p0 = P.replace(g=0.0)
    spec = paper_preset("pd-pd")
    tf = transfer_function(spec, p0)
    t = np.linspace(0.0, 4.0, 8001)
    f = closed_loop(spec, p0, lambda t: (math.sin(3 * t), 3 * math.cos(3 * t)))
    sol = solve_ivp(f, (0, 4), np.zeros(4), t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853")
    resp = control.forced_response(tf.tf, t, np.sin(3 * t))
    np.testing.assert_allclose(sol.y[0], resp.outputs, atol=2e-6)


def test_tf_is_symbolic_in_parameters() -> None:
    tf = transfer_function(paper_preset("pd-pd"))
    assert "kd1" in tf.num_symbolic[0] and "I_m" in tf.den_symbolic[1]


# ----------------------------------------------------------------- 2. paper Jacobian


def test_paper_jacobian_structure_and_eigs() -> None:
    pj = paper_jacobian(paper_preset("pd-pd"))
    kp1, kd1, kp2, kd2 = 52.19, 10.18, 144.5, 8.636
    expected = np.array([
        [0, 1, 0, 0], [-kp1, -kd1, P.k / P.I_l, 0], [0, 0, 0, 1],
        [0, 0, -(P.k + kp2) / P.I_m, -(P.mu + kd2) / P.I_m],
    ])
    np.testing.assert_allclose(pj.matrix, expected, rtol=1e-14)
    assert pj.block_triangular
    np.testing.assert_allclose(np.array(pj.eigs), np.array(pj.eigs_closed_form), rtol=1e-12)
    roots = np.concatenate([np.roots([1, kd1, kp1]), np.roots([P.I_m, P.mu + kd2, P.k + kp2])])
    np.testing.assert_allclose(np.sort_complex(np.array(pj.eigs)), np.sort_complex(roots), rtol=1e-12)


def test_paper_jacobian_symbolic_is_block_triangular() -> None:
    j_paper, _, _ = error_jacobians()
    assert all(v == 0 for v in j_paper[2:4, 0:2])


def test_theorem1_conditions() -> None:
    gains = (52.19, 10.18, 144.5, 8.636)
    c = theorem1_conditions(gains)
    assert tuple(c) == THEOREM1_NAMES and all(c.values())
    c = theorem1_conditions(gains, L=(60.0, 11.0, 900.0, 29.0))
    assert c == {"kd1>L12": False, "kp1>L11": False, "(mu+kd2)/I_m>L22": True,
                 "(k+kp2)/I_m>L21": False}
    with pytest.raises(ParameterError):
        theorem1_conditions(gains, L=(0, 0, 0))
    with pytest.raises(ParameterError):
        theorem1_conditions(gains, L=(0, -1, 0, 0))


def test_fuzzy_worst_case() -> None:
    spec = paper_preset("fuzzy-fuzzy")
    w = worst_case_gains(spec)
    np.testing.assert_allclose(w, (52.19 - 11.61, 10.18 - 3.228, 144.5 - 16.94, 8.636 - 0.1))
    pj = paper_jacobian(spec, fuzzy_worst=True)
    np.testing.assert_allclose(pj.gains, w)
    roots = np.concatenate([np.roots([1, w[1], w[0]]), np.roots([P.I_m, P.mu + w[3], P.k + w[2]])])
    np.testing.assert_allclose(np.sort_complex(np.array(pj.eigs)), np.sort_complex(roots), rtol=1e-12)
    # fuzzy-pd: only FLR1 enters
    w2 = worst_case_gains(paper_preset("fuzzy-pd"))
    np.testing.assert_allclose(w2, (52.19 - 11.61, 10.18 - 3.228, 144.5, 8.636))


def test_true_error_jacobian_is_similar_to_true_closed_loop() -> None:
    """J_true (e-coordinates) = T A_cl T^-1 with T = de/dx, all numeric from compiled code."""
    spec = paper_preset("pd-pd")
    r = 1.0
    pj = paper_jacobian(spec, set_point=r)
    eq = equilibrium(spec, set_point=r)
    f = closed_loop(spec, P, lambda t: (r, 0.0))
    g = spec.to_array()
    a_cl = numeric_jacobian(lambda x: f(0.0, x), np.array(eq.x))

    def to_e(x):
        x3d = control_law(1, *x, r, 0.0, g, PA, DOM)[1]
        return np.array([r - x[0], -x[1], x3d - x[2], -x[3]])

    t = numeric_jacobian(to_e, np.array(eq.x))
    j_num = t @ a_cl @ np.linalg.inv(t)
    np.testing.assert_allclose(pj.true_matrix, j_num, atol=2e-6)
    # rows 1, 2, 4 are the paper's; row 3 carries x3d'
    np.testing.assert_allclose(pj.true_matrix[[0, 1, 3]], pj.matrix[[0, 1, 3]], atol=1e-12)
    np.testing.assert_allclose(pj.true_matrix[2] - pj.matrix[2], pj.x3d_dot_row, atol=1e-12)
    lin = linearize(spec, set_point=r)
    np.testing.assert_allclose(np.array(pj.true_eigs), np.array(lin.eigs), rtol=1e-9)


def test_theorem1_holds_but_true_loop_is_unstable() -> None:
    """The consequence of x3d' = 0: Theorem 1 (L = 0) accepts gains the real loop rejects."""
    spec = paper_preset("pd-pd").with_flat(kd2=2.0)  # violates mu + kd2 > I_m kd1
    rep = analyze(spec, corners=False)
    assert all(rep.theorem1_conditions.values())
    assert max(z.real for z in rep.paper_jacobian_eigs) < 0
    assert max(z.real for z in rep.closed_loop_eigs_continuous) > 0
    assert rep.spectral_radius_zoh > 1 and rep.spectral_radius_euler > 1
    # and the simulator agrees: a small perturbation grows
    x0 = np.array(rep.linearization.equilibrium.x) + [1e-4, 0, 0, 0]
    res = simulate_batch(spec, x0=x0, reference=HOLD, config=SimConfig(duration=3.0), parallel=False)
    assert res.diverged[0] or np.max(np.abs(res.final_state[0] - rep.linearization.equilibrium.x)) > 1e-2


def test_paper_jacobian_rejects_single_pd() -> None:
    with pytest.raises(ConfigError):
        paper_jacobian(paper_preset("single-pd"))


# ----------------------------------------------------------------- 3. true loop


@pytest.mark.parametrize("name", CONTROLLERS)
def test_linearization_exact_vs_finite_differences(name: str) -> None:
    for r in (1.0, -0.4):
        lin = linearize(paper_preset(name), set_point=r)
        assert lin.equilibrium.residual < 1e-12
        assert max(lin.fd_error.values()) < 1e-6
        # independent: closed-loop Jacobian straight from the compiled functions
        f = closed_loop(paper_preset(name), P, lambda t, r=r: (r, 0.0))
        a_cl = numeric_jacobian(lambda x, f=f: f(0.0, x), np.array(lin.equilibrium.x))
        np.testing.assert_allclose(lin.A_cl, a_cl, atol=1e-5)


def test_equilibrium() -> None:
    eq = equilibrium(paper_preset("pd-pd"), set_point=1.0)
    np.testing.assert_allclose(eq.x, [1.0, 0.0, 1.0 + P.mgl * math.cos(1.0) / P.k, 0.0])
    assert eq.u == pytest.approx(P.mgl * math.cos(1.0))
    eq = equilibrium(paper_preset("single-pd"), set_point=1.0)
    x1 = eq.x[0]
    assert 117.0 * (1.0 - x1) == pytest.approx(P.mgl * math.cos(x1), abs=1e-10)
    with pytest.raises(ParameterError):
        equilibrium(ControllerSpec(name="single-pd", kp=0.0, kd=1.0))


def test_fuzzy_linearization_uses_zero_error_gains() -> None:
    spec = paper_preset("fuzzy-fuzzy")
    adj = zero_error_adjustments(spec)
    np.testing.assert_allclose(adj, ((15.27 - 11.61) / 2, (0.1 - 3.228) / 2,
                                     (2.997 - 16.94) / 2, (0.9537 - 0.1) / 2), rtol=1e-12)
    lin = linearize(spec)
    np.testing.assert_allclose(lin.gains, np.array([52.19, 10.18, 144.5, 8.636]) + adj)
    # one-sided differences of the compiled fuzzy law converge to the same K from both sides
    eq = np.array(lin.equilibrium.x)
    g = spec.to_array()
    for i in range(4):
        for h in (1e-5, -1e-5):
            dx = np.zeros(4)
            dx[i] = h
            du = (control_law(2, *(eq + dx), 1.0, 0.0, g, PA, DOM)[0]
                  - control_law(2, *eq, 1.0, 0.0, g, PA, DOM)[0]) / h
            assert du == pytest.approx(lin.K[i], rel=1e-3, abs=1e-3)
    # the pd-pd law with the frozen zero-error gains has the same linearization
    frozen = linearize(paper_preset("pd-pd"), gains_override=lin.gains)
    np.testing.assert_allclose(frozen.K, lin.K, rtol=1e-12)


def test_flr_slopes_drop_out_symbolically() -> None:
    import sympy as sp

    sm = symbolic_model()
    x1, x2, _, _ = sm.x
    e1, e2 = sm.x1d - x1, sm.x1d_dot - x2
    f_kp = sp.Function("dkp1")(e1, e2)
    kp1 = sm.gains[0]
    u = sm.u_cascade.subs(kp1, kp1 + f_kp)
    sub = sm.equilibrium_subs()
    k1 = sp.simplify(u.diff(x1).subs(sub).subs(sm.x1d, sm.x1e).doit())
    expected = sm.u_cascade.subs(kp1, kp1 + f_kp).diff(x1)
    assert not k1.has(sp.Derivative)  # the slope terms multiply e1 = 0
    assert expected.has(sp.Derivative)


def test_zoh_map_matches_control_c2d_and_ode() -> None:
    import control

    lin = linearize(paper_preset("pd-pd"))
    zoh = discretize(lin, "zoh")
    sysd = control.c2d(control.ss(np.array(lin.A), np.array(lin.B)[:, None], np.eye(4), 0), 0.05, "zoh")
    np.testing.assert_allclose(zoh.Phi, sysd.A, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(zoh.Gamma, sysd.B[:, 0], rtol=1e-10, atol=1e-14)
    # against the nonlinear plant over one period with the torque held (tight ODE)
    spec = paper_preset("pd-pd")
    g = spec.to_array()
    eq = np.array(lin.equilibrium.x)

    def period(x0):
        u = control_law(1, *x0, 1.0, 0.0, g, PA, DOM)[0]
        sol = solve_ivp(lambda t, x: plant_rhs(*x, u, 0.0, 0.0, PA), (0, 0.05), x0,
                        rtol=1e-12, atol=1e-14, method="DOP853")
        return sol.y[:, -1]

    m_num = numeric_jacobian(period, eq, h=1e-5)
    np.testing.assert_allclose(zoh.M, m_num, atol=1e-5)
    assert zoh.spectral_radius == pytest.approx(max(abs(z) for z in zoh.eigs))
    np.testing.assert_allclose([cmath_exp(z * 0.05) for z in zoh.continuous_equivalent], zoh.eigs,
                               rtol=1e-12)


def cmath_exp(z: complex) -> complex:
    import cmath

    return cmath.exp(z)


@pytest.mark.parametrize("name", ["pd-pd", "fuzzy-fuzzy", "single-pd"])
def test_discrete_maps_match_kernel_simulation(name: str) -> None:
    spec = paper_preset(name)
    lin = linearize(spec)
    eps = 1e-6
    x0 = np.array(lin.equilibrium.x)[None] + eps * np.vstack([np.eye(4), -np.eye(4)])
    for integ, method in (("euler", "euler"), ("rk4", "rk4")):
        m = discretize(lin, method).M
        cfg = SimConfig(duration=0.25, integrator=integ)
        res = simulate_batch([spec] * 8, x0=x0, reference=HOLD, record=True, config=cfg, parallel=False)
        for n in (1, 5):
            xs = res.states[:, 10 * n, :]
            m_sim = ((xs[:4] - xs[4:]) / (2 * eps)).T
            np.testing.assert_allclose(m_sim, np.linalg.matrix_power(m, n), atol=1e-6 * n)


def test_euler_map_is_power_of_euler_step() -> None:
    lin = linearize(paper_preset("pd-pd"))
    phi, gam = period_matrices(np.array(lin.A), np.array(lin.B), "euler")
    s = np.eye(4) + 0.005 * np.array(lin.A)
    np.testing.assert_allclose(phi, np.linalg.matrix_power(s, 10), rtol=1e-13)
    np.testing.assert_allclose(gam, sum(np.linalg.matrix_power(s, i) for i in range(10)) @ (0.005 * np.array(lin.B)),
                               rtol=1e-12)
    # open loop: the flexible mode grows under forward Euler, |1 + lambda dt| ~ 1.0048
    lam = np.linalg.eigvals(np.array(lin.A))
    flex = lam[np.argmax(np.abs(lam.imag))]
    assert flex.real < 0 and abs(1 + 0.005 * flex) == pytest.approx(1.0048, abs=1e-4)


def test_fuzzy_corners() -> None:
    spec = paper_preset("fuzzy-fuzzy")
    corners = fuzzy_corners(spec)
    assert len(corners) == 16 and sum(c.paper_worst for c in corners) == 1
    worst = next(c for c in corners if c.paper_worst)
    np.testing.assert_allclose(worst.gains, worst_case_gains(spec))
    direct = discretize(linearize(paper_preset("pd-pd"), gains_override=worst.gains), "euler")
    assert worst.spectral_radius_euler == pytest.approx(direct.spectral_radius, rel=1e-12)
    assert len(fuzzy_corners(paper_preset("fuzzy-pd"))) == 4
    assert fuzzy_corners(paper_preset("pd-pd")) == ()


# ----------------------------------------------------------------- fast batch check


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_spectral_radius_batch_matches_per_spec(name: str, method: str) -> None:
    rng = np.random.default_rng(7)
    base = paper_preset("fuzzy-fuzzy").to_array()
    gains = np.tile(base, (6, 1))
    gains[:, :4] *= rng.uniform(0.5, 1.5, (6, 4))
    gains[:, 4:12] *= rng.uniform(0.2, 2.0, (6, 8))
    gains[:, 12:] *= rng.uniform(0.5, 1.5, (6, 2))
    rho = spectral_radius_batch(name, gains, set_point=0.7, method=method)
    for b in range(6):
        spec = ControllerSpec.from_flat(name, dict(zip(GAIN_FIELDS, gains[b].tolist(), strict=True)))
        ref = discretize(linearize(spec, set_point=0.7), method).spectral_radius
        assert rho[b] == pytest.approx(ref, rel=1e-9)


def test_effective_gains_batch_matches_compiled_flr() -> None:
    g = paper_preset("fuzzy-fuzzy").to_array()
    eff = effective_gains_batch("fuzzy-fuzzy", g)[0]
    lin = linearize(paper_preset("fuzzy-fuzzy"))
    np.testing.assert_allclose(eff, lin.gains, rtol=1e-14)


def test_batch_stability_agrees_with_simulation() -> None:
    rng = np.random.default_rng(3)
    n = 24
    gains = np.tile(paper_preset("pd-pd").to_array(), (n, 1))
    gains[:, :4] = rng.uniform([0, 0, 0, 0], [150, 30, 150, 30], (n, 4))
    rho = spectral_radius_batch("pd-pd", gains)
    eq = np.array(equilibrium(paper_preset("pd-pd")).x)
    res = simulate_batch("pd-pd", gains, x0=eq + [1e-6, 0, 0, 0], reference=HOLD, parallel=False)
    dev = np.max(np.abs(res.final_state - eq), axis=1)
    dev[res.diverged] = np.inf
    for b in range(n):
        if rho[b] < 0.99:
            assert dev[b] < 1e-8
        elif rho[b] > 1.01:
            assert dev[b] > 1e-5  # grew tenfold from 1e-6
    assert (rho < 1).any() and (rho > 1).any()


def test_is_stable_batch_and_validation() -> None:
    g = np.stack([paper_preset("pd-pd").to_array(), paper_preset("pd-pd").with_flat(kd2=2.0).to_array()])
    rho = spectral_radius_batch("pd-pd", g)
    assert rho.shape == (2,)
    np.testing.assert_array_equal(is_stable_batch("pd-pd", g), [True, False])
    assert not is_stable_batch("pd-pd", g[:1], margin=1 - rho[0] + 1e-9)[0]
    assert is_stable_batch("pd-pd", g[:1], margin=1 - rho[0] - 1e-9)[0]
    assert spectral_radius_batch("pd-pd", g[0]).shape == (1,)
    with pytest.raises(ParameterError):
        spectral_radius_batch("pd-pd", np.zeros((3, 13)))
    with pytest.raises(ParameterError):
        spectral_radius_batch("pd-pd", np.full((1, 14), np.nan))
    with pytest.raises(ConfigError):
        spectral_radius_batch("pd-pd", g, method="tustin")
    with pytest.raises(ConfigError):
        spectral_radius_batch("nope", g)
    with pytest.raises(ParameterError):
        is_stable_batch("pd-pd", g, margin=1.5)
    single = np.zeros((1, 14))
    assert np.isinf(spectral_radius_batch("single-pd", single)[0])


# ----------------------------------------------------------------- ROA


def test_region_of_attraction(tmp_path) -> None:
    rois = []
    for name in ("pd-pd", "fuzzy-fuzzy"):
        for axes in (("x1", "x2"), ("x1", "x3")):
            roa = region_of_attraction(paper_preset(name), axes=axes, n=(9, 7), parallel=False)
            assert roa.converged.shape == (9, 7) and roa.values[0].shape == (9,)
            assert roa.converged.all()  # the paper's gains: the whole default box converges
            rois.append(roa)
    unstable = region_of_attraction(paper_preset("pd-pd").with_flat(kd2=2.0), n=5, parallel=False)
    assert not unstable.converged.any()
    fig_path = tmp_path / "roa.png"
    plot_regions(rois, fig_path)
    assert fig_path.stat().st_size > 1000
    rois[0].plot(tmp_path / "one.png")
    json.dumps(rois[0].to_dict(), allow_nan=False)
    roa = rois[1]
    i, j = 2, 3
    x0 = np.array(roa.base_state)
    x0[0], x0[2] = roa.values[0][i], roa.values[1][j]
    res = simulate_batch(paper_preset("pd-pd"), x0=x0, reference=HOLD, parallel=False)
    assert roa.final_error[i, j] == pytest.approx(np.max(np.abs(res.final_state[0] - roa.equilibrium)))
    with pytest.raises(ConfigError):
        region_of_attraction(paper_preset("pd-pd"), axes=("x1", "x1"))
    with pytest.raises(ParameterError):
        region_of_attraction(paper_preset("pd-pd"), n=1)


def test_region_of_attraction_partly_converged_grid_point_by_point() -> None:
    """A grid with both outcomes (2 s episodes): every cell equals its own simulation."""
    from flexjoint import SimConfig, simulate

    cfg = SimConfig(duration=2.0)
    spec = paper_preset("pd-pd")
    roa = region_of_attraction(spec, axes=("x1", "x2"), ranges=((-3.0, 3.0), (-10.0, 10.0)), n=(7, 5),
                               config=cfg, parallel=False)
    assert 0.1 < roa.converged.mean() < 0.9  # both outcomes present: orientation matters
    x_eq = roa.equilibrium
    for i in range(7):
        for j in range(5):
            x0 = np.array(roa.base_state)
            x0[0], x0[1] = roa.values[0][i], roa.values[1][j]
            traj = simulate(spec, x0=x0, reference=HOLD, config=cfg)
            err = np.max(np.abs(traj.states[-1] - x_eq))
            assert roa.final_error[i, j] == pytest.approx(err, rel=1e-12, abs=1e-15)
            assert roa.converged[i, j] == (err < roa.tol)


# ----------------------------------------------------------------- report / JSON


@pytest.mark.parametrize("name", ["fuzzy-fuzzy", "pd-pd", "single-pd"])
def test_analyze_report_and_json(name: str) -> None:
    rep = analyze(paper_preset(name))
    js = analyze_to_json(rep)
    assert tuple(js)[: len(JSON_KEYS)] == JSON_KEYS  # the contract's keys, then extras
    assert set(js) - set(JSON_KEYS) == set(EXTRA_JSON_KEYS)
    text = json.dumps(js, allow_nan=False)
    back = json.loads(text)
    assert back["tf_den"][0] == 1.0
    assert all(len(p) == 2 for p in back["poles"])
    json.dumps(rep.to_dict(), allow_nan=False)
    summary = rep.summary()
    assert "spectral radius" in summary and "Transfer function" in summary
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.controller = "x"  # type: ignore[misc]
    if name == "single-pd":
        assert js["paper_jacobian_eigs"] is None and js["theorem1_conditions"] is None
        assert js["spectral_radius_euler"] > 1
    else:
        assert set(js["theorem1_conditions"]) == set(THEOREM1_NAMES)
        assert js["spectral_radius_euler"] < 1 and js["spectral_radius_zoh"] < 1
        np.testing.assert_allclose(sorted(p[0] for p in js["paper_jacobian_eigs_fuzzy_worst"]),
                                   [-14.3933333333, -14.3933333333, -3.476, -3.476])
        assert "e3' = e4" in summary
        assert js["violated_assumption"] == ASSUMPTION_NOTE
        # the consequence in numbers: the true e3' row couples the link errors in
        assert js["true_e3_row"][3] == 1.0 and any(abs(v) > 1e-3 for v in js["true_e3_row"][:2])
        assert js["true_error_jacobian_eigs"] != js["paper_jacobian_eigs"]
        zoh = np.array([complex(*z) for z in js["continuous_equivalent_zoh"]])
        np.testing.assert_allclose(np.sort_complex(np.exp(zoh * 0.05)),
                                   np.sort_complex(rep.zoh.eigs), atol=1e-12)
        assert set(js["theorem1_conditions_fuzzy_worst"]) == set(THEOREM1_NAMES)


EXTRA_JSON_KEYS = (
    "controller", "set_point", "L", "theorem1_conditions_fuzzy_worst", "violated_assumption",
    "true_e3_row", "true_error_jacobian_eigs", "continuous_equivalent_zoh",
    "continuous_equivalent_euler", "simulator_map", "spectral_radius_simulator", "locally_stable",
    "locally_stable_simulator", "locally_stable_zoh", "stability_verdict", "notes", "margins_zoh",
)


def test_analyze_command_json_equals_the_api(capsys, tmp_path) -> None:
    """``flexjoint analyze --json`` with --gains/--plant/--set-point/--bounds is analyze()."""
    from flexjoint import PlantParams, load_gains
    from flexjoint.cli import main

    gains = tmp_path / "g.toml"
    gains.write_text(paper_preset("fuzzy-fuzzy").to_toml(), encoding="utf-8")
    plant = tmp_path / "p.toml"
    plant.write_text("I_m = 0.35\nk = 90.0\n", encoding="utf-8")
    argv = ["analyze", "--controller", "fuzzy-fuzzy", "--gains", str(gains), "--plant", str(plant),
            "--set-point", "0.5", "--bounds", "0.1", "0", "0.2", "0", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    rep = analyze(load_gains(gains, "fuzzy-fuzzy"), plant=PlantParams(I_m=0.35, k=90.0),
                  set_point=0.5, L=(0.1, 0.0, 0.2, 0.0))
    assert out == json.loads(json.dumps(analyze_to_json(rep)))
    assert out["L"] == [0.1, 0.0, 0.2, 0.0] and out["set_point"] == 0.5
    default = analyze(paper_preset("fuzzy-fuzzy"))
    assert out["spectral_radius_euler"] != default.spectral_radius_euler  # the plant file counted
    # Theorem 1 bounds enter the conditions: large L breaks them
    assert main(["analyze", "--bounds", "1e3", "1e3", "1e3", "1e3", "--json"]) == 0
    big = json.loads(capsys.readouterr().out)
    assert not all(big["theorem1_conditions"].values())
    assert all(json.loads(json.dumps(analyze_to_json(default)))["theorem1_conditions"].values())


def test_analyze_command_text_form(capsys) -> None:
    from flexjoint.cli import main

    assert main(["analyze", "--controller", "pd-pd"]) == 0
    text = capsys.readouterr().out
    rep = analyze(paper_preset("pd-pd"))
    assert text.strip() == rep.summary().strip()
    for needle in ("Transfer function", "Theorem 1", "Violated assumption", "spectral radius",
                   f"{rep.spectral_radius_euler:.6f}"):
        assert needle in text


def test_analyze_validation() -> None:
    with pytest.raises(ParameterError):
        analyze(paper_preset("pd-pd"), L=(1, 2))
    with pytest.raises(ConfigError):
        analyze("pd-pd")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        analyze_to_json({})  # type: ignore[arg-type]


# ---------------------------------------------------------------- python-control: to_ss, step_response
from flexjoint.analysis import step_response  # noqa: E402

SS_CONTROLLERS = ("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "single-pd")


@pytest.mark.parametrize("name", SS_CONTROLLERS)
def test_reference_and_disturbance_gains_against_finite_differences(name: str) -> None:
    """K_ref = ∂u/∂x1d and B_d = ∂f/∂d against central differences of the compiled functions."""
    spec = paper_preset(name)
    lin = linearize(spec)
    x, r = np.array(lin.equilibrium.x), lin.equilibrium.set_point
    p = PA
    dom = DOM
    g = spec.to_array()
    h = 1e-6

    def law(x1d: float) -> float:
        return float(control_law(spec.mode, *x, x1d, 0.0, g, p, dom)[0])

    assert lin.K_ref == pytest.approx((law(r + h) - law(r - h)) / (2 * h), rel=1e-6)
    for j in range(2):
        d = np.zeros(2)
        d[j] = h
        fd = (np.array(plant_rhs(*x, lin.equilibrium.u, *d, p)) - np.array(plant_rhs(*x, lin.equilibrium.u, *-d, p)))
        np.testing.assert_allclose(lin.B_d[:, j], fd / (2 * h), atol=1e-8)


@pytest.mark.parametrize("name", SS_CONTROLLERS)
def test_to_ss_matrices_and_names(name: str) -> None:
    import control

    lin = linearize(paper_preset(name))
    cont = lin.to_ss()
    assert isinstance(cont, control.StateSpace) and cont.dt == 0
    np.testing.assert_array_equal(cont.A, lin.A_cl)
    np.testing.assert_array_equal(cont.B[:, 0], np.array(lin.B) * lin.K_ref)
    np.testing.assert_array_equal(cont.C[4], lin.K)
    assert cont.input_labels == ["x1d", "d1", "d2"] and cont.output_labels == ["x1", "x2", "x3", "x4", "u"]
    assert cont.state_labels == ["x1", "x2", "x3", "x4"]
    opened = lin.to_ss(loop="open")
    np.testing.assert_array_equal(opened.A, lin.A)
    assert opened.input_labels == ["u", "d1", "d2"]
    for method in ("zoh", "euler", "rk4"):
        dm = discretize(lin, method)
        sys_d = lin.to_ss(method)
        assert sys_d.dt == 0.05
        np.testing.assert_allclose(sys_d.A, dm.M, rtol=0, atol=1e-12 * max(1.0, np.abs(dm.M).max()))
        np.testing.assert_allclose(np.sort_complex(control.poles(sys_d)), np.sort_complex(np.array(dm.eigs)),
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(lin.to_ss(method, loop="open").A, dm.Phi)
    with pytest.raises(ConfigError, match="discretization"):
        lin.to_ss("tustin")
    with pytest.raises(ConfigError, match="loop"):
        lin.to_ss(loop="half")


@pytest.mark.parametrize("name", ("pd-pd", "fuzzy-fuzzy", "pd-fuzzy"))
@pytest.mark.parametrize("method", (None, "zoh", "euler", "rk4"))
def test_step_response_equals_python_controls(name: str, method: str | None) -> None:
    import control

    spec = paper_preset(name)
    mine = step_response(spec, 4.0, method=method)
    theirs = control.step_response(linearize(spec).to_ss(method), mine.time, input_indices=0)
    np.testing.assert_allclose(mine.outputs, np.squeeze(theirs.outputs), rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(mine.states, np.squeeze(theirs.states), rtol=1e-8, atol=1e-9)
    assert mine.output_labels == ["x1", "x2", "x3", "x4", "u"]
    assert mine.outputs[0, -1] == pytest.approx(1.0, abs=1e-3)  # the cascades track without offset


def test_step_response_times() -> None:
    spec = paper_preset("pd-pd")
    lin = linearize(spec)
    r = lin.step_response([0.0, 0.013, 0.1, 0.5])  # uneven continuous times
    ref = lin.step_response(0.5).outputs[:, [0, 20, 100]]  # dt grid: 0, 0.1, 0.5 s
    np.testing.assert_allclose(r.outputs[:, [0, 2, 3]], ref, rtol=1e-10, atol=1e-12)
    assert lin.step_response(None, "euler").time[-1] == pytest.approx(10.0)
    with pytest.raises(ParameterError, match="whole numbers"):
        lin.step_response([0.0, 0.07], "euler")
    with pytest.raises(ParameterError, match="increasing"):
        lin.step_response([0.1, 0.0])


@pytest.mark.parametrize("name", ("pd-pd", "fuzzy-fuzzy"))
def test_sampled_step_response_matches_the_simulator_for_a_small_step(name: str) -> None:
    """The Euler map's step response against the nonlinear simulator: a 1e-4 rad step at rest."""
    from flexjoint import simulate

    spec = paper_preset(name)
    lin = linearize(spec, set_point=1.0)
    delta = 1e-4
    traj = simulate(spec, x0=np.array(lin.equilibrium.x), reference=Reference("step", 1.0 + delta,
                    switch_time=math.inf), config=SimConfig(duration=4.0))
    resp = step_response(spec, 4.0, set_point=1.0, method="euler")
    sampled = traj.states[:: traj.config.steps_per_control][: resp.time.size]
    deviation = (sampled - np.array(lin.equilibrium.x)) / delta
    scale = np.abs(resp.states).max(axis=1)
    np.testing.assert_allclose(deviation.T, resp.states[:, : sampled.shape[0]], atol=2e-3 * scale.max())
    np.testing.assert_allclose((traj.u - lin.equilibrium.u) / delta, resp.outputs[4, : traj.u.size],
                               atol=2e-3 * np.abs(resp.outputs[4]).max())


# --------------------------------------------------------------------------- numbers the docs quote
# Each test computes a figure docs/stability.md quotes and checks that the page quotes it as computed.

STABILITY_MD = (Path(__file__).resolve().parents[1] / "docs" / "stability.md").read_text(encoding="utf-8")


def _quoted(text: str) -> None:
    assert text in STABILITY_MD, f"docs/stability.md does not quote {text!r}"


def _m(value: float, fmt: str) -> str:
    """A number as the docs print it (Unicode minus sign)."""
    return format(value, fmt).replace("-", "−")


def _box_sample(n: int = 100_000) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.array([0.0, 0.0, 0.0, 0.0]) + rng.random((n, 4)) * np.array([150.0, 30.0, 150.0, 30.0])


def test_doc_box_fractions() -> None:
    x = _box_sample()
    g = np.zeros((x.shape[0], len(GAIN_FIELDS)))
    g[:, :4] = x
    euler = spectral_radius_batch("pd-pd", g, method="euler") < 1
    zoh = spectral_radius_batch("pd-pd", g, method="zoh") < 1
    both = is_stable_batch("pd-pd", g)
    np.testing.assert_array_equal(both, euler & zoh)
    # continuous loop: eigenvalues of A + B K (A, B from the plant, K of the law, at x1* = 1)
    fns = equilibrium_jacobian_functions()
    a = fns.A(1.0, *PA).reshape(4, 4)
    b = fns.B(1.0, *PA).reshape(4)
    k = fns.K_cascade(1.0, x[:, 0], x[:, 1], x[:, 2], x[:, 3], *PA)
    cont = np.max(np.linalg.eigvals(a[None] + b[None, :, None] * k[:, None, :]).real, axis=-1) < 0
    delta2 = P.mu + x[:, 3] - P.I_m * x[:, 1] > 0
    assert not np.any(cont & ~delta2)  # Δ2 > 0 is necessary ...
    gf = g.copy()
    gf[:, 4:12] = paper_preset("fuzzy-fuzzy").to_array()[4:12]
    ff_euler = spectral_radius_batch("fuzzy-fuzzy", gf, method="euler") < 1
    ff_both = is_stable_batch("fuzzy-fuzzy", gf)

    def pct(mask: np.ndarray) -> str:
        return f"{100 * mask.mean():.1f} %"

    _quoted(f"| true continuous loop stable | {pct(cont)} |")
    _quoted(f"| ZOH sampled-data loop stable (Tc = 0.05 s) | {pct(zoh)} |")
    _quoted(f"| simulated Euler loop stable | {pct(euler)} (fuzzy-fuzzy with the paper's bounds: {pct(ff_euler)}) |")
    _quoted(f"| {pct(both)} (fuzzy-fuzzy: {pct(ff_both)}) |")
    _quoted(f"| Euler stable, ZOH unstable | {pct(euler & ~zoh)} |")
    _quoted(f"| ZOH stable, Euler unstable | {pct(zoh & ~euler)} |")
    # ... and not sufficient
    _quoted(f"{pct(delta2)} have `Δ2 > 0`,\n{pct(cont)} are stable, and {pct(delta2 & ~cont)} have `Δ2 > 0`")
    assert (delta2 & ~cont).mean() > 0.01


def test_doc_hurwitz_determinants() -> None:
    import sympy as sp

    il, im, k, kp, mu, kp1, kd1, kp2, kd2 = sp.symbols("I_l I_m k kprime mu kp1 kd1 kp2 kd2", positive=True)
    a4, a3 = il * im, il * (mu + kd2)
    a2 = il * (k + kp2) + im * kp
    a1 = il * (k + kp2) * kd1 + (mu + kd2) * kp
    a0 = il * (k + kp2) * kp1
    d2 = sp.expand(a3 * a2 - a4 * a1)
    assert sp.expand(d2 - il**2 * (k + kp2) * (mu + kd2 - im * kd1)) == 0
    assert sp.diff(d2, kp) == 0  # the set point cancels from Δ2 ...
    d3 = sp.expand(a1 * d2 - a3**2 * a0)
    assert sp.simplify(sp.diff(d3, kp)) != 0  # ... but not from Δ3
    # D_g is the characteristic polynomial of the true loop: compare with its eigenvalues
    rng = np.random.default_rng(3)
    for _ in range(4):
        gains = dict(zip(("kp1", "kd1", "kp2", "kd2"), rng.uniform([10, 1, 10, 1], [150, 30, 150, 30]), strict=True))
        x1s = float(rng.uniform(-1.5, 1.5))
        lin = linearize(paper_preset("pd-pd").with_flat(**gains), set_point=x1s)
        kpr = P.k - P.mgl * math.sin(x1s)
        subs = {il: P.I_l, im: P.I_m, k: P.k, kp: kpr, mu: P.mu, kp1: gains["kp1"], kd1: gains["kd1"],
                kp2: gains["kp2"], kd2: gains["kd2"]}
        coeffs = np.array([float(c.subs(subs)) for c in (a4, a3, a2, a1, a0)])
        np.testing.assert_allclose(coeffs / coeffs[0], np.real(np.poly(lin.eigs)), rtol=1e-9)
        hurwitz = float(d2.subs(subs)) > 0 and float(d3.subs(subs)) > 0
        assert hurwitz == (lin.max_real_eig < 0)
    _quoted("`Δ2 = I_l² (k+kp2)(mu + kd2 − I_m kd1)`")


def test_doc_reference_gains_of_the_linear_model() -> None:
    # k_r = ∂u/∂x1d and k_v = ∂u/∂x1d' by central differences of the compiled law at g = 0
    spec = paper_preset("pd-pd")
    p0 = PlantParams(g=0.0)
    x = np.array([0.3, -0.2, 0.1, 0.4])
    h = 1e-6
    k_r = (control(x, 1 + h, 0.0, spec, p0).u - control(x, 1 - h, 0.0, spec, p0).u) / (2 * h)
    k_v = (control(x, 1.0, h, spec, p0).u - control(x, 1.0, -h, spec, p0).u) / (2 * h)
    np.testing.assert_allclose(k_r, P.I_l * spec.kp1 * (1 + spec.kp2 / P.k), rtol=1e-8)
    np.testing.assert_allclose(k_v, P.I_l * spec.kd1 * (1 + spec.kp2 / P.k), rtol=1e-8)
    _quoted("`k_r = ∂u/∂x1d = I_l kp1 (1 + kp2/k)`")
    _quoted("`k_v = ∂u/∂x1d' = I_l kd1 (1 + kp2/k)`")


def test_doc_simulator_step_is_not_the_tf_step() -> None:
    import control as ct

    spec = paper_preset("pd-pd")
    sys_ = ct.tf(transfer_function(spec).num_step, transfer_function(spec).den)

    def gap(plant: PlantParams | None, integrator: str) -> tuple[float, float]:
        tr = simulate(spec, plant=plant, config=SimConfig(integrator=integrator))
        _, y = ct.step_response(sys_, T=tr.t)
        err = np.abs(tr.states[:, 0] - y)
        return float(err[::10].max()), float(err.max())

    at_tn, grid = gap(None, "euler")
    sampling_only, _ = gap(PlantParams(g=0.0), "exact")
    _quoted(f"by up to {at_tn:.3f} rad at the control instants ({grid:.3f} rad\non the 5 ms grid)")
    _quoted(f"difference is still {sampling_only:.3f} rad")


def test_doc_sampling_does_not_fold_the_slow_pair() -> None:
    lin = linearize(paper_preset("pd-pd"))
    zoh = discretize(lin, "zoh")
    images = np.exp(0.05 * np.array(lin.eigs))
    slow = images[np.argmin(np.abs(np.array(lin.eigs).imag))]
    assert abs(slow.imag) > 0.04  # the image of the slow pair stays complex ...
    assert max(abs(z.imag) for z in lin.eigs) * 0.05 < math.pi  # ... nothing aliases
    real_z = sorted(z.real for z in zoh.eigs if abs(z.imag) < 1e-12)
    assert len(real_z) == 2  # ... yet M has two real eigenvalues: it is not exp(Tc (A + BK))
    assert np.min(np.abs(np.subtract.outer(np.array(zoh.eigs), images))) > 0.05
    slow_lam = next(z for z in lin.eigs if abs(z.imag) < 2 and z.imag > 0)
    _quoted(f"`e^{{λ Tc}} = {slow.real:.4f} ± {abs(slow.imag):.4f}j`")
    _quoted(f"`|Im λ| Tc = {abs(slow_lam.imag) * 0.05:.3f} rad`")
    fast = images[np.argmax(np.abs(np.array(lin.eigs).imag))]
    _quoted(f"`{fast.real:.4f} ± {abs(fast.imag):.4f}j`")


def test_doc_rigid_mode_sign_of_sin() -> None:
    spec = paper_preset("pd-pd")

    def open_loop(x1s: float) -> np.ndarray:
        return np.linalg.eigvals(np.array(linearize(spec, set_point=x1s).A))

    for x1s in (0.3, 1.0, 2.5):  # sin x1* > 0: one real eigenvalue > 0
        assert np.max(open_loop(x1s).real) > 0.1
    for x1s in (-0.5, -math.pi / 2, -2.5):  # sin x1* < 0: all decay
        assert np.max(open_loop(x1s).real) < 0
    at0 = open_loop(0.0)
    assert abs(np.max(at0.real)) < 1e-9  # marginal
    rigid = min((z for z in open_loop(-0.5) if z.imag > 0), key=lambda z: abs(z))
    hang = min((z for z in open_loop(-math.pi / 2) if z.imag > 0), key=lambda z: abs(z))
    slow0 = min(at0.real[np.abs(at0.imag) < 1e-9])
    _quoted(f"(eigenvalues `0` and `{_m(slow0, '.6f')}`)")
    _quoted(f"(`{_m(rigid.real, '.6f')} ± {rigid.imag:.6f}j` and `{_m(hang.real, '.6f')} ± {hang.imag:.6f}j`)")


def test_doc_worst_case_theorem1_values() -> None:
    pj = paper_jacobian(paper_preset("pd-pd"), fuzzy_worst=True)
    _, _, kp2, kd2 = pj.gains
    _quoted(f"its worst case (`{(P.mu + kd2) / P.I_m:.3f}` and `{(P.k + kp2) / P.I_m:.2f}`)")


def test_doc_which_map_is_larger_and_the_edge_example() -> None:
    rho = {n: (analyze(paper_preset(n), corners=False).spectral_radius_euler,
               analyze(paper_preset(n), corners=False).spectral_radius_zoh)
           for n in ("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")}
    assert all(e > z for n, (e, z) in rho.items() if n != "pd-fuzzy")
    e, z = rho["pd-fuzzy"]
    assert z > e
    _quoted(f"({z:.6f} against {e:.6f})")
    edge = paper_preset("pd-pd").with_flat(kp1=30.19, kd1=1.107, kp2=142.34, kd2=11.46)
    rep = analyze(edge, corners=False)
    assert rep.locally_stable_simulator and not rep.locally_stable_zoh and not rep.locally_stable
    _quoted(f"has Euler ρ {rep.spectral_radius_euler:.3f} (it passes a 0.05 margin) and ZOH ρ "
            f"{rep.spectral_radius_zoh:.3f}")
    assert rep.spectral_radius_euler < 0.95
    js = analyze_to_json(rep)
    assert js["locally_stable"] is False and js["locally_stable_simulator"] is True
    assert "NOT stable" in js["stability_verdict"] and "verdict: NOT stable" in rep.summary()


def test_doc_single_pd_on_both_maps() -> None:
    from scipy.optimize import minimize

    def rho(v: np.ndarray, method: str) -> float:
        g = np.zeros(len(GAIN_FIELDS))
        g[12:14] = v
        return float(spectral_radius_batch("single-pd", g, method=method)[0])

    best = {}
    for method, start in (("euler", (137.5, 3.3)), ("zoh", (134.75, 3.65))):
        res = minimize(rho, start, args=(method,), method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-11, "maxiter": 2000})
        best[method] = res
    _quoted(f"the smallest spectral radius is {best['euler'].fun:.4f}, at\n`kp = {best['euler'].x[0]:.2f}, "
            f"kd = {best['euler'].x[1]:.2f}`")
    _quoted(f"with the smallest spectral radius {best['zoh'].fun:.4f} at\n`kp = {best['zoh'].x[0]:.2f}, "
            f"kd = {best['zoh'].x[1]:.2f}`")
    rng = np.random.default_rng(0)
    g = np.zeros((20_000, len(GAIN_FIELDS)))
    g[:, 12] = rng.random(20_000) * 150
    g[:, 13] = rng.random(20_000) * 30
    zoh = spectral_radius_batch("single-pd", g, method="zoh")
    assert not np.any(spectral_radius_batch("single-pd", g[zoh < 1], method="euler") < 1)
    _quoted(f"Under the exact zero-order hold, {100 * np.mean(zoh < 1):.1f} % of the box is locally stable (20 000")
    # the best pair, simulated exactly: converges from a small perturbation, not from the step at rest
    spec = ControllerSpec("single-pd", kp=float(best["zoh"].x[0]), kd=float(best["zoh"].x[1]))
    x_eq = np.array(equilibrium(spec).x)
    cfg = SimConfig(integrator="exact", duration=60.0)
    near = simulate(spec, reference=HOLD, x0=x_eq + np.array([1e-3, 0, 0, 0]), config=cfg)
    dev = np.abs(near.states - x_eq).max(axis=1)
    assert not near.diverged and dev[-1] < 0.2 * dev[0] and dev.max() > 10 * dev[0]  # transient growth
    step = simulate(spec, config=SimConfig(integrator="exact"))
    assert np.abs(step.states[:, 0]).max() > 1000
    _quoted(f"(ρ^200 = {best['zoh'].fun ** 200:.2f} over a 10 s episode)")


def test_batched_expm_equals_scipy() -> None:
    import scipy.linalg

    from flexjoint.analysis.fast import _expm_batch

    rng = np.random.default_rng(2)
    m = rng.normal(size=(40, 5, 5)) * rng.uniform(0.01, 3.0, size=(40, 1, 1))
    ref = np.array([scipy.linalg.expm(v) for v in m])
    np.testing.assert_allclose(_expm_batch(m), ref, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(_expm_batch(np.zeros((2, 3, 3))), np.broadcast_to(np.eye(3), (2, 3, 3)))
