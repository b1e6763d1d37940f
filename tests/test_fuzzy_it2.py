"""Interval type-2 fuzzy regulators: memberships, type reduction, whole regulators, figure.

Independent computations used here:

* ``ref_grades`` / ``ref_regulator``: a plain-Python regulator (lists and floats) written
  from the definition in ``docs/type2.md``: triangles in physical units, all 25 rules,
  rule tables typed again below, Karnik–Mendel by enumerating every switch point of the
  25 unmerged rules sorted by consequent, Nie–Tan by its formula.
* PyIT2FLS (``pyit2fls.KM_algorithm``, ``pyit2fls.NT_algorithm``) for the type reduction.
* Enumeration of every vertex of the weight box for small rule counts (the extremes of a
  linear-fractional function over a box lie at vertices), which checks the switch-point
  theorem that both the reference and the engine rely on.
"""

from __future__ import annotations

import itertools
import math
import re

import numba
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from flexjoint.errors import ConfigError, ParameterError
from flexjoint.fuzzy import DE_DOMAIN, E_DOMAIN, flr, flr_scalar, membership
from flexjoint.fuzzy_it2 import (
    DEFAULT_BLUR,
    DEFAULT_HEIGHT,
    DEFAULT_TYPE_REDUCTION,
    TR_KM,
    TR_NT,
    TYPE_REDUCTIONS,
    Footprint,
    _flr_it2_general,
    check_blur,
    check_height,
    check_type_reduction,
    flr_it2,
    flr_it2_interval,
    flr_it2_interval_scalar,
    flr_it2_scalar,
    km_centroid,
    membership_it2,
    nt_centroid,
    rule_firing_it2,
    type_reduction_code,
)

PI = math.pi
SETTINGS = settings(max_examples=150, deadline=None)
NAMES = ["NB", "NS", "ZE", "PS", "PB"]
# The paper's rule tables, typed again (rows: term of e, columns: term of de).
TABLE_KP = [row.split() for row in (
    "NB NB NS NS ZE", "NB NS NS ZE PS", "NS NS ZE PS PS", "NS ZE PS PS PB", "ZE PS PS PB PB")]
TABLE_KD = [row.split() for row in (
    "PB PB PS PS ZE", "PB PS PS ZE NS", "PS PS ZE NS NS", "PS ZE NS NS NB", "ZE NS NS NB NB")]
PAPER_FLR1 = ((15.27, -11.61), (0.1, -3.228))


# ---------------------------------------------------------------------------------------------
# Plain-Python reference
# ---------------------------------------------------------------------------------------------


def ref_grades(x: float, lo: float, hi: float, beta: float, h: float) -> tuple[list[float], list[float]]:
    """(lower, upper) grades of the five IT2 terms, straight from the definition (physical units)."""
    x = min(hi, max(lo, x))
    s = (hi - lo) / 4
    upper = [max(0.0, 1.0 - abs(x - (lo + j * s)) / (s * (1.0 + beta))) for j in range(5)]
    lower = [h * max(0.0, 1.0 - abs(x - (lo + j * s)) / (s * (1.0 - beta))) for j in range(5)]
    return lower, upper


def ref_km(rules: list[tuple[float, float, float]]) -> tuple[float, float]:
    """Karnik–Mendel end points of (consequent, lower, upper) rules: every switch point, direct sums."""
    rules = sorted(rules)
    n = len(rules)
    left, right = math.inf, -math.inf
    for k in range(n + 1):
        wl = [r[2] if m < k else r[1] for m, r in enumerate(rules)]  # upper on the k smallest
        wr = [r[1] if m < k else r[2] for m, r in enumerate(rules)]  # lower on the k smallest
        if sum(wl) > 0:
            left = min(left, sum(w * r[0] for w, r in zip(wl, rules, strict=True)) / sum(wl))
        if sum(wr) > 0:
            right = max(right, sum(w * r[0] for w, r in zip(wr, rules, strict=True)) / sum(wr))
    return left, right


def ref_regulator(e, de, kpb, kdb, beta=(0.25, 0.25), height=(0.75, 0.75), edom=E_DOMAIN, ddom=DE_DOMAIN):
    """Return {"km": (Δkp, Δkd), "nt": (Δkp, Δkd), "kp_interval": (l, r), "kd_interval": (l, r)}."""
    le, ue = ref_grades(e, *edom, beta[0], height[0])
    ld, ud = ref_grades(de, *ddom, beta[1], height[1])
    out: dict[str, tuple[float, float]] = {}
    for key, table, (lo, up) in (("kp", TABLE_KP, kpb), ("kd", TABLE_KD, kdb)):
        rules = []
        for i in range(5):
            for j in range(5):
                c = lo + NAMES.index(table[i][j]) * (up - lo) / 4
                rules.append((c, le[i] * ld[j], ue[i] * ud[j]))
        out[key + "_interval"] = ref_km(rules)
        out[key + "_nt"] = (sum((f + g) * c for c, f, g in rules) / sum(f + g for _, f, g in rules),) * 2
    out["km"] = (sum(out["kp_interval"]) / 2, sum(out["kd_interval"]) / 2)
    out["nt"] = (out["kp_nt"][0], out["kd_nt"][0])
    return out


