"""Tests of flexjoint.analysis.certificate: every certificate against an independent computation.

Independent references: SymPy (multi-affinity), the per-spec ``linearize``/``discretize``
(matrices), multilinear interpolation and random interior points (the vertex argument),
generalized eigenvalues from SciPy (the NumPy re-verification), brute-force products of
vertex maps and matrix exponentials (switching sequences), plain NumPy loops of the
compiled plant and law with adversarial gains (region of attraction), the batch kernel
(simulated region of attraction, the FLR-aware region) and dense sampling of the
regulators (their output ranges).
"""

from __future__ import annotations

import itertools
import json
import math
import sys

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import paper_preset
from flexjoint.analysis import discretize, linearize, spectral_radius_batch
from flexjoint.analysis._lmi import (
    common_lyapunov,
    multilinear_weights,
    necessary_condition,
    parameter_dependent_lyapunov,
    switching_lower_bound,
)
from flexjoint.analysis.certificate import (
    certificate_markdown,
    certificate_section,
    certify,
    certify_batch,
    certify_local,
    compare_region,
    family_matrices,
    flr_output_range,
    gain_box,
    multiaffine_degrees,
    tuner_constraint,
)
from flexjoint.controllers import GAIN_FIELDS, control_law, fuzzy_domain_array
from flexjoint.errors import ConfigError
from flexjoint.plant import PlantParams, plant_rhs

P = PlantParams()
PA = P.to_array()
DOM = fuzzy_domain_array()
FF = paper_preset("fuzzy-fuzzy")
#: The paper's bounds with wider kd ranges: some vertex unstable, the zero-error loop stable.
WIDE = FF.with_flat(flr1_kd_l=5.0, flr1_kd_u=-5.0, flr2_kd_l=4.0, flr2_kd_u=-4.0)


@pytest.fixture(scope="module")
def cert_ff():
    return certify(FF, discretization=("continuous", "euler"), parameter_dependent=False)


def euler_period(x, gains, x1d=1.0, steps=10, dt=0.005):
    """One control period of the simulated loop with frozen gains (plain loop of the compiled functions)."""
    g = np.zeros(len(GAIN_FIELDS))
    g[:4] = gains
    u = control_law(1, x[0], x[1], x[2], x[3], x1d, 0.0, g, PA, DOM)[0]
    for _ in range(steps):
        x = x + dt * np.array(plant_rhs(x[0], x[1], x[2], x[3], u, 0.0, 0.0, PA))
    return x


# ----------------------------------------------------------------- multi-affine structure


def test_closed_loop_matrix_is_multiaffine_in_the_gains_sympy() -> None:
    import sympy as sp

    from flexjoint.analysis._symbolic import symbolic_model

    sm = symbolic_model()
    sub = sm.equilibrium_subs()
    a = sm.f.jacobian(list(sm.x)).subs(sub)
    b = sm.f.diff(sm.u).subs(sub)
    k = sp.Matrix([[sm.u_cascade.diff(v).subs(sub).subs(sm.x1d, sm.x1e) for v in sm.x]])
    a_cl = a + b * k
    gains = sm.gains
    assert not any(e.has(g) for e in (*a, *b) for g in gains)  # plant part free of gains
    for entry in a_cl:
        for g in gains:
            assert sp.simplify(sp.diff(entry, g, 2)) == 0  # degree <= 1 in each gain
    kp1, _, kp2, _ = gains
    # ... but not affine: the kp1·kp2 product of x3d survives
    assert any(sp.simplify(sp.diff(entry, kp1, kp2)) != 0 for entry in a_cl)
    degrees = multiaffine_degrees()
    assert all(d <= 1 for key, row in degrees.items() if key != "A,B" for d in row.values())
    assert max(degrees["K1"].values()) == 1 and set(degrees["A,B"].values()) == {0}


