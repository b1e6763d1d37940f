"""Fuzzy logic regulators (docs/method.md §4.3): memberships, rule weights, outputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint.errors import ParameterError
from flexjoint.fuzzy import (
    DE_DOMAIN,
    E_DOMAIN,
    KD_RULES,
    KP_RULES,
    TERMS,
    consequents,
    flr,
    flr_scalar,
    membership,
    rule_weights,
)

PI = math.pi
SETTINGS = settings(max_examples=150, deadline=None)

# Rule tables typed from docs/method.md §4.3.
SPEC_KP = [row.split() for row in (
    "NB NB NS NS ZE", "NB NS NS ZE PS", "NS NS ZE PS PS", "NS ZE PS PS PB", "ZE PS PS PB PB")]
SPEC_KD = [row.split() for row in (
    "PB PB PS PS ZE", "PB PS PS ZE NS", "PS PS ZE NS NS", "PS ZE NS NS NB", "ZE NS NS NB NB")]
NAMES = ["NB", "NS", "ZE", "PS", "PB"]


def my_grades(x: float, lo: float, hi: float) -> list[float]:
    """Triangles with peaks lo + j (hi - lo) / 4, each zero at its neighbours' peaks."""
    x = min(hi, max(lo, x))
    h = (hi - lo) / 4
    return [max(0.0, 1.0 - abs(x - (lo + j * h)) / h) for j in range(5)]


def my_flr(e, de, kpb, kdb, edom=E_DOMAIN, ddom=DE_DOMAIN):
    ge, gd = my_grades(e, *edom), my_grades(de, *ddom)
    num_p = num_d = den = 0.0
    for i in range(5):
        for j in range(5):
            w = ge[i] * gd[j]
            cp = kpb[0] + NAMES.index(SPEC_KP[i][j]) * (kpb[1] - kpb[0]) / 4
            cd = kdb[0] + NAMES.index(SPEC_KD[i][j]) * (kdb[1] - kdb[0]) / 4
            num_p += w * cp
            num_d += w * cd
            den += w
    return num_p / den, num_d / den


reals = st.floats(-20.0, 20.0, allow_nan=False)
bounds = st.tuples(st.floats(-50, 50), st.floats(-50, 50))
angle = st.floats(-2 * PI, 2 * PI)
rate = st.floats(-12.0, 12.0)


def test_rule_tables_are_spec_tables():
    assert tuple(NAMES) == TERMS
    assert [[NAMES[v] for v in row] for row in KP_RULES.tolist()] == SPEC_KP
    assert [[NAMES[v] for v in row] for row in KD_RULES.tolist()] == SPEC_KD
    assert not KP_RULES.flags.writeable and not KD_RULES.flags.writeable


def test_consequents_evenly_spaced_from_l_to_u():
    np.testing.assert_allclose(consequents(15.27, -11.61),
                               [15.27, 8.55, 1.83, -4.89, -11.61], rtol=0, atol=1e-12)
    np.testing.assert_allclose(consequents(-1.0, 3.0), [-1, 0, 1, 2, 3])


@SETTINGS
@given(x=st.floats(-100, 100), which=st.sampled_from(["e", "de"]))
def test_membership_partition_of_unity(x, which):
    dom = E_DOMAIN if which == "e" else DE_DOMAIN
    m = membership(x, dom)
    assert m.shape == (5,)
    assert np.all(m >= 0) and np.all(m <= 1)
    assert math.isclose(m.sum(), 1.0, rel_tol=0, abs_tol=1e-12)
    fired = np.flatnonzero(m > 0)
    assert 1 <= fired.size <= 2
    if fired.size == 2:
        assert fired[1] == fired[0] + 1  # adjacent terms
    np.testing.assert_allclose(m, my_grades(x, *dom), rtol=0, atol=1e-12)


@SETTINGS
@given(e=angle, de=rate)
def test_rule_weights_nonnegative_normalised_local(e, de):
    w = rule_weights(e, de)
    assert w.shape == (5, 5)
    assert np.all(w >= 0)
    assert math.isclose(w.sum(), 1.0, rel_tol=0, abs_tol=1e-12)
    rows, cols = np.nonzero(w)
    assert 1 <= rows.size <= 4
    assert rows.max() - rows.min() <= 1 and cols.max() - cols.min() <= 1
    np.testing.assert_allclose(w, np.outer(my_grades(e, *E_DOMAIN), my_grades(de, *DE_DOMAIN)),
                               rtol=0, atol=1e-12)