def vertex_km(lower, upper, c):
    """min and max of Σ w c / Σ w over every vertex of the box [lower, upper] with Σ w > 0."""
    lower, upper, c = (np.asarray(a, dtype=float) for a in (lower, upper, c))
    masks = np.array(list(itertools.product((0, 1), repeat=c.size)), dtype=bool)
    w = np.where(masks, upper, lower)
    s = w.sum(axis=1)
    ok = s > 0
    y = (w[ok] * c).sum(axis=1) / s[ok]
    return y.min(), y.max()


def scale_tol(*bounds, rel=1e-12):
    return rel * (1.0 + max(abs(v) for b in bounds for v in b))


angle = st.floats(-2 * PI, 2 * PI)
rate = st.floats(-12.0, 12.0)
pair_bounds = st.tuples(st.floats(-50, 50), st.floats(-50, 50))
blur_st = st.floats(0.0, 0.95)
height_st = st.floats(0.05, 1.0)


# ---------------------------------------------------------------------------------------------
# Memberships
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(x=st.floats(-100, 100), which=st.sampled_from(["e", "de"]), beta=blur_st, h=height_st)
def test_membership_is_the_definition(x, which, beta, h):
    dom = E_DOMAIN if which == "e" else DE_DOMAIN
    lower, upper = membership_it2(x, dom, beta, h)
    want_l, want_u = ref_grades(x, *dom, beta, h)
    np.testing.assert_allclose(lower, want_l, rtol=0, atol=1e-12)
    np.testing.assert_allclose(upper, want_u, rtol=0, atol=1e-12)
    t1 = membership(x, dom)
    # The footprint holds the type-1 triangle: lower <= type-1 <= upper <= 1.
    assert np.all(lower >= 0) and np.all(lower <= t1 + 1e-15) and np.all(t1 <= upper + 1e-15)
    assert np.all(upper <= 1.0)
    assert np.count_nonzero(lower) <= 2 and 1 <= np.count_nonzero(upper) <= 4
    if beta < 0.5:  # lower supports overlap: some lower grade fires everywhere
        assert lower.sum() > 0 and np.count_nonzero(upper) <= 3


def test_membership_type1_limit_is_exact():
    x = np.random.default_rng(3).uniform(-8, 8, 5000)
    for dom in (E_DOMAIN, DE_DOMAIN, (-0.3, 2.9)):
        lower, upper = membership_it2(x, dom, 0.0, 1.0)
        np.testing.assert_array_equal(lower, membership(x, dom))
        np.testing.assert_array_equal(upper, membership(x, dom))