def test_family_matrices_equal_linearize_and_discretize() -> None:
    rng = np.random.default_rng(3)
    for _ in range(4):
        gains = rng.uniform([20, 3, 80, 3], [100, 20, 150, 20])
        lin = linearize(FF, P, 1.0, gains_override=tuple(gains))
        np.testing.assert_allclose(family_matrices(gains, discretization="continuous"), lin.A_cl, rtol=1e-12,
                                   atol=1e-9)
        for d in ("zoh", "euler", "rk4"):
            np.testing.assert_allclose(family_matrices(gains, discretization=d), discretize(lin, d).M, rtol=1e-10,
                                       atol=1e-12)


@pytest.mark.parametrize("disc", ["continuous", "zoh", "euler"])
def test_matrix_inside_box_is_multilinear_interpolation_of_vertices(disc: str) -> None:
    box = gain_box(FF)
    verts = family_matrices(box.vertices, discretization=disc)
    lo, hi = np.array(box.lower), np.array(box.upper)
    u = np.random.default_rng(4).random((50, 4))
    inside = family_matrices(lo + u * (hi - lo), discretization=disc)
    # gain_box orders vertices by itertools.product over (l, u): map each to its (0/1) corner bits
    bits = [tuple(int(v == h) for v, h in zip(vx, hi, strict=True)) for vx in box.vertices]
    order = [bits.index(b) for b in itertools.product((0, 1), repeat=4)]
    w = multilinear_weights(u)
    np.testing.assert_allclose(np.einsum("bv,vij->bij", w, verts[order]), inside, rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------- the quadratic certificate


def test_paper_preset_certified_and_reverified(cert_ff) -> None:
    box = cert_ff.box
    assert len(box.labels) == 16
    for disc in ("continuous", "euler"):
        r = cert_ff[disc]
        assert r.certified and r.decay_rate is not None and r.decay_rate > 0 and r.reason == ""
        Pm = r.P
        assert np.all(np.linalg.eigvals(Pm).real > 0)
        mats = family_matrices(box.vertices, discretization=disc)
        for lab, m in zip(box.labels, mats, strict=True):
            if disc == "euler":
                # generalized eigenvalues of (Mᵀ P M, P): the squared P-norm of M
                lam = scipy.linalg.eigh(m.T @ Pm @ m, Pm, eigvals_only=True)
                assert math.sqrt(lam.max()) == pytest.approx(r.vertex_rates[lab], rel=1e-8)
                assert np.all(np.linalg.eigvals(r.contraction**2 * Pm - m.T @ Pm @ m).real > -1e-8)
            else:
                lam = scipy.linalg.eigh(m.T @ Pm + Pm @ m, Pm, eigvals_only=True)
                assert -0.5 * lam.max() == pytest.approx(r.vertex_rates[lab], rel=1e-8)
        assert r.binding_vertex in r.binding_vertices
        assert r.grid is not None and r.grid.covered and r.grid.centres_verified
    eul = cert_ff["euler"]
    assert eul.decay_rate == pytest.approx(-math.log(eul.contraction) / 0.05)
    assert eul.max_vertex_spectral_radius <= eul.switching_bound <= eul.contraction
    assert cert_ff["continuous"].max_vertex_spectral_radius is None


@pytest.mark.parametrize("disc", ["continuous", "euler"])
def test_vertex_solution_holds_at_random_interior_points(cert_ff, disc: str) -> None:
    r = cert_ff[disc]
    box = cert_ff.box
    lo, hi = np.array(box.lower), np.array(box.upper)
    g = lo + np.random.default_rng(5).random((3000, 4)) * (hi - lo)
    mats = family_matrices(g, discretization=disc)
    Pm = r.P
    if disc == "euler":
        lhs = np.swapaxes(mats, 1, 2) @ Pm @ mats - r.contraction**2 * Pm
    else:
        lhs = np.swapaxes(mats, 1, 2) @ Pm + Pm @ mats + 2 * r.decay_rate * Pm
    worst = np.max(np.linalg.eigvalsh(lhs), axis=1)
    assert np.all(worst <= 1e-7 * np.max(np.linalg.eigvalsh(Pm)))


def test_certified_contraction_bounds_every_switching_product(cert_ff) -> None:
    r = cert_ff["euler"]
    mats = family_matrices(cert_ff.box.vertices, discretization="euler")
    best = 0.0
    for k in (1, 2, 3):
        for seq in itertools.product(range(len(mats)), repeat=k):
            prod = np.eye(4)
            for i in seq:
                prod = mats[i] @ prod
            best = max(best, float(np.max(np.abs(np.linalg.eigvals(prod)))) ** (1 / k))
    assert best == pytest.approx(r.switching_bound, rel=1e-12)
    assert best <= r.contraction


def test_random_gain_sequences_contract_in_the_certificate_norm(cert_ff) -> None:
    r = cert_ff["euler"]
    box = cert_ff.box
    lo, hi = np.array(box.lower), np.array(box.upper)
    rng = np.random.default_rng(6)
    x = rng.normal(size=(200, 4))
    v0 = np.einsum("bi,ij,bj->b", x, r.P, x)
    for n in range(60):  # the regulators may jump anywhere in the box every period
        g = np.where(rng.random((200, 4)) < 0.5, lo, hi) if n % 2 else lo + rng.random((200, 4)) * (hi - lo)
        v_prev = np.einsum("bi,ij,bj->b", x, r.P, x)
        x = np.einsum("bij,bj->bi", family_matrices(g, discretization="euler"), x)
        v = np.einsum("bi,ij,bj->b", x, r.P, x)
        assert np.all(v <= r.contraction**2 * v_prev * (1 + 1e-9))
    assert np.all(v <= r.contraction ** (2 * 60) * v0 * (1 + 1e-6))


def test_unstable_vertex_rejects_the_family() -> None:
    cert = certify(WIDE, discretization=("zoh", "euler"), parameter_dependent=False)
    for disc in ("zoh", "euler"):
        r = cert[disc]
        assert not r.certified and r.decay_rate is None and "spectral radius" in r.reason
        # the largest vertex spectral radius, independently from the fast batch check
        g = np.repeat(WIDE.with_controller("pd-pd").to_array()[None], len(cert.box.labels), axis=0)
        g[:, :4] = cert.box.vertices
        rho = spectral_radius_batch("pd-pd", g, method=disc)
        assert r.max_vertex_spectral_radius == pytest.approx(float(rho.max()), rel=1e-10) and rho.max() >= 1


def test_pd_pd_box_is_one_point() -> None:
    cert = certify(paper_preset("pd-pd"), discretization="zoh", parameter_dependent=False)
    r = cert["zoh"]
    assert cert.box.labels == ("----",) and r.certified
    lin = linearize(paper_preset("pd-pd"))
    rho = discretize(lin, "zoh").spectral_radius
    assert rho <= r.contraction < rho + 1e-3


# ----------------------------------------------------------------- brute force on small families


@pytest.mark.parametrize("a", [0.4, 0.55, 0.6, 0.605, 0.63, 0.7, 0.95])
def test_discrete_pair_rejected_exactly_when_a_switching_sequence_diverges(a: float) -> None:
    # both matrices have spectral radius a < 1; the product A1 A2 has a² (3 + √5)/2
    mats = np.array([a * np.array([[1.0, 1.0], [0.0, 1.0]]), a * np.array([[1.0, 0.0], [1.0, 1.0]])])
    diverges = False
    for k in range(1, 7):  # brute force over every switching sequence up to length 6
        for seq in itertools.product((0, 1), repeat=k):
            prod = np.eye(2)
            for i in seq:
                prod = mats[i] @ prod
            diverges |= bool(np.max(np.abs(np.linalg.eigvals(prod))) >= 1)
    sol = common_lyapunov(mats, "discrete")
    assert sol.found == (not diverges)
    if sol.found:
        bound, seq = switching_lower_bound(mats, 4)
        assert bound <= sol.rate < bound + 1e-3  # the quadratic certificate is tight here
    else:
        x = np.array([1.0, 1.0])
        for _ in range(60):
            x = mats[1] @ (mats[0] @ x)
        assert np.linalg.norm(x) > 1.0  # the sequence (A1, A2) repeated grows


@pytest.mark.parametrize("c", [0.1, 1.0, 2.0])
def test_continuous_pair_against_brute_force_switching(c: float) -> None:
    mats = np.array([[[-c, 1.0], [-2.0, -c]], [[-c, 2.0], [-1.0, -c]]])
    # largest exponent of periodic switching with dwell times t1, t2 (every pair on a grid)
    t = np.linspace(0.05, 3.0, 40)
    e0 = scipy.linalg.expm(mats[0][None] * t[:, None, None])
    e1 = scipy.linalg.expm(mats[1][None] * t[:, None, None])
    prod = e1[None, :] @ e0[:, None]
    rho = np.max(np.abs(np.linalg.eigvals(prod)), axis=-1)
    growth = float(np.max(np.log(rho) / (t[:, None] + t[None, :])))
    sol = common_lyapunov(mats, "continuous")
    if growth >= 0:
        assert not sol.found
    else:
        assert sol.found and -sol.rate >= growth - 1e-9  # a certified rate never beats a trajectory


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.sampled_from([2, 3]), nv=st.sampled_from([2, 3]))
def test_random_families_certified_implies_no_divergent_product(seed: int, n: int, nv: int) -> None:
    rng = np.random.default_rng(seed)
    mats = rng.normal(size=(nv, n, n))
    mats *= rng.uniform(0.5, 1.1) / np.max(np.abs(np.linalg.eigvals(mats)))
    sol = common_lyapunov(mats, "discrete", tol=1e-3)
    bound, _ = switching_lower_bound(mats, 4)
    if np.max(np.abs(np.linalg.eigvals(mats))) >= 1 or bound >= 1:
        assert not sol.found
    if sol.found:
        assert bound <= sol.rate + 1e-9
        assert necessary_condition(mats, sol.rate * (1 + 1e-9))  # the cheap test never rejects a certified family
        x = rng.normal(size=(50, n))
        for _ in range(30):  # random switching: V decreases by rate² every step
            v = np.einsum("bi,ij,bj->b", x, sol.P, x)
            x = np.einsum("bij,bj->bi", mats[rng.integers(nv, size=50)], x)
            assert np.all(np.einsum("bi,ij,bj->b", x, sol.P, x) <= sol.rate**2 * v * (1 + 1e-9))
        pd = parameter_dependent_lyapunov(mats, tol=1e-3, candidates=(sol.P,))
        assert pd.found and bound <= pd.rate <= sol.rate + 1e-6


