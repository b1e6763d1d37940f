"""The certificates' conservatism study, against direct computations on its own bound sets.

Independent of the package's linearization: the one-period maps are built here by central
differences of ``dynamics`` and ``control`` (a plain Euler loop over one control period,
and the exact ZOH map from SciPy's matrix exponential); the gain-box vertices from the
bounds by hand.
"""

from __future__ import annotations

import itertools
import math
import sys

import numpy as np
import pytest
import scipy.linalg

from flexjoint import ControllerSpec, paper_preset
from flexjoint.analysis.conservatism import (
    CERTIFICATE_KEYS,
    conservatism_markdown,
    conservatism_section,
    conservatism_study,
    draw_bound_sets,
)
from flexjoint.controllers import GAIN_FIELDS, control
from flexjoint.errors import ParameterError
from flexjoint.plant import PlantParams, dynamics

DT, STEPS = 0.005, 10
TC = DT * STEPS
H = 1e-6
PUB = {g: getattr(paper_preset("pd-pd"), g) for g in ("kp1", "kd1", "kp2", "kd2")}


@pytest.fixture(scope="module")
def study():
    # seed 4, 16 sets: certified sets on every map, a set unstable on the ZOH map, a diverging set
    return conservatism_study(PUB, 16, 4)


def spec_of(row: np.ndarray) -> ControllerSpec:
    flat = {n: float(v) for n, v in zip(GAIN_FIELDS, row, strict=True) if n not in ("kp", "kd")}
    return ControllerSpec.from_flat("fuzzy-fuzzy", flat)


def pd_spec(kp1: float, kd1: float, kp2: float, kd2: float) -> ControllerSpec:
    return ControllerSpec.from_flat("pd-pd", {"kp1": kp1, "kd1": kd1, "kp2": kp2, "kd2": kd2})


def x_star() -> np.ndarray:
    p = PlantParams()
    return np.array([1.0, 0.0, 1.0 + p.m * p.g * p.l * math.cos(1.0) / p.k, 0.0])


def euler_period(x: np.ndarray, spec: ControllerSpec) -> np.ndarray:
    """One control period of the simulated loop: torque held, ten Euler steps."""
    u = control(x, 1.0, 0.0, spec).u
    for _ in range(STEPS):
        x = x + DT * dynamics(x, u)
    return x


def jac(f, x: np.ndarray) -> np.ndarray:
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = H
        cols.append((np.atleast_1d(f(x + dx)) - np.atleast_1d(f(x - dx))) / (2 * H))
    return np.array(cols).T


def radius(spec: ControllerSpec, m: str) -> float:
    """Spectral radius (continuous: largest real part) of the loop's linearization at ``x*``."""
    xs = x_star()
    if m == "euler":
        return float(max(abs(np.linalg.eigvals(jac(lambda x: euler_period(x, spec), xs)))))
    u0 = control(xs, 1.0, 0.0, spec).u
    a = jac(lambda x: dynamics(x, u0), xs)
    b = jac(lambda u: dynamics(xs, float(u[0])), np.array([u0]))
    k = jac(lambda x: control(x, 1.0, 0.0, spec).u, xs)
    if m == "continuous":
        return float(max(np.linalg.eigvals(a + b @ k).real))
    big = np.zeros((5, 5))
    big[:4, :4], big[:4, 4:] = a, b
    e = scipy.linalg.expm(big * TC)
    return float(max(abs(np.linalg.eigvals(e[:4, :4] + e[:4, 4:] @ k))))


def vertex_specs(row: np.ndarray) -> list[ControllerSpec]:
    g = dict(zip(GAIN_FIELDS, row, strict=True))
    out = []
    for c in itertools.product("lu", repeat=4):
        d = [g[f"flr{r}_{k}_{s}"] for (r, k), s in zip((("1", "kp"), ("1", "kd"), ("2", "kp"), ("2", "kd")), c,
                                                          strict=True)]
        out.append(pd_spec(g["kp1"] + d[0], g["kd1"] + d[1], g["kp2"] + d[2], g["kd2"] + d[3]))
    return out


def test_equilibrium_is_a_fixed_point_of_the_plain_map(study) -> None:
    for row in study.gains[:3]:
        assert np.max(np.abs(euler_period(x_star(), spec_of(row)) - x_star())) < 1e-9


def test_bounds_drawn_in_the_paper_box_around_the_given_gains(study) -> None:
    g = dict(zip(GAIN_FIELDS, study.gains.T, strict=True))
    for k, v in PUB.items():
        assert np.all(g[k] == v)
    for r in ("1", "2"):
        assert np.all((g[f"flr{r}_kp_l"] >= 0.1) & (g[f"flr{r}_kp_l"] <= 20))
        assert np.all((g[f"flr{r}_kp_u"] >= -20) & (g[f"flr{r}_kp_u"] <= -0.1))
        assert np.all((g[f"flr{r}_kd_l"] >= 0.1) & (g[f"flr{r}_kd_l"] <= 5))
        assert np.all((g[f"flr{r}_kd_u"] >= -5) & (g[f"flr{r}_kd_u"] <= -0.1))
    assert len({tuple(r) for r in study.gains}) == study.n