def test_membership_hand_values():
    # ZE peak at 0 with β = 0.5, h = 0.8: NS/PS uppers reach 1.5 spacings → 1 - 1/1.5 = 1/3.
    lower, upper = membership_it2(0.0, E_DOMAIN, 0.5, 0.8)
    np.testing.assert_allclose(upper, [0, 1 / 3, 1, 1 / 3, 0], atol=1e-15)
    np.testing.assert_allclose(lower, [0, 0, 0.8, 0, 0], atol=1e-15)
    # A quarter spacing above NB (x = -π + π/8), β = 0.25, h = 0.5:
    # upper NB = 1 - 0.25/1.25 = 0.8, NS = 1 - 0.75/1.25 = 0.4; lower NB = 0.5(1 - 0.25/0.75), NS = 0.
    lower, upper = membership_it2(-PI + PI / 8, E_DOMAIN, 0.25, 0.5)
    np.testing.assert_allclose(upper, [0.8, 0.4, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(lower, [0.5 * (2 / 3), 0, 0, 0, 0], atol=1e-15)


def test_membership_clipping_and_shapes():
    a = membership_it2(np.array([[10.0, -10.0]]), E_DOMAIN, 0.3, 0.6)
    b = membership_it2(np.array([[PI, -PI]]), E_DOMAIN, 0.3, 0.6)
    assert a[0].shape == (1, 2, 5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_rule_firing_is_product_of_grades():
    fl, fu = rule_firing_it2(0.4, -1.3, blur=(0.2, 0.6), height=(0.9, 0.5))
    le, ue = ref_grades(0.4, *E_DOMAIN, 0.2, 0.9)
    ld, ud = ref_grades(-1.3, *DE_DOMAIN, 0.6, 0.5)
    np.testing.assert_allclose(fl, np.outer(le, ld), atol=1e-15)
    np.testing.assert_allclose(fu, np.outer(ue, ud), atol=1e-15)


# ---------------------------------------------------------------------------------------------
# Type reduction on arbitrary firing intervals
# ---------------------------------------------------------------------------------------------


def random_cases(rng, count, n_max=25):
    """Random firing intervals: zero lowers, zero uppers, ties, lower == upper, any order."""
    for _ in range(count):
        n = int(rng.integers(1, n_max + 1))
        c = rng.uniform(-10, 10, n)
        if n > 2 and rng.random() < 0.2:
            c[rng.integers(0, n, 2)] = c[0]  # ties
        upper = rng.uniform(0, 1, n) * (rng.random(n) < 0.8)
        if upper.sum() == 0:
            upper[rng.integers(0, n)] = rng.uniform(0.01, 1)
        lower = upper * rng.uniform(0, 1, n)
        kind = rng.random()
        if kind < 0.15:
            lower[:] = 0.0  # no rule has a positive lower grade
        elif kind < 0.3:
            lower[rng.random(n) < 0.5] = 0.0
        elif kind < 0.4:
            lower = upper.copy()
        yield lower, upper, c


def pyit2fls_km(lower, upper, c):
    """PyIT2FLS's KM on singleton consequents, given only the rules that fire.

    PyIT2FLS's convention: one row ``[y_left, y_right, f_lower, f_upper]`` per rule (a
    singleton consequent is the interval ``[c, c]``); it returns ``(y_l, y_r)``. Its
    iteration can land on a switch point whose weights sum to 0 (NaN) when no lower grade
    is positive and rules that cannot fire are passed, so those rules (which change no
    weighted mean) are left out, as a type reducer receives only fired rules.
    """
    from pyit2fls import KM_algorithm

    fired = np.asarray(upper) > 0
    return KM_algorithm(np.column_stack([c, c, lower, upper])[fired])


def test_km_agrees_with_pyit2fls_on_10000_cases():
    rng = np.random.default_rng(20240616)
    got, want, degenerate = [], [], 0
    for lower, upper, c in random_cases(rng, 11_000):
        mine = km_centroid(lower, upper, c)
        theirs = pyit2fls_km(lower, upper, c)
        if np.isnan(theirs).any():
            # PyIT2FLS's own switch points always keep one lower weight; with every lower
            # grade 0 and one fired rule (or one fired rule per end) that weight sum is 0.
            # Only that degenerate input may give NaN; there the interval is the span of
            # the fired consequents.
            assert lower.sum() == 0
            fired = c[upper > 0]
            assert abs(mine[0] - fired.min()) <= 1e-12 and abs(mine[1] - fired.max()) <= 1e-12
            degenerate += 1
            continue
        got.append(mine)
        want.append(theirs)
    assert len(got) >= 10_000 and degenerate < 1000
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)


def test_km_equals_vertex_enumeration():
    rng = np.random.default_rng(7)
    got, want = [], []
    for lower, upper, c in random_cases(rng, 2000, n_max=9):
        got.append(km_centroid(lower, upper, c))
        want.append(vertex_km(lower, upper, c))
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)


def test_nt_equals_formula_and_pyit2fls():
    from pyit2fls import NT_algorithm

    rng = np.random.default_rng(11)
    for lower, upper, c in random_cases(rng, 2000):
        want = float(np.sum((lower + upper) * c) / np.sum(lower + upper))
        got = nt_centroid(lower, upper, c)
        assert abs(got - want) <= 1e-12
        assert abs(got - NT_algorithm(np.column_stack([c, c, lower, upper]))) <= 1e-12
        yl, yr = km_centroid(lower, upper, c)
        assert yl - 1e-12 <= got <= yr + 1e-12  # (f̲ + f̄)/2 is an embedded weight vector


def test_centroid_batches_equal_single_cases():
    rng = np.random.default_rng(5)
    cases = list(random_cases(rng, 50, n_max=6))
    n = 6
    pad = [np.pad(a, (0, n - a.size)) for case in cases for a in case]
    lower, upper, c = (np.array(pad[k::3]) for k in range(3))  # zero-firing padding changes nothing
    yl, yr = km_centroid(lower.reshape(5, 10, n), upper.reshape(5, 10, n), c.reshape(5, 10, n))
    nt = nt_centroid(lower, upper, c)
    assert yl.shape == (5, 10) and nt.shape == (50,)
    for m, (lo, up, cc) in enumerate(cases):
        single = km_centroid(lo, up, cc)
        assert abs(yl.ravel()[m] - single[0]) <= 1e-13 and abs(yr.ravel()[m] - single[1]) <= 1e-13
        assert abs(nt[m] - nt_centroid(lo, up, cc)) <= 1e-13
    # without padding, a batch row is computed exactly as the single case
    yl3, yr3 = km_centroid(lower, upper, c)
    for m in range(50):
        assert (yl3[m], yr3[m]) == km_centroid(lower[m], upper[m], c[m])
    # consequents broadcast against the firing intervals
    yl2, _ = km_centroid(lower, upper, c[0])
    assert yl2.shape == (50,)


def test_km_degenerate_cases():
    # No positive lower grade: the interval spans the consequents that can fire.
    assert km_centroid([0, 0, 0, 0], [0.5, 0.0, 1.0, 0.2], [3.0, -7.0, 1.0, 2.0]) == (1.0, 3.0)
    # One rule: a point.
    assert km_centroid([0.2], [0.9], [4.5]) == (4.5, 4.5)
    # lower == upper: a type-1 weighted average, both ends equal.
    yl, yr = km_centroid([0.3, 0.7], [0.3, 0.7], [0.0, 1.0])
    assert yl == yr and abs(yl - 0.7) <= 1e-15
    # The degenerate definition is the limit of vanishing lower grades.
    lo, up, c = np.array([1e-13, 2e-13, 0.0]), np.array([0.5, 1.0, 0.2]), np.array([3.0, 1.0, 2.0])
    got = km_centroid(lo, up, c)
    lim = km_centroid(np.zeros(3), up, c)
    assert abs(got[0] - lim[0]) < 1e-11 and abs(got[1] - lim[1]) < 1e-11


@pytest.mark.parametrize(
    ("lower", "upper", "c", "match"),
    [
        ([0.5], [0.4], [1.0], "at most its upper"),
        ([-0.1], [0.4], [1.0], "non-negative"),
        ([0.0, 0.0], [0.0, 0.0], [1.0, 2.0], "must not all be 0"),
        ([0.1], [np.nan], [1.0], "upper must be finite"),
        ([0.1], [0.2], [np.inf], "c must be finite"),
        ([0.1, 0.2], [0.2, 0.3, 0.4], [1.0, 2.0], "broadcast"),
        ([], [], [], "at least one rule"),
        (0.1, 0.2, 1.0, "at least one rule"),
    ],
)
def test_centroid_bad_input(lower, upper, c, match):
    with pytest.raises(ParameterError, match=match):
        km_centroid(lower, upper, c)
    with pytest.raises(ParameterError, match=match):
        nt_centroid(lower, upper, c)


# ---------------------------------------------------------------------------------------------
# Whole regulators
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, be=blur_st, bd=blur_st, he=height_st, hd=height_st)
def test_regulator_equals_reference(e, de, kpb, kdb, be, bd, he, hd):
    want = ref_regulator(e, de, kpb, kdb, (be, bd), (he, hd))
    tol = scale_tol(kpb, kdb)
    for method in TYPE_REDUCTIONS:
        got = flr_it2(e, de, kpb, kdb, blur=(be, bd), height=(he, hd), type_reduction=method)
        assert abs(float(got[0]) - want[method][0]) <= tol
        assert abs(float(got[1]) - want[method][1]) <= tol
    kp_i, kd_i = flr_it2_interval(e, de, kpb, kdb, blur=(be, bd), height=(he, hd))
    np.testing.assert_allclose(kp_i, want["kp_interval"], rtol=0, atol=tol)
    np.testing.assert_allclose(kd_i, want["kd_interval"], rtol=0, atol=tol)