def test_parameter_dependent_function_certifies_where_no_common_quadratic_exists() -> None:
    # a pair (found by random search) without a common quadratic Lyapunov function that a
    # parameter-dependent one certifies; V(x, current vertex) must fall along any switching
    rng = np.random.default_rng(11)
    mats = np.array([[[0.87, 0.31], [-0.25, -0.12]], [[-0.31, -1.8], [0.06, -0.68]]])
    bound, _ = switching_lower_bound(mats, 6)
    assert bound < 1 and not common_lyapunov(mats, "discrete").found
    pd = parameter_dependent_lyapunov(mats)
    assert pd.found and bound <= pd.rate < 1
    x = rng.normal(size=(100, 2))
    i = rng.integers(2, size=100)
    for _ in range(40):
        v = np.einsum("bi,bij,bj->b", x, pd.P[i], x)
        x = np.einsum("bij,bj->bi", mats[i], x)
        i = rng.integers(2, size=100)
        assert np.all(np.einsum("bi,bij,bj->b", x, pd.P[i], x) <= pd.rate**2 * v * (1 + 1e-9))


# ----------------------------------------------------------------- regions of attraction


def test_region_estimate_contracts_under_adversarial_gains() -> None:
    cert = certify(FF, discretization="euler", parameter_dependent=False, grid=False)
    r = cert["euler"]
    reg = r.region
    assert reg is not None and reg.level > 0 and reg.contraction < 1
    L = np.linalg.cholesky(reg.P)
    rng = np.random.default_rng(8)
    box = cert.box
    lo, hi = np.array(box.lower), np.array(box.upper)
    for trial in range(300):
        y = rng.normal(size=4)
        y /= np.linalg.norm(y)
        s0 = reg.level * (0.999 if trial % 2 else rng.uniform(0.05, 1.0))
        x = reg.equilibrium + np.linalg.solve(L.T, y) * s0
        assert reg.contains(x)
        s_prev = s0
        for n in range(3):  # the gains jump every period: a vertex, or anywhere in the box
            g = box.vertices[rng.integers(16)] if (trial + n) % 2 else lo + rng.random(4) * (hi - lo)
            x = euler_period(x, g)
            d = x - reg.equilibrium
            s = math.sqrt(d @ reg.P @ d)
            assert s <= reg.contraction * s_prev * (1 + 1e-9)
            s_prev = s


