"""Linear analysis of the baselines and loop margins, against independent computations.

* linearizations: feedback linearization's continuous closed loop has exactly the chosen
  poles; its gain equals SymPy's gradient of the law; the LQR's ZOH map has the eigenvalues
  python-control's ``dlqr`` reports; every gain matches finite differences of the kernel law;
* the batch stability check against one-by-one maps built here from finite differences
  of the compiled law (``law_output``), the plant Jacobian typed from its equations and
  ``expm`` / repeated Euler steps, also with a mismatched model (equilibrium by ``brentq``),
  and against simulation (a perturbation decays or grows as the spectral radius says);
* margins against python-control on an independently built loop, and against their
  meaning: scaling the gain by a gain margin puts a closed-loop pole on the unit circle.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexjoint import ConfigError, PlantParams, Reference, SimConfig, paper_preset, simulate
from flexjoint.analysis import (
    JSON_KEYS,
    BaselineReport,
    analyze,
    analyze_to_json,
    discretize,
    family_is_stable_batch,
    family_spectral_radius_batch,
    linearize,
    linearize_baseline,
    loop_margins,
    spectral_radius_batch,
)
from flexjoint.baselines import (
    BASELINES,
    CompositeSpec,
    FeedbackLinearizationSpec,
    LQRSpec,
    default_spec,
    law_output,
    lqr_design,
)
from flexjoint.cli import main

OTHER = PlantParams(g=9.81, m=1.4, l=0.35, I_l=0.8, I_m=0.37, k=120.0, mu=0.25)


def hand_jacobians(x1: float, p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0, 1, 0, 0], [p.mgl / p.I_l * math.sin(x1) - p.k / p.I_l, 0, p.k / p.I_l, 0],
                  [0, 0, 0, 1], [p.k / p.I_m, 0, -p.k / p.I_m, -p.mu / p.I_m]], dtype=float)
    return a, np.array([0, 0, 0, 1 / p.I_m])


def hand_map(a, b, method, tc=0.05, dt=0.005):
    import scipy.linalg

    if method == "zoh":
        e = scipy.linalg.expm(np.block([[a, b[:, None]], [np.zeros((1, 5))]]) * tc)
        return e[:4, :4], e[:4, 4]
    step = np.eye(4) + dt * a
    phi = np.linalg.matrix_power(step, round(tc / dt))
    gam = sum(np.linalg.matrix_power(step, i) for i in range(round(tc / dt))) @ (dt * b)
    return phi, gam


def fd_gain(spec, x, r, model, h=1e-6):
    k = np.empty(4)
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        k[i] = (law_output(spec, x + dx, r, model, set_point=r)[0]
                - law_output(spec, x - dx, r, model, set_point=r)[0]) / (2 * h)
    return k


def hand_rho(spec, plant, r, method, model=None):
    """Spectral radius built one by one: equilibrium by brentq, gains by central differences."""
    import scipy.optimize

    model = model or plant

    def rest(x1):
        return np.array([x1, 0.0, x1 + plant.mgl * math.cos(x1) / plant.k, 0.0])

    def h(x1):
        return law_output(spec, rest(x1), r, model, set_point=r)[0] - plant.mgl * math.cos(x1)

    x1e = r if model == plant else scipy.optimize.brentq(h, r - 0.5, r + 0.5, xtol=1e-14)
    a, b = hand_jacobians(x1e, plant)
    phi, gam = hand_map(a, b, method)
    k = fd_gain(spec, rest(x1e), r, model)
    return float(np.max(np.abs(np.linalg.eigvals(phi + np.outer(gam, k))))), x1e


# ------------------------------------------------------------------ linearizations


def test_feedback_linearization_places_the_continuous_poles_exactly():
    spec = FeedbackLinearizationSpec(omega1=5.0, zeta1=0.6, omega2=9.0, zeta2=1.3)
    for r in (1.0, -0.3):
        lin = linearize_baseline(spec, OTHER, r)
        np.testing.assert_allclose(np.sort_complex(np.array(lin.eigs)), np.sort_complex(np.array(spec.poles)),
                                   rtol=1e-8)
        assert lin.fd_error["K"] < 1e-5 * np.max(np.abs(lin.K))
        assert lin.equilibrium.residual < 1e-12
    # The sampled loops do not: the hold makes them differ from exp(p Tc).
    zoh = discretize(linearize_baseline(spec, OTHER, 1.0), "zoh")
    assert np.max(np.abs(np.sort_complex(np.array(zoh.eigs))
                         - np.sort_complex(np.exp(np.array(spec.poles) * 0.05)))) > 1e-2


def test_feedback_linearization_gain_is_sympys_gradient():
    import sympy as sp

    x = sp.symbols("x1:5")
    p = OTHER
    a, kl = p.mgl / p.I_l, p.k / p.I_l
    spec = FeedbackLinearizationSpec(omega1=6.0, zeta1=0.7, omega2=8.0, zeta2=0.9)
    c = np.polymul([1, 2 * 0.7 * 6.0, 36.0], [1, 2 * 0.9 * 8.0, 64.0])[::-1]  # c0..c4
    f = [x[1], -a * sp.cos(x[0]) - kl * (x[0] - x[2]), x[3],
         (p.k / p.I_m) * (x[0] - x[2]) - (p.mu / p.I_m) * x[3]]
    y = [x[0]]
    for _ in range(4):
        y.append(sum(sp.diff(y[-1], xi) * fi for xi, fi in zip(x, f, strict=True)))
    r = 0.7
    u = (c[0] * (r - y[0]) - sum(c[i] * y[i] for i in (1, 2, 3)) - y[4]) * p.I_l * p.I_m / p.k
    lin = linearize_baseline(spec, p, r)
    at = dict(zip(x, lin.equilibrium.x.tolist(), strict=True))
    grad = np.array([float(sp.diff(u, xi).subs(at)) for xi in x])
    np.testing.assert_allclose(lin.K, grad, rtol=1e-10, atol=1e-9)
    assert lin.K_ref == pytest.approx(c[0] * p.I_l * p.I_m / p.k, rel=1e-12)


def test_lqr_linearization_is_the_design():
    spec = LQRSpec(log10_q1=3.5, log10_q2=1.0)
    lin = linearize_baseline(spec, OTHER, 0.4)
    design = lqr_design(spec, OTHER, 0.4, 0.05)
    np.testing.assert_array_equal(lin.K, -design.K)
    assert lin.fd_error["K"] < 1e-6 and lin.fd_error["K_complex_step"] < 1e-10
    zoh = discretize(lin, "zoh")
    np.testing.assert_allclose(np.sort_complex(np.array(zoh.eigs)), np.sort_complex(design.eigs), rtol=1e-9)


def test_composite_gain_closed_form_matches_finite_differences():
    spec = CompositeSpec(kp_s=40.0, kd_s=7.0, kv=3.0)
    lin = linearize_baseline(spec, OTHER, -0.5)
    np.testing.assert_allclose(lin.K, fd_gain(spec, np.array(lin.equilibrium.x), -0.5, OTHER), rtol=1e-6)
    assert lin.fd_error["K_complex_step"] < 1e-12


def test_mismatched_model_moves_the_equilibrium():
    spec = LQRSpec()
    lin = linearize_baseline(spec, PlantParams(), 1.0, model=OTHER)
    x1e = float(lin.equilibrium.x[0])
    assert abs(x1e - 1.0) > 1e-4
    assert lin.equilibrium.residual < 1e-10
    _, x1_ref = hand_rho(spec, PlantParams(), 1.0, "zoh", model=OTHER)
    assert x1e == pytest.approx(x1_ref, abs=1e-12)


# ------------------------------------------------------------------ batch stability check


@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_batch_spectral_radius_equals_maps_built_one_by_one(name, method):
    rng = np.random.default_rng(2)
    base = default_spec(name)
    rows = []
    for _ in range(4):
        vals = {k: v * rng.uniform(0.7, 1.3) for k, v in base.flat().items()}
        if name == "lqr":
            vals["log10_r"] = rng.uniform(-0.5, 0.5)
        rows.append(base.with_flat(**vals))
    rho = family_spectral_radius_batch(name, np.stack([s.to_array() for s in rows]), OTHER, 0.6, method)
    for s, value in zip(rows, rho, strict=True):
        assert value == pytest.approx(hand_rho(s, OTHER, 0.6, method)[0], rel=1e-6)
    # a mismatched model, and true plants in a batch
    rho_m = family_spectral_radius_batch(name, rows[0].to_array(), [PlantParams(), OTHER], 0.6, method,
                                         model=OTHER)
    assert rho_m[0] == pytest.approx(hand_rho(rows[0], PlantParams(), 0.6, method, model=OTHER)[0], rel=1e-6)
    assert rho_m[1] == pytest.approx(rho[0], rel=1e-12)


def test_batch_check_delegates_for_the_papers_controllers():
    g = np.stack([paper_preset("pd-pd").to_array(), paper_preset("fuzzy-fuzzy").to_array()])
    np.testing.assert_array_equal(family_spectral_radius_batch("pd-pd", g), spectral_radius_batch("pd-pd", g))
    both = family_spectral_radius_batch("pd-pd", g[0], [PlantParams(), OTHER])
    assert both[1] == spectral_radius_batch("pd-pd", g[0], OTHER)[0]
    with pytest.raises(ConfigError, match="model"):
        family_spectral_radius_batch("pd-pd", g, model=OTHER)
    # and spectral_radius_batch itself passes a baseline on
    np.testing.assert_array_equal(spectral_radius_batch("lqr", LQRSpec().to_array()),
                                  family_spectral_radius_batch("lqr", LQRSpec().to_array()))
    assert family_is_stable_batch("composite", CompositeSpec().to_array())[0]


def test_batch_check_agrees_with_simulation():
    stable = CompositeSpec(kp_s=16.0, kd_s=6.0, kv=4.0)
    unstable = CompositeSpec(kp_s=16.0, kd_s=6.0, kv=2.0)
    rho = family_spectral_radius_batch("composite", np.stack([stable.to_array(), unstable.to_array()]))
    assert rho[0] < 0.9 < 1.0 < rho[1]
    p = PlantParams()
    x_eq = np.array([1.0, 0.0, 1.0 + p.mgl * math.cos(1.0) / p.k, 0.0])
    ref = Reference("step", switch_time=math.inf)
    for spec, grows in ((stable, False), (unstable, True)):
        traj = simulate(spec, reference=ref, x0=x_eq + [1e-4, 0, 0, 0], config=SimConfig(duration=6.0))
        final = float(np.max(np.abs(traj.states[-1] - x_eq)))
        assert (final > 1e-3) == grows, (spec, final)


# ------------------------------------------------------------------ margins


@pytest.mark.parametrize("spec", [paper_preset("pd-pd"), *(default_spec(n) for n in BASELINES)],
                         ids=lambda s: s.name)
def test_margins_against_python_control_and_their_meaning(spec):
    import control

    m = loop_margins(spec)
    lin = linearize(spec) if spec.name == "pd-pd" else linearize_baseline(spec)
    a, b = hand_jacobians(1.0, PlantParams())
    phi, gam = hand_map(a, b, "zoh")
    k = np.array(lin.K)
    loop = control.ss(phi, gam[:, None], -k[None, :], 0, 0.05)
    _, pm, _, _, wgc, _ = control.stability_margins(loop)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert m.gain_crossover == pytest.approx(wgc, rel=1e-6)
    lz = complex(np.asarray(loop(np.exp(1j * wgc * 0.05))).reshape(-1)[0])
    assert abs(lz) == pytest.approx(1.0, rel=1e-6)
    # phase margin = 180° + arg L at the gain crossover, i.e. arg(−L)
    assert math.degrees(np.angle(-lz)) == pytest.approx(m.phase_margin_deg, abs=1e-6)

    def rho(c):
        return float(np.max(np.abs(np.linalg.eigvals(phi + c * np.outer(gam, k)))))

    assert rho(1.0) == pytest.approx(m.closed_loop_spectral_radius, rel=1e-9) and rho(1.0) < 1
    # the gain can move between the lower and upper margins, and no further
    for gm in (m.upper_gain_margin, m.lower_gain_margin):
        if 0 < gm < math.inf:
            assert rho(gm) == pytest.approx(1.0, abs=1e-6)
    assert rho(0.999 * m.upper_gain_margin) < 1 < rho(1.001 * m.upper_gain_margin)
    assert rho(1.001 * m.lower_gain_margin) < 1
    assert m.gain_margin in (m.upper_gain_margin, m.lower_gain_margin)
    assert m.open_loop_unstable == 1  # gravity at x1 = 1 rad: the rigid mode is unstable open loop
    json.dumps(m.to_dict(), allow_nan=False)


def test_upper_gain_margin_at_the_nyquist_frequency():
    """pd-pd's upper gain margin is at z = -1, which python-control 0.10 does not report."""
    import control

    m = loop_margins(paper_preset("pd-pd"))
    assert m.phase_crossover == pytest.approx(math.pi / 0.05)
    lin = linearize(paper_preset("pd-pd"))
    a, b = hand_jacobians(1.0, PlantParams())
    phi, gam = hand_map(a, b, "zoh")
    l_minus1 = float(np.real(-np.array(lin.K) @ np.linalg.solve(-np.eye(4) - phi, gam)))
    assert m.upper_gain_margin == pytest.approx(-1.0 / l_minus1, rel=1e-9)
    loop = control.ss(phi, gam[:, None], -np.array(lin.K)[None, :], 0, 0.05)
    assert not np.any(np.isclose(np.atleast_1d(control.stability_margins(loop, returnall=True)[0]),
                                 m.upper_gain_margin, rtol=1e-6))