@SETTINGS
@given(
    e=st.floats(-20, 20), de=st.floats(-20, 20), kpb=pair_bounds, kdb=pair_bounds, be=blur_st, he=height_st,
    elo=st.floats(-5, -0.1), ew=st.floats(0.2, 10), dlo=st.floats(-5, -0.1), dw=st.floats(0.2, 10),
)
def test_regulator_equals_reference_other_domains(e, de, kpb, kdb, be, he, elo, ew, dlo, dw):
    edom, ddom = (elo, elo + ew), (dlo, dlo + dw)
    want = ref_regulator(e, de, kpb, kdb, (be, be), (he, he), edom, ddom)
    tol = scale_tol(kpb, kdb, rel=1e-11)
    for method in TYPE_REDUCTIONS:
        got = flr_it2(e, de, kpb, kdb, be, he, method, e_domain=edom, de_domain=ddom)
        assert abs(float(got[0]) - want[method][0]) <= tol
        assert abs(float(got[1]) - want[method][1]) <= tol


def test_regulator_intervals_agree_with_pyit2fls_on_unmerged_rules():
    """PyIT2FLS's KM over all 25 rules (no merging) against the engine's merged 5-point KM."""
    rng = np.random.default_rng(99)
    for _ in range(1000):
        e, de = rng.uniform(-4, 4), rng.uniform(-6, 6)
        kpb, kdb = tuple(rng.uniform(-20, 20, 2)), tuple(rng.uniform(-5, 5, 2))
        blur, height = tuple(rng.uniform(0, 0.95, 2)), tuple(rng.uniform(0.05, 1, 2))
        fl, fu = rule_firing_it2(e, de, blur, height)
        kp_i, kd_i = flr_it2_interval(e, de, kpb, kdb, blur, height)
        for table, (lo, up), got in ((TABLE_KP, kpb, kp_i), (TABLE_KD, kdb, kd_i)):
            c = np.array([[lo + NAMES.index(table[i][j]) * (up - lo) / 4 for j in range(5)] for i in range(5)])
            want = pyit2fls_km(fl.ravel(), fu.ravel(), c.ravel())
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_type1_limit_is_bitwise_type1():
    rng = np.random.default_rng(2024)
    n = 20_000
    e = np.concatenate([rng.uniform(-5, 5, n), np.linspace(-PI, PI, 401)])  # peaks and edges too
    de = np.concatenate([rng.uniform(-8, 8, n), np.linspace(-5, 5, 401)])
    for _ in range(5):
        kpb, kdb = tuple(rng.uniform(-30, 30, 2)), tuple(rng.uniform(-5, 5, 2))
        want = flr(e, de, kpb, kdb)
        for method in TYPE_REDUCTIONS:
            got = flr_it2(e, de, kpb, kdb, blur=0.0, height=1.0, type_reduction=method)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        kp_i, kd_i = flr_it2_interval(e, de, kpb, kdb, blur=0.0, height=1.0)
        np.testing.assert_array_equal(kp_i, np.stack([want[0], want[0]], axis=-1))
        np.testing.assert_array_equal(kd_i, np.stack([want[1], want[1]], axis=-1))
    for m in range(300):
        args = (float(e[m]), float(de[m]), *E_DOMAIN, *DE_DOMAIN, 4.0, -7.5, 0.3, -2.0)
        assert flr_it2_scalar(*args, 0.0, 0.0, 1.0, 1.0, TR_KM) == flr_scalar(*args)
        assert flr_it2_scalar(*args, 0.0, 0.0, 1.0, 1.0, TR_NT) == flr_scalar(*args)


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, method=st.sampled_from([TR_KM, TR_NT]))
def test_general_path_at_type1_limit_equals_type1(e, de, kpb, kdb, method):
    # The exact reduction is an identity, not a fudge: the general IT2 computation with
    # β = 0, h = 1 gives the type-1 output to rounding.
    args = (e, de, *E_DOMAIN, *DE_DOMAIN, kpb[0], kpb[1], kdb[0], kdb[1])
    pl, pr, dl, dr = _flr_it2_general(*args, 0.0, 0.0, 1.0, 1.0, method)
    t1 = flr_scalar(*args)
    tol = scale_tol(kpb, kdb, rel=1e-13)
    assert pl == pr and dl == dr  # a degenerate centroid interval
    assert abs(pl - t1[0]) <= tol and abs(dl - t1[1]) <= tol


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, method=st.sampled_from(TYPE_REDUCTIONS))
def test_continuous_approach_to_type1(e, de, kpb, kdb, method):
    t1 = flr(e, de, kpb, kdb)
    span = max(abs(kpb[1] - kpb[0]), abs(kdb[1] - kdb[0]))
    for eps in (1e-2, 1e-4, 1e-6, 1e-9):
        got = flr_it2(e, de, kpb, kdb, blur=eps, height=1 - eps, type_reduction=method)
        # The centroid interval holds the type-1 output and is O(eps) wide: every rule's
        # firing interval is O(eps) wide and the lower firing grades sum to about 1
        # (on 20 000 random inputs the largest |IT2 - T1| is 0.25 eps span).
        bound = eps * span + scale_tol(kpb, kdb)
        assert abs(float(got[0]) - float(t1[0])) <= bound
        assert abs(float(got[1]) - float(t1[1])) <= bound


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, be=blur_st, bd=blur_st, he=height_st, hd=height_st)
def test_output_properties(e, de, kpb, kdb, be, bd, he, hd):
    fou = {"blur": (be, bd), "height": (he, hd)}
    tol = scale_tol(kpb, kdb)
    km = flr_it2(e, de, kpb, kdb, type_reduction="km", **fou)
    nt = flr_it2(e, de, kpb, kdb, type_reduction="nt", **fou)
    intervals = flr_it2_interval(e, de, kpb, kdb, **fou)
    t1 = flr(e, de, kpb, kdb)
    for k, (b, (yl, yr)) in enumerate(zip((kpb, kdb), intervals, strict=True)):
        assert yl <= yr
        assert yl - tol <= km[k] <= yr + tol and abs(km[k] - (yl + yr) / 2) <= tol
        assert yl - tol <= nt[k] <= yr + tol  # Nie–Tan weights are an embedded set
        assert yl - tol <= t1[k] <= yr + tol  # and so are the type-1 weights
        assert min(b) - tol <= yl and yr <= max(b) + tol  # within the consequents


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, b1=blur_st, db=st.floats(0, 0.9),
       h1=height_st, dh=st.floats(0, 1))