def test_region_estimate_inside_simulated_region() -> None:
    spec = paper_preset("pd-pd")
    reg = certify(spec, discretization="euler", grid=False)["euler"].region
    cmp = compare_region(spec, reg, n=21)
    assert cmp.inside > 0 and cmp.sound and 0 < cmp.captured <= 1
    assert cmp.to_dict()["sound"] is True


def test_flr_output_range_matches_dense_sampling() -> None:
    from flexjoint.fuzzy import flr

    rng = np.random.default_rng(9)
    for half_e, half_de in ((0.3, 0.8), (1.7, 3.0), (5.0, 9.0)):
        bounds = np.array([rng.uniform(0.1, 20), rng.uniform(-20, -0.1), rng.uniform(0.1, 5), rng.uniform(-5, -0.1)])
        r = flr_output_range(bounds, half_e, half_de)
        e, de = np.meshgrid(np.linspace(-half_e, half_e, 121), np.linspace(-half_de, half_de, 121))
        dkp, dkd = flr(e.ravel(), de.ravel(), (bounds[0], bounds[1]), (bounds[2], bounds[3]))
        assert r[0] <= dkp.min() + 1e-12 and dkp.max() <= r[1] + 1e-12
        assert r[2] <= dkd.min() + 1e-12 and dkd.max() <= r[3] + 1e-12
        np.testing.assert_allclose([dkp.min(), dkp.max(), dkd.min(), dkd.max()], r, atol=1e-9)