@SETTINGS
@given(e=angle, de=rate, kpb=bounds, kdb=bounds)
def test_output_within_bounds(e, de, kpb, kdb):
    dkp, dkd = flr(e, de, kpb, kdb)
    tol = 1e-12 * (1 + max(map(abs, kpb + kdb)))
    assert min(kpb) - tol <= dkp <= max(kpb) + tol
    assert min(kdb) - tol <= dkd <= max(kdb) + tol


@SETTINGS
@given(kpb=bounds, kdb=bounds)
def test_zero_error_gives_ze_singleton(kpb, kdb):
    dkp, dkd = flr(0.0, 0.0, kpb, kdb)
    tol = 1e-12 * (1 + max(map(abs, kpb + kdb)))
    assert abs(dkp - (kpb[0] + kpb[1]) / 2) <= tol
    assert abs(dkd - (kdb[0] + kdb[1]) / 2) <= tol


@SETTINGS
@given(e=angle, de=rate, kpb=bounds, kdb=bounds)
def test_equals_independent_implementation(e, de, kpb, kdb):
    got = flr(e, de, kpb, kdb)
    want = my_flr(e, de, kpb, kdb)
    tol = 1e-12 * (1 + max(map(abs, kpb + kdb)))
    assert abs(float(got[0]) - want[0]) <= tol
    assert abs(float(got[1]) - want[1]) <= tol


@SETTINGS
@given(
    e=reals, de=reals, kpb=bounds, kdb=bounds,
    elo=st.floats(-5, -0.1), ew=st.floats(0.2, 10), dlo=st.floats(-5, -0.1), dw=st.floats(0.2, 10),
)
def test_equals_independent_implementation_other_domains(e, de, kpb, kdb, elo, ew, dlo, dw):
    edom, ddom = (elo, elo + ew), (dlo, dlo + dw)
    got = flr(e, de, kpb, kdb, e_domain=edom, de_domain=ddom)
    want = my_flr(e, de, kpb, kdb, edom, ddom)
    tol = 1e-11 * (1 + max(map(abs, kpb + kdb)))
    assert abs(float(got[0]) - want[0]) <= tol
    assert abs(float(got[1]) - want[1]) <= tol


@SETTINGS
@given(e=angle, de=rate, kpb=bounds, kdb=bounds)
def test_antisymmetric_tables(e, de, kpb, kdb):
    # Both tables satisfy R[4-i][4-j] = 4 - R[i][j], so Δk(-e, -de) = l + u - Δk(e, de).
    a = flr(e, de, kpb, kdb)
    b = flr(-e, -de, kpb, kdb)
    tol = 1e-11 * (1 + max(map(abs, kpb + kdb)))
    assert abs(float(a[0] + b[0]) - (kpb[0] + kpb[1])) <= tol
    assert abs(float(a[1] + b[1]) - (kdb[0] + kdb[1])) <= tol


@pytest.mark.parametrize(("e_out", "e_edge"), [(10.0, PI), (-10.0, -PI), (PI + 1e-9, PI)])
@pytest.mark.parametrize(("de_out", "de_edge"), [(100.0, 5.0), (-7.0, -5.0), (0.3, 0.3)])
def test_clipping_outside_domain(e_out, e_edge, de_out, de_edge):
    kpb, kdb = (15.27, -11.61), (0.1, -3.228)
    assert flr(e_out, de_out, kpb, kdb) == flr(e_edge, de_edge, kpb, kdb)
    np.testing.assert_array_equal(membership(e_out), membership(e_edge))