def test_nested_footprints_nest_the_centroid(e, de, kpb, kdb, b1, db, h1, dh):
    b2 = min(b1 + db * (1 - b1), 0.99)  # wider upper and narrower lower triangles ...
    h2 = h1 * (1 - dh) + 1e-3 * dh  # ... and lower heights: every firing interval grows
    assume(b2 >= b1 and h2 <= h1)
    inner = flr_it2_interval(e, de, kpb, kdb, blur=b1, height=h1)
    outer = flr_it2_interval(e, de, kpb, kdb, blur=b2, height=h2)
    tol = scale_tol(kpb, kdb)
    for (il, ir), (ol, orr) in zip(inner, outer, strict=True):
        assert ol <= il + tol and ir <= orr + tol


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, be=blur_st, he=height_st,
       method=st.sampled_from(TYPE_REDUCTIONS))
def test_antisymmetry(e, de, kpb, kdb, be, he, method):
    # Symmetric terms and tables with R[4-i][4-j] = 4 - R[i][j]: Δk(-e, -de) = l + u - Δk(e, de).
    a = flr_it2(e, de, kpb, kdb, be, he, method)
    b = flr_it2(-e, -de, kpb, kdb, be, he, method)
    tol = scale_tol(kpb, kdb, rel=1e-11)
    assert abs(float(a[0] + b[0]) - (kpb[0] + kpb[1])) <= tol
    assert abs(float(a[1] + b[1]) - (kdb[0] + kdb[1])) <= tol