def test_local_certificate_where_the_bound_box_fails() -> None:
    from flexjoint.references import Reference
    from flexjoint.simulate import simulate_batch

    assert not certify(WIDE, discretization="euler", parameter_dependent=False, grid=False)["euler"].certified
    loc = certify_local(WIDE, scales=(0.5, 0.125, 1 / 32))
    assert loc.certified and loc.region is not None and loc.scale is not None and loc.scale < 1
    reg = loc.region
    # random initial states inside the region, simulated with the actual regulators
    rng = np.random.default_rng(10)
    L = np.linalg.cholesky(reg.P)
    y = rng.normal(size=(64, 4))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x0 = reg.equilibrium + np.linalg.solve(L.T, (y * rng.uniform(0.2, 0.999, (64, 1)) * reg.level).T).T
    assert np.all(reg.contains(x0))
    ref = Reference(kind="step", amplitude=1.0, switch_time=1e12)
    res = simulate_batch(WIDE, x0=x0, reference=ref, record=True)
    assert not res.diverged.any()
    assert np.max(np.abs(res.final_state - reg.equilibrium), axis=1).max() < 1e-3
    # inside the region the regulators' gains stay in the box the certificate used
    base = np.array([WIDE.kp1, WIDE.kd1, WIDE.kp2, WIDE.kd2])
    for b in range(0, 64, 8):
        tr = res.trajectory(b)
        gains = base + np.stack([tr.dkp1, tr.dkd1, tr.dkp2, tr.dkd2], axis=-1)
        assert np.all(gains >= np.array(loc.lower) - 1e-9) and np.all(gains <= np.array(loc.upper) + 1e-9)


# ----------------------------------------------------------------- batch, tuner, report, errors