# ------------------------------------------------------------------ the report and the command line


@pytest.mark.parametrize("name", BASELINES)
def test_analyze_report_and_command(name, capsys):
    rep = analyze(default_spec(name))
    assert isinstance(rep, BaselineReport)
    js = analyze_to_json(rep)
    assert tuple(js)[: len(JSON_KEYS)] == JSON_KEYS
    assert js["paper_jacobian_eigs"] is None and js["theorem1_conditions"] is None
    assert js["spectral_radius_euler"] == rep.euler.spectral_radius
    # X1/X1d of the linearized loop: unit DC gain (no steady-state error at the set point)
    assert js["tf_num"][-1] / js["tf_den"][-1] == pytest.approx(1.0, rel=1e-9)
    json.dumps(rep.to_dict(), allow_nan=False)
    assert "Margins" in rep.summary()
    assert main(["analyze", "--controller", name, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["spectral_radius_zoh"] == pytest.approx(js["spectral_radius_zoh"], rel=1e-12)
    assert out["margins_zoh"]["phase_margin_deg"] == pytest.approx(rep.margins.phase_margin_deg, rel=1e-9)
    assert main(["analyze", "--controller", name, "--bounds", "1", "0", "0", "0"]) == 2
    assert "bounds" in capsys.readouterr().err


def test_pd_pd_analysis_reports_its_margins():
    rep = analyze(paper_preset("pd-pd"))
    js = analyze_to_json(rep)
    assert js["margins_zoh"] == loop_margins(paper_preset("pd-pd")).to_dict()