@SETTINGS
@given(e=angle, de=rate, kpb=pair_bounds, kdb=pair_bounds, be=blur_st, he=height_st,
       scale=st.floats(-3, 3), shift=st.floats(-10, 10), method=st.sampled_from(TYPE_REDUCTIONS))
def test_affine_equivariance_in_the_bounds(e, de, kpb, kdb, be, he, scale, shift, method):
    a = flr_it2(e, de, kpb, kdb, be, he, method)
    kpb2 = (scale * kpb[0] + shift, scale * kpb[1] + shift)
    kdb2 = (scale * kdb[0] + shift, scale * kdb[1] + shift)
    b = flr_it2(e, de, kpb2, kdb2, be, he, method)
    tol = scale_tol(kpb2, kdb2, rel=1e-11) * (1 + abs(scale))
    assert abs(float(b[0]) - (scale * float(a[0]) + shift)) <= tol
    assert abs(float(b[1]) - (scale * float(a[1]) + shift)) <= tol


def test_zero_error_gives_ze_singleton():
    dkp, dkd = flr_it2(0.0, 0.0, *PAPER_FLR1)
    assert float(dkp) == pytest.approx(1.83, abs=1e-12) and float(dkd) == pytest.approx(-1.564, abs=1e-12)


def test_no_lower_firing_is_defined_and_continuous():
    # β = 0.75: half-way between NS and ZE (t = 0.5) no lower triangle of e reaches, so
    # every rule's lower grade is 0. KM spans the consequents of the rules that can fire.
    e = -PI / 4
    kpb, kdb = (4.0, -4.0), (-2.0, 2.0)  # singletons kp 4, 2, 0, -2, -4; kd -2, -1, 0, 1, 2
    fl, fu = rule_firing_it2(e, 1.0, blur=0.75, height=0.9)
    assert fl.sum() == 0 and fu.sum() > 0
    want = ref_regulator(e, 1.0, kpb, kdb, (0.75, 0.75), (0.9, 0.9))
    kp_i, kd_i = flr_it2_interval(e, 1.0, kpb, kdb, blur=0.75, height=0.9)
    fired = fu > 0
    ckp = np.array([[kpb[0] + NAMES.index(TABLE_KP[i][j]) * (kpb[1] - kpb[0]) / 4 for j in range(5)]
                    for i in range(5)])
    assert tuple(kp_i) == (ckp[fired].min(), ckp[fired].max())
    np.testing.assert_allclose(kp_i, want["kp_interval"], atol=1e-12)
    np.testing.assert_allclose(kd_i, want["kd_interval"], atol=1e-12)
    nt = flr_it2(e, 1.0, kpb, kdb, 0.75, 0.9, "nt")
    assert float(nt[0]) == pytest.approx(float((fu * ckp).sum() / fu.sum()), abs=1e-12)
    # Limit: lower grades that vanish (h → 0 at β < 1/2) give the same interval.
    for b in (0.3, 0.45):
        lim = flr_it2_interval(e, 1.0, kpb, kdb, blur=b, height=1e-300)
        near = flr_it2_interval(e, 1.0, kpb, kdb, blur=b, height=1e-9)
        np.testing.assert_allclose(near[0], lim[0], atol=1e-7)
        fl, fu = rule_firing_it2(e, 1.0, blur=b, height=1e-300)
        assert fl.sum() == 0.0  # the lower products underflow: the degenerate path
        assert tuple(lim[0]) == (ckp[fu > 0].min(), ckp[fu > 0].max())