def test_clipped_corners_give_corner_rules():
    kpb, kdb = (15.27, -11.61), (0.1, -3.228)
    dkp, dkd = flr(10.0, 50.0, kpb, kdb)  # PB, PB: Δkp = PB = u, Δkd = NB = l
    assert dkp == pytest.approx(-11.61, abs=1e-12)
    assert dkd == pytest.approx(0.1, abs=1e-12)
    dkp, dkd = flr(-10.0, 50.0, kpb, kdb)  # NB, PB: both ZE
    assert dkp == pytest.approx(1.83, abs=1e-12)
    assert dkd == pytest.approx(-1.564, abs=1e-12)


@pytest.mark.parametrize("i", range(5))
@pytest.mark.parametrize("j", range(5))
def test_at_peaks_single_rule_fires(i, j):
    e = -PI + i * PI / 2
    de = -5.0 + j * 2.5
    m = membership(e, E_DOMAIN)
    assert m[i] == pytest.approx(1.0, abs=1e-15) and np.count_nonzero(m > 1e-15) == 1
    w = rule_weights(e, de)
    expected = np.zeros((5, 5))
    expected[i, j] = 1.0
    np.testing.assert_allclose(w, expected, atol=1e-15)
    kpb, kdb = (2.0, -6.0), (0.5, 4.5)  # singletons 2, 0, -2, -4, -6 and 0.5, 1.5, ..., 4.5
    dkp, dkd = flr(e, de, kpb, kdb)
    assert dkp == pytest.approx(2.0 - 2.0 * NAMES.index(SPEC_KP[i][j]), abs=1e-12)
    assert dkd == pytest.approx(0.5 + NAMES.index(SPEC_KD[i][j]), abs=1e-12)


def test_hand_computed_between_peaks():
    # e = -3π/4: NB 0.5, NS 0.5; de = 1.25: ZE 0.5, PS 0.5.
    # Δkp rules NB/ZE=NS, NB/PS=NS, NS/ZE=NS, NS/PS=ZE -> 0.75*c1 + 0.25*c2.
    # Δkd rules NB/ZE=PS, NB/PS=PS, NS/ZE=PS, NS/PS=ZE -> 0.75*c3 + 0.25*c2.
    kpb, kdb = (4.0, -4.0), (-2.0, 2.0)  # kp singletons 4, 2, 0, -2, -4; kd -2, -1, 0, 1, 2
    dkp, dkd = flr(-0.75 * PI, 1.25, kpb, kdb)
    assert float(dkp) == pytest.approx(0.75 * 2.0 + 0.25 * 0.0, abs=1e-12)
    assert float(dkd) == pytest.approx(0.75 * 1.0 + 0.25 * 0.0, abs=1e-12)
    w = rule_weights(-0.75 * PI, 1.25)
    np.testing.assert_allclose(w[0:2, 2:4], 0.25, atol=1e-12)


@SETTINGS
@given(
    e=st.lists(angle, min_size=1, max_size=8), de=rate, kpb=bounds, kdb=bounds,
)
def test_flr_scalar_matches_vectorised(e, de, kpb, kdb):
    ea = np.array(e)
    dkp, dkd = flr(ea, de, kpb, kdb)  # broadcasting a scalar de
    assert dkp.shape == ea.shape and dkd.shape == ea.shape
    for n, ev in enumerate(e):
        s = flr_scalar(ev, de, *E_DOMAIN, *DE_DOMAIN, kpb[0], kpb[1], kdb[0], kdb[1])
        assert s == (dkp[n], dkd[n])


def test_vectorised_shapes():
    e = np.linspace(-4, 4, 12).reshape(3, 4)
    de = np.linspace(-6, 6, 4)
    dkp, dkd = flr(e, de, (1.0, -1.0), (0.5, -0.5))
    assert dkp.shape == (3, 4) and dkd.shape == (3, 4)
    assert membership(e).shape == (3, 4, 5)
    assert rule_weights(e, de[None, :]).shape == (3, 4, 5, 5)


@pytest.mark.parametrize("dom", [(1.0, 1.0), (2.0, -2.0), (math.nan, 1.0), (-math.inf, 0.0)])
def test_bad_domain_rejected(dom):
    with pytest.raises(ParameterError):
        membership(0.0, dom)
    with pytest.raises(ParameterError):
        flr(0.0, 0.0, (1.0, 2.0), (1.0, 2.0), e_domain=dom)