def test_certify_batch_agrees_with_certify() -> None:
    rng = np.random.default_rng(12)
    base = FF.to_array()
    rows = []
    for _ in range(5):
        g = base.copy()
        g[4:12] = [rng.uniform(0.1, 8), rng.uniform(-8, -0.1), rng.uniform(0.1, 2), rng.uniform(-2, -0.1)] * 2
        rows.append(g)
    rows = np.array(rows)
    res = certify_batch("fuzzy-fuzzy", rows, discretization="euler")
    for b, g in enumerate(rows):
        spec = FF.with_flat(**dict(zip(GAIN_FIELDS[4:12], g[4:12], strict=True)))
        assert res.certified[b] == certify(spec, discretization="euler", parameter_dependent=False, region=False,
                                           grid=False)["euler"].certified
    masked = certify_batch("fuzzy-fuzzy", rows, discretization="euler", mask=np.arange(5) < 2)
    assert not masked.certified[2:].any() and (masked.certified[:2] == res.certified[:2]).all()


def test_safe_tuner_with_certificate_runs_only_certified_boxes() -> None:
    from flexjoint.tuning import flr_space, make_tuner

    space = flr_space("fuzzy-fuzzy", {"kp1": FF.kp1, "kd1": FF.kd1, "kp2": FF.kp2, "kd2": FF.kd2})
    tuner = make_tuner("safe-bo", space, 0, 20, {"certificate": "euler", "n_init": 3})
    assert tuner.options["certificate"] == "euler"
    for _ in range(4):
        params = tuner.ask()
        spec = FF.with_flat(**params)
        assert certify(spec, discretization="euler", parameter_dependent=False, region=False,
                       grid=False)["euler"].certified
        tuner.tell(params, 5.0)
    plain = make_tuner("safe-bo", space, 0, 20, {})
    assert "certificate" not in plain.options  # stored options unchanged for studies without it
    with pytest.raises(ConfigError, match="certificate option"):
        make_tuner("safe-bo", space, 0, 20, {"certificate": 3})
    with pytest.raises(ConfigError, match="unknown discretization"):
        tuner_constraint("exact", "fuzzy-fuzzy")


def test_certificate_section_markdown_and_json() -> None:
    from flexjoint.cli import strict_json

    section = certificate_section({"published": {"pd-pd": paper_preset("pd-pd")}}, controllers=("pd-pd",),
                                  compare=False)
    assert certificate_markdown(section.data) == section.markdown
    assert "### Stability certificate" in section.markdown and "| paper, published values | pd-pd | euler |" in \
        section.markdown
    data = json.loads(strict_json(section.data))
    assert data["sets"]["published"]["pd-pd"]["certificate"]["euler"]["certified"] is True


def test_certificate_section_without_solver_says_what_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    section = certificate_section({"published": {"pd-pd": paper_preset("pd-pd")}}, controllers=("pd-pd",))
    assert section.data["available"] is False
    assert "Not computed" in section.markdown and "flexjoint[certify]" in section.markdown


def test_bad_input() -> None:
    with pytest.raises(ConfigError, match="single-pd"):
        certify(paper_preset("single-pd"))
    with pytest.raises(ConfigError, match="unknown discretization"):
        certify(FF, discretization="exact")
    with pytest.raises(ConfigError, match="unknown solver"):
        certify(FF, discretization="euler", solver="mosek")
    with pytest.raises(ConfigError, match="parameter_dependent"):
        certify(FF, discretization="euler", parameter_dependent="sometimes")


def test_missing_solver_stack_names_the_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    with pytest.raises(ConfigError, match=r"pip install 'flexjoint\[certify\]'"):
        certify(FF, discretization="euler")


def test_cli_certify(capsys, monkeypatch) -> None:
    from flexjoint.analysis import JSON_KEYS
    from flexjoint.cli import main

    assert main(["analyze", "--controller", "fuzzy-fuzzy", "--certify", "--discretization", "continuous",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(JSON_KEYS) <= set(out)
    c = out["certificate"]["continuous"]
    assert list(out["certificate"]) == ["continuous"]
    assert {"certified", "decay_rate", "max_vertex_spectral_radius", "binding_vertex", "method", "solver"} <= set(c)
    assert c["certified"] is True and c["max_vertex_spectral_radius"] is None and "multi-affine" in c["method"]
    assert main(["analyze", "--discretization", "zoh"]) == 2
    assert "add --certify" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    assert main(["analyze", "--controller", "fuzzy-fuzzy", "--certify"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'flexjoint[certify]'" in err