def test_scalar_matches_vectorised_and_unknown_method_is_nan():
    e = np.linspace(-4, 4, 37)
    dkp, dkd = flr_it2(e, 0.7, *PAPER_FLR1, blur=(0.3, 0.1), height=(0.8, 0.6), type_reduction="nt")
    for n, ev in enumerate(e):
        s = flr_it2_scalar(ev, 0.7, *E_DOMAIN, *DE_DOMAIN, 15.27, -11.61, 0.1, -3.228, 0.3, 0.1, 0.8, 0.6, TR_NT)
        assert s == (dkp[n], dkd[n])
    i = flr_it2_interval_scalar(0.2, 0.7, *E_DOMAIN, *DE_DOMAIN, 15.27, -11.61, 0.1, -3.228, 0.3, 0.1, 0.8, 0.6)
    kp_i, kd_i = flr_it2_interval(0.2, 0.7, *PAPER_FLR1, blur=(0.3, 0.1), height=(0.8, 0.6))
    assert i == (kp_i[0], kp_i[1], kd_i[0], kd_i[1])
    for code in (-1, 2, 7):
        out = flr_it2_scalar(0.2, 0.7, *E_DOMAIN, *DE_DOMAIN, 1.0, -1.0, 1.0, -1.0, 0.3, 0.3, 0.8, 0.8, code)
        assert all(math.isnan(v) for v in out)
        out = flr_it2_scalar(0.2, 0.7, *E_DOMAIN, *DE_DOMAIN, 1.0, -1.0, 1.0, -1.0, 0.0, 0.0, 1.0, 1.0, code)
        assert all(math.isnan(v) for v in out)


def test_vectorised_shapes():
    e = np.linspace(-4, 4, 12).reshape(3, 4)
    de = np.linspace(-6, 6, 4)
    dkp, dkd = flr_it2(e, de, (1.0, -1.0), (0.5, -0.5))
    assert dkp.shape == (3, 4) and dkd.shape == (3, 4)
    kp_i, kd_i = flr_it2_interval(e, de, (1.0, -1.0), (0.5, -0.5))
    assert kp_i.shape == (3, 4, 2) and kd_i.shape == (3, 4, 2)
    lower, upper = rule_firing_it2(e, de[None, :])
    assert lower.shape == upper.shape == (3, 4, 5, 5)


def test_compiled_functions_release_the_gil_and_never_allocate():
    sig = (numba.float64,) * 14 + (numba.int64,)
    for fn in (flr_it2_scalar, flr_it2_interval_scalar):
        assert fn.targetoptions["nogil"] and fn.targetoptions["error_model"] == "numpy"
    # A fresh, uncached compilation, so that its LLVM IR (every IT2 helper is inlined into
    # it; the interval function shares them) can be read: no call into Numba's allocator.
    fresh = numba.njit(cache=False, nogil=True, error_model="numpy")(flr_it2_scalar.py_func)
    fresh.compile(sig)
    ir = fresh.inspect_llvm(sig)
    own = set(re.findall(r"_ZN9flexjoint9fuzzy_it2(\d+\w+?)B", ir))
    assert own == {"14flr_it2_scalar"}  # no call to another IT2 function: all inlined
    assert not any(name in ir for name in ("NRT_MemInfo_alloc", "NRT_Allocate", "NRT_MemInfo_new"))


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("blur", [-0.1, 1.0, 1.5, math.nan, math.inf, "0.2", True, None])
def test_bad_blur(blur):
    with pytest.raises(ParameterError, match="blur"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, blur=blur)
    with pytest.raises(ParameterError, match="blur"):
        membership_it2(0.0, E_DOMAIN, blur=blur)