def test_exact_local_test_equals_eigenvalues_of_the_plain_maps(study) -> None:
    for m in ("euler", "zoh"):
        verdict = study.verdicts[f"zero_error_stable_{m}"]
        for i, row in enumerate(study.gains):
            rho = radius(spec_of(row), m)
            if abs(rho - 1) > 1e-5:
                assert verdict[i] == (rho < 1), (m, i, rho)
    # the fixture holds both outcomes, so the comparison can fail either way
    assert study.verdicts["zero_error_stable_euler"].any() and not study.verdicts["zero_error_stable_euler"].all()


def test_certified_sets_have_every_vertex_stable_on_their_map(study) -> None:
    checked = 0
    for m in ("continuous", "zoh", "euler"):
        keys = [f"certified_{m}"] + ([f"certified_parameter_dependent_{m}"] if m != "continuous" else [])
        limit = 0.0 if m == "continuous" else 1.0
        for key in keys:
            for i in np.nonzero(study.verdicts[key])[0]:
                worst = max(radius(s, m) for s in vertex_specs(study.gains[i]))
                assert worst < limit + 1e-6, (key, i, worst)
                checked += 1
        # and a set with an unstable vertex is never certified on that map
        for i in np.nonzero(~study.verdicts[f"vertices_stable_{m}"])[0][:2]:
            assert max(radius(s, m) for s in vertex_specs(study.gains[i])) > limit - 1e-6
            assert not any(study.verdicts[k][i] for k in keys)
    assert checked >= 5


def test_flr_aware_certified_sets_are_locally_stable_and_verdicts_consistent(study) -> None:
    v = study.verdicts
    for i in np.nonzero(v["certified_flr_aware_euler"])[0]:
        assert radius(spec_of(study.gains[i]), "euler") < 1
    assert not np.any(v["certified_flr_aware_euler"] & ~v["zero_error_stable_euler"])
    for m in ("zoh", "euler"):
        assert not np.any(v[f"certified_{m}"] & ~v[f"certified_parameter_dependent_{m}"])
    parts = v["sim_stable_none"].astype(int) + v["sim_undecided_none"] + v["sim_diverged_none"]
    assert np.all(parts == 1)
    assert np.array_equal(v["sim_stable_uniform"], ~v["sim_diverged_uniform"])
    assert v["sim_diverged_none"].any()


def test_bounds_come_from_the_seed(study) -> None:
    # the study draws its bounds first, from numpy.random.default_rng(seed)
    assert np.array_equal(draw_bound_sets(PUB, 16, np.random.default_rng(4)), study.gains)
    assert not np.array_equal(draw_bound_sets(PUB, 16, np.random.default_rng(5)), study.gains)


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return c - h, c + h


def test_section_counts_intervals_and_statement(study) -> None:
    data = conservatism_section(PUB, 16, 4, source="the paper's published cascaded-PD gains")
    assert data["available"] and data["sets"] == 16 and data["seed"] == [4]
    div = study.verdicts["sim_diverged_none"] | study.verdicts["sim_diverged_uniform"]
    assert data["diverged_sets"] == int(div.sum()) > 0
    total = 0
    for key, row in data["rows"].items():
        k = int(study.verdicts[key].sum())
        assert row["count"] == k and row["fraction"] == k / 16
        assert row["wilson95"] == pytest.approx(wilson(k, 16), abs=1e-12)
        if key in CERTIFICATE_KEYS:
            bad = int((study.verdicts[key] & div).sum())
            assert row["accepted_diverged"] == bad
            total += bad
    assert data["rows"]["theorem1"]["accepted_diverged"] == int(div.sum())  # Theorem 1 accepts every set here
    assert data["certificates_accepting_diverged"] == total
    local = study.verdicts["zero_error_stable_euler"]
    cap = data["captured_of_exact_local"]["certified_flr_aware_euler"]
    assert cap == pytest.approx((study.verdicts["certified_flr_aware_euler"] & local).sum() / local.sum())
    md = conservatism_markdown(data)
    assert "| 16 / 16 |" in md and "docs/certificate.md §7" in md
    assert ("No certificate accepted a diverging set" in md) == (total == 0)
    bad_data = {**data, "certificates_accepting_diverged": 2,
                "rows": {**data["rows"], "certified_continuous": {**data["rows"]["certified_continuous"],
                                                                  "accepted_diverged": 2}}}
    assert "Certificates accepted diverging sets 2 times" in conservatism_markdown(bad_data)


def test_without_solver_the_section_says_what_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    data = conservatism_section(PUB, 4, 0)
    assert data["available"] is False
    md = conservatism_markdown(data)
    assert "Not computed" in md and "flexjoint[certify]" in md


def test_bad_input() -> None:
    with pytest.raises(ParameterError, match="missing kd2"):
        conservatism_study({"kp1": 1.0, "kd1": 1.0, "kp2": 1.0}, 4, 0)
    for kw in ({"n": 0}, {"n": True}, {"n": 2, "n_x0": 0}, {"n": 2, "n_regions": -1}):
        n = kw.pop("n")
        with pytest.raises(ParameterError):
            conservatism_study(PUB, n, 0, **kw)


def test_without_parameter_dependent_certificates(study) -> None:
    data = conservatism_section(PUB, 16, 4, parameter_dependent=False)
    assert data["parameter_dependent"] is False
    assert not any("parameter_dependent" in k for k in data["rows"]) and data["captured_of_exact_local"]
    for key, row in data["rows"].items():  # the rest of the study is unchanged
        assert row["count"] == int(study.verdicts[key].sum()), key
    assert "parameter-dependent certificates were left out" in conservatism_markdown(data)