@pytest.mark.parametrize("height", [0.0, -0.5, 1.0000001, math.nan, "1", False])
def test_bad_height(height):
    with pytest.raises(ParameterError, match="height"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, height=height)
    with pytest.raises(ParameterError, match="height"):
        membership_it2(0.0, E_DOMAIN, height=height)


@pytest.mark.parametrize("method", ["ekm", "KM", "", None, 0])
def test_bad_type_reduction(method):
    with pytest.raises(ConfigError, match="type_reduction"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, type_reduction=method)
    with pytest.raises(ConfigError, match="type_reduction"):
        Footprint(type_reduction=method)


def test_validation_names_the_input_and_the_option():
    with pytest.raises(ParameterError, match=r"blur \(de input\)"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, blur=(0.2, 1.2))
    with pytest.raises(ParameterError, match=r"height \(e input\)"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, height=np.array([0.0, 0.5]))
    with pytest.raises(ParameterError, match="pair"):
        flr_it2(0.0, 0.0, *PAPER_FLR1, blur=(0.1, 0.2, 0.3))
    with pytest.raises(ParameterError, match="--fou-blur"):
        check_blur("--fou-blur", 1.0)
    with pytest.raises(ParameterError, match="--fou-height"):
        check_height("--fou-height", 0.0)
    with pytest.raises(ConfigError, match="--type-reduction"):
        check_type_reduction("--type-reduction", "wm")
    with pytest.raises(ParameterError, match="kp_bounds"):
        flr_it2(0.0, 0.0, (1.0, math.nan), (0.0, 1.0))
    with pytest.raises(ParameterError, match="kd_bounds"):
        flr_it2(0.0, 0.0, (1.0, 2.0), (0.0, 1.0, 2.0))
    with pytest.raises(ParameterError, match="domain"):
        flr_it2(0.0, 0.0, (1.0, 2.0), (0.0, 1.0), e_domain=(1.0, -1.0))


def test_footprint():
    fp = Footprint()
    assert (fp.blur_e, fp.blur_de, fp.height_e, fp.height_de, fp.type_reduction) == (
        DEFAULT_BLUR, DEFAULT_BLUR, DEFAULT_HEIGHT, DEFAULT_HEIGHT, DEFAULT_TYPE_REDUCTION)
    assert DEFAULT_TYPE_REDUCTION == "km" and 0 <= DEFAULT_BLUR < 0.5 and 0 < DEFAULT_HEIGHT < 1
    assert fp.method == TR_KM == type_reduction_code("km") and Footprint(type_reduction="nt").method == TR_NT
    assert TYPE_REDUCTIONS[TR_KM] == "km" and TYPE_REDUCTIONS[TR_NT] == "nt"
    assert not fp.is_type1 and Footprint(0, 0, 1, 1).is_type1
    assert Footprint.of((0.1, 0.2), 0.5, "nt") == Footprint(0.1, 0.2, 0.5, 0.5, "nt")
    assert Footprint.of(0.1, 0.5).to_dict() == {"blur": [0.1, 0.1], "height": [0.5, 0.5], "type_reduction": "km"}
    assert isinstance(Footprint(0, 0, 1, 1).blur_e, float)  # ints are accepted ...
    with pytest.raises(ParameterError):
        Footprint(1, 0, 1, 1)  # ... but β = 1 is not a blur
    with pytest.raises(AttributeError):
        fp.blur_e = 0.3  # type: ignore[misc]


# ---------------------------------------------------------------------------------------------
# Figure
# ---------------------------------------------------------------------------------------------


def test_footprint_figure(tmp_path):
    import matplotlib

    from flexjoint.plots import plot_membership_it2

    backend = matplotlib.get_backend()
    paths = plot_membership_it2(tmp_path / "fou", blur=0.3, height=0.7, formats=("png", "svg"))
    assert [p.name for p in paths] == ["fou.png", "fou.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[0].stat().st_size > 10_000
    svg = paths[1].read_text()
    assert "<svg" in svg and "footprint" in svg.lower()
    assert matplotlib.get_backend() == backend  # no global backend switch
    again = plot_membership_it2(tmp_path / "fou2", blur=0.3, height=0.7, formats=("svg",))
    assert again[0].read_text() == svg  # deterministic
    with pytest.raises(ParameterError, match="blur"):
        plot_membership_it2(tmp_path / "bad", blur=1.0)
