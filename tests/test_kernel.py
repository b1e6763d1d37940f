"""The compiled kernel against an independent plain-Python implementation of the method (docs/method.md).

The first half of this file is the oracle: the plant (§1), the sampled-data loop (§2),
the cascaded PD and single PD laws (§4.1, §4.2) and the fuzzy regulators (§4.3, with the
rule tables typed from docs/method.md) written again from the method's description, in plain
Python floats, without importing anything from ``flexjoint``'s formulas. The benchmark
(``benchmarks/bench_kernel.py``) times this same loop.

The second half checks the kernel against it (to 1e-12), against ``solve_ivp`` (first-order
convergence of forward Euler, fourth order of RK4) and against the exact energy growth of
forward Euler on the undamped, gravity-free plant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pytest

# --------------------------------------------------------------------------------------
# Independent reference implementation (docs/method.md §1-§4), plain Python.
# --------------------------------------------------------------------------------------

TERM_NAMES = ("NB", "NS", "ZE", "PS", "PB")

# Rule tables typed from docs/method.md §4.3 (rows: e, columns: de).
SPEC_KP_TABLE = """
NB NB NS NS ZE
NB NS NS ZE PS
NS NS ZE PS PS
NS ZE PS PS PB
ZE PS PS PB PB
"""
SPEC_KD_TABLE = """
PB PB PS PS ZE
PB PS PS ZE NS
PS PS ZE NS NS
PS ZE NS NS NB
ZE NS NS NB NB
"""


def parse_table(text: str) -> list[list[int]]:
    """Rule table as term indices ``table[term(e)][term(de)]``."""
    return [[TERM_NAMES.index(w) for w in row.split()] for row in text.strip().splitlines()]


KP_TABLE = parse_table(SPEC_KP_TABLE)
KD_TABLE = parse_table(SPEC_KD_TABLE)
E_DOM = (-math.pi, math.pi)
DE_DOM = (-5.0, 5.0)
PLANT_DEFAULT = {"g": 9.8, "m": 1.2756, "l": 0.4, "I_l": 1.0, "I_m": 0.3, "k": 100.0, "mu": 0.1}


def ref_membership(x: float, lo: float, hi: float) -> list[float]:
    """Triangular grades NB..PB: peaks evenly spaced lo..hi, zero at the neighbouring peaks."""
    x = min(max(x, lo), hi)
    width = (hi - lo) / 4.0
    return [max(0.0, 1.0 - abs(x - (lo + j * width)) / width) for j in range(5)]


def ref_singleton(bounds: Sequence[float], term: int) -> float:
    """``c_j = l + j (u - l) / 4``."""
    lower, upper = bounds
    return lower + term * (upper - lower) / 4.0


def ref_flr(
    e: float, de: float, kp_bounds: Sequence[float], kd_bounds: Sequence[float],
    e_dom: Sequence[float] = E_DOM, de_dom: Sequence[float] = DE_DOM,
) -> tuple[float, float]:
    """Sugeno FLR: product strength, normalised weighted average of singletons."""
    me = ref_membership(e, *e_dom)
    md = ref_membership(de, *de_dom)
    total = skp = skd = 0.0
    for i in range(5):
        for j in range(5):
            w = me[i] * md[j]
            total += w
            skp += w * ref_singleton(kp_bounds, KP_TABLE[i][j])
            skd += w * ref_singleton(kd_bounds, KD_TABLE[i][j])
    return skp / total, skd / total


def ref_rhs(x: Sequence[float], u: float, d1: float, d2: float, p: dict) -> list[float]:
    """docs/method.md §1 dynamics."""
    x1, x2, x3, x4 = x
    return [
        x2,
        -(p["m"] * p["g"] * p["l"] / p["I_l"]) * math.cos(x1) - (p["k"] / p["I_l"]) * (x1 - x3) + d1,
        x4,
        (p["k"] / p["I_m"]) * (x1 - x3) - (p["mu"] / p["I_m"]) * x4 + u / p["I_m"] + d2,
    ]


FUZZY1 = ("fuzzy-fuzzy", "fuzzy-pd")
FUZZY2 = ("fuzzy-fuzzy", "pd-fuzzy")


def ref_control(
    name: str, x: Sequence[float], x1d: float, x1d_dot: float, g: dict, p: dict
) -> tuple[float, float, float, float, float, float]:
    """docs/method.md §4: returns ``(u, x3d, dkp1, dkd1, dkp2, dkd2)``; x3d is NaN for single-pd."""
    x1, x2, x3, x4 = x
    e1 = x1d - x1
    e2 = x1d_dot - x2
    if name == "single-pd":
        return g["kp"] * e1 + g["kd"] * e2, math.nan, 0.0, 0.0, 0.0, 0.0
    dkp1 = dkd1 = dkp2 = dkd2 = 0.0
    if name in FUZZY1:
        dkp1, dkd1 = ref_flr(e1, e2, g["flr1"]["kp"], g["flr1"]["kd"])
    u_pd1 = (g["kp1"] + dkp1) * e1 + (g["kd1"] + dkd1) * e2
    mgl = p["m"] * p["g"] * p["l"]
    x3d = u_pd1 * p["I_l"] / p["k"] + x1 + mgl * math.cos(x1) / p["k"]
    e3 = x3d - x3
    e4 = 0.0 - x4
    if name in FUZZY2:
        dkp2, dkd2 = ref_flr(e3, e4, g["flr2"]["kp"], g["flr2"]["kd"])
    u_pd2 = (g["kp2"] + dkp2) * e3 + (g["kd2"] + dkd2) * e4
    u = u_pd2 + u_pd1 * p["I_l"] + mgl * math.cos(x1)
    return u, x3d, dkp1, dkd1, dkp2, dkd2


def ref_step(t: float) -> tuple[float, float]:
    """The paper's step: 1 for t < 10 s, then 0."""
    return (1.0 if t < 10.0 else 0.0), 0.0


def ref_sine(t: float) -> tuple[float, float]:
    return math.sin(t), math.cos(t)


@dataclass
class RefResult:
    cost: float
    diverged: bool
    states: np.ndarray  # (S, 4)
    signals: np.ndarray  # (N, 9): x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2


def reference_episode(
    name: str, gains: dict, plant: dict, x0: Sequence[float],
    reference: Callable[[float], tuple[float, float]], d: np.ndarray | None,
    *, dt: float = 0.005, steps_per_control: int = 10, n_control: int = 200,
    limit: float = 1e6,
) -> RefResult:
    """One episode of the sampled-data loop, docs/method.md §2, in plain Python.

    Cost sample ``|e1(t_n)|`` at every control instant ``t_n = n Tc`` (t = 0 included),
    control from ``x(t_n)``, torque held for ``steps_per_control`` forward-Euler steps,
    each updating every component from the old state. ``d[j] = (d1, d2)`` of Euler step j.
    An episode stops at the first state that is non-finite or exceeds ``limit``.
    """
    tc = steps_per_control * dt
    x = [float(v) for v in x0]
    states = [tuple(x)]
    signals = []
    cost = 0.0
    j = 0
    for n in range(n_control):
        x1d, x1d_dot = reference(n * tc)
        e1 = x1d - x[0]
        cost += abs(e1)
        u, x3d, dkp1, dkd1, dkp2, dkd2 = ref_control(name, x, x1d, x1d_dot, gains, plant)
        signals.append((x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2))
        for _ in range(steps_per_control):
            d1, d2 = (0.0, 0.0) if d is None else (float(d[j, 0]), float(d[j, 1]))
            f = ref_rhs(x, u, d1, d2, plant)
            new = [x[i] + dt * f[i] for i in range(4)]
            if not all(math.isfinite(v) and abs(v) <= limit for v in new):
                return RefResult(math.inf, True, np.array(states), np.array(signals))
            x = new
            states.append(tuple(x))
            j += 1
    return RefResult(cost, False, np.array(states), np.array(signals))


def numpy_uniform(seed: int, n: int, a1: float = 10.0, a2: float | None = None) -> np.ndarray:
    """The disturbance stream drawn with NumPy itself: ``n`` rows of ``(d1, d2)``."""
    a2 = a1 if a2 is None else a2
    rng = np.random.default_rng(seed)
    if a1 == a2:
        return rng.uniform(-a1, a1, size=(n, 2))
    return rng.uniform([-a1, -a2], [a1, a2], size=(n, 2))


# --------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------

from flexjoint import (  # noqa: E402
    CONTROLLERS,
    ControllerSpec,
    Disturbance,
    PlantParams,
    SimConfig,
    control,
    paper_preset,
    simulate,
)
from flexjoint.kernel import integrate  # noqa: E402

TOL = 1e-12


def assert_close(actual: np.ndarray, expected: np.ndarray, tol: float = TOL, what: str = "") -> None:
    """``|a - b| <= tol * max(1, max|b|)`` column by column (NaN must match NaN)."""
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    a2 = actual.reshape(actual.shape[0], -1)
    e2 = expected.reshape(expected.shape[0], -1)
    for c in range(e2.shape[1]):
        a, e = a2[:, c], e2[:, c]
        assert np.array_equal(np.isnan(a), np.isnan(e)), (what, c)
        ok = ~np.isnan(e)
        scale = max(1.0, float(np.max(np.abs(e[ok]), initial=0.0)))
        err = float(np.max(np.abs(a[ok] - e[ok]), initial=0.0))
        assert err <= tol * scale, f"{what} column {c}: error {err:.3e} > {tol} * {scale:.3e}"


def gains_dict(spec: ControllerSpec) -> dict:
    return {
        "kp1": spec.kp1, "kd1": spec.kd1, "kp2": spec.kp2, "kd2": spec.kd2,
        "kp": spec.kp, "kd": spec.kd,
        "flr1": spec.flr1.to_dict() if spec.flr1 else None,
        "flr2": spec.flr2.to_dict() if spec.flr2 else None,
    }


def compare_episode(traj, ref: RefResult, what: str) -> None:
    assert traj.diverged == ref.diverged, what
    if ref.diverged:
        assert traj.cost == math.inf
    else:
        assert abs(traj.cost - ref.cost) <= TOL * max(1.0, ref.cost), (what, traj.cost, ref.cost)
    assert_close(traj.states, ref.states, what=f"{what} states")
    kernel_sig = np.column_stack([traj.signals[c] for c in
                                  ("x1d", "x1d_dot", "e1", "x3d", "u", "dkp1", "dkd1", "dkp2", "dkd2")])
    assert_close(kernel_sig, ref.signals, what=f"{what} signals")


SETUPS = {
    "nominal": dict(x0=(0.0, 0.0, 0.0, 0.0), perturbed=False, seed=1),
    "perturbed": dict(x0=(0.3, -0.4, 0.5, 0.7), perturbed=True, seed=2**63 - 1),
}


@pytest.mark.parametrize("setup", sorted(SETUPS))
@pytest.mark.parametrize("disturbance", ["none", "uniform"])
@pytest.mark.parametrize("reference", ["step", "sine"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_kernel_equals_reference_loop(name, reference, disturbance, setup, spec_paper_values,
                                      perturbed_plant):
    s = SETUPS[setup]
    plant = perturbed_plant if s["perturbed"] else PlantParams()
    # Gains typed from docs/method.md §4.5 for the oracle; the kernel gets the package preset.
    traj = simulate(paper_preset(name), reference=reference, disturbance=disturbance,
                    seed=s["seed"], plant=plant, x0=s["x0"])
    d = numpy_uniform(s["seed"], 2000) if disturbance == "uniform" else None
    ref = reference_episode(name, spec_paper_values, plant.to_dict(), s["x0"],
                            ref_step if reference == "step" else ref_sine, d)
    compare_episode(traj, ref, f"{name}/{reference}/{disturbance}/{setup}")
    if disturbance == "uniform":
        assert np.array_equal(traj.disturbance_values, d[: traj.states.shape[0] - 1])


@pytest.mark.parametrize("name", ["fuzzy-fuzzy", "pd-pd", "single-pd"])
def test_kernel_equals_reference_loop_control_redraw(name, perturbed_plant):
    # A non-diverging single PD (the paper's gains diverge) so the whole episode is compared.
    spec = paper_preset(name)
    if name == "single-pd":
        spec = ControllerSpec("single-pd", kp=10.0, kd=0.0)
    seed = 12345
    traj = simulate(spec, reference="sine", disturbance=Disturbance("uniform", redraw="control"),
                    seed=seed, plant=perturbed_plant, x0=(-0.2, 0.1, 0.0, -0.3))
    d = np.repeat(numpy_uniform(seed, 200), 10, axis=0)
    ref = reference_episode(name, gains_dict(spec), perturbed_plant.to_dict(),
                            (-0.2, 0.1, 0.0, -0.3), ref_sine, d)
    assert not ref.diverged
    compare_episode(traj, ref, f"{name}/control-redraw")


def test_kernel_equals_reference_loop_asymmetric_amplitudes():
    seed = 7
    dist = Disturbance("uniform", amplitude=3.0, amplitude2=25.0)
    spec = paper_preset("fuzzy-fuzzy")
    traj = simulate(spec, disturbance=dist, seed=seed)
    d = numpy_uniform(seed, 2000, 3.0, 25.0)
    assert np.all(np.abs(d[:, 0]) <= 3.0) and np.any(np.abs(d[:, 1]) > 3.0)
    ref = reference_episode("fuzzy-fuzzy", gains_dict(spec), PLANT_DEFAULT, (0, 0, 0, 0), ref_step, d)
    compare_episode(traj, ref, "asymmetric amplitudes")


def test_reference_oracle_is_sensitive():
    """The comparison must notice tiny changes (so the tests above can fail)."""
    spec = paper_preset("fuzzy-fuzzy")
    traj = simulate(spec)
    good = reference_episode("fuzzy-fuzzy", gains_dict(spec), PLANT_DEFAULT, (0, 0, 0, 0), ref_step, None)
    compare_episode(traj, good, "baseline")
    # a relative change of 1e-9 in one plant parameter is caught
    nudged = dict(PLANT_DEFAULT, k=100.0 * (1 + 1e-9))
    bad = reference_episode("fuzzy-fuzzy", gains_dict(spec), nudged, (0, 0, 0, 0), ref_step, None)
    with pytest.raises(AssertionError):
        compare_episode(traj, bad, "nudged k")
    # the cost is the sum over t_0 .. t_199 (not t_1 .. t_200)
    shifted = np.abs(traj.signals["e1"][1:]).sum() + abs(1.0 - traj.states[-1, 0])
    assert abs(shifted - traj.cost) > 1e-3
    assert traj.cost == pytest.approx(np.abs(traj.signals["e1"]).sum(), rel=1e-15)


def test_integrate_per_step_api_is_forward_euler(perturbed_plant):
    rng = np.random.default_rng(0)
    x = np.array([0.1, -0.2, 0.3, 0.4])
    d = rng.uniform(-10, 10, size=(25, 2))
    u = 3.5
    expected = list(x)
    p = perturbed_plant.to_dict()
    for j in range(25):
        f = ref_rhs(expected, u, d[j, 0], d[j, 1], p)
        expected = [expected[i] + 0.005 * f[i] for i in range(4)]
    xk = x.copy()
    diverged = integrate(xk, u, d, perturbed_plant.to_array(), 0.005, 0, 1e6)
    assert not diverged
    np.testing.assert_allclose(xk, expected, rtol=1e-13, atol=1e-14)
    # divergence: returns True and leaves the last valid state in x
    xk = x.copy()
    assert integrate(xk, 1e12, d, perturbed_plant.to_array(), 0.005, 0, 1e6)
    np.testing.assert_array_equal(xk, x)


# ---- Euler and RK4 against solve_ivp on the sampled-data loop -------------------------

def _ivp_sampled_data(spec: ControllerSpec, duration: float) -> np.ndarray:
    from scipy.integrate import solve_ivp

    p = PlantParams().to_dict()
    tc = 0.05
    n_control = round(duration / tc)
    x = np.zeros(4)
    out = [x.copy()]
    for n in range(n_control):
        u = control(x, *ref_step(n * tc), spec).u

        def rhs(_t, y, u=u):
            return ref_rhs(y, u, 0.0, 0.0, p)

        sol = solve_ivp(rhs, (n * tc, (n + 1) * tc), x, method="DOP853", rtol=1e-11, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
        out.append(x.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def ivp_truth():
    duration = 3.0
    return duration, _ivp_sampled_data(paper_preset("pd-pd"), duration)


def _kernel_error(truth: np.ndarray, duration: float, dt: float, integrator: str,
                  column: int | None = None) -> float:
    """Max error at the control instants, over all states (or one state column)."""
    cfg = SimConfig(dt=dt, control_period=0.05, duration=duration, integrator=integrator)
    traj = simulate(paper_preset("pd-pd"), config=cfg)
    spc = cfg.steps_per_control
    at_tn = traj.states[::spc]
    assert at_tn.shape == truth.shape
    err = np.abs(at_tn - truth)
    return float(np.max(err if column is None else err[:, column]))


def test_euler_converges_first_order_to_solve_ivp(ivp_truth):
    duration, truth = ivp_truth
    errs = [_kernel_error(truth, duration, dt, "euler") for dt in (0.005, 0.0025, 0.00125)]
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 1.6 <= r1 <= 2.6, errs
    assert 1.6 <= r2 <= 2.6, errs
    # At the paper's 5 ms the link angle is within 0.0267 rad of the exact sampled-data loop
    # at the control instants (docs/conventions.md); the motor velocity, 20 rad/s at its peak,
    # is off by ~5 rad/s.
    assert round(_kernel_error(truth, duration, 0.005, "euler", column=0), 4) == 0.0267


def test_euler_link_angle_error_on_the_integration_grid():
    # The same comparison on the 5 ms grid (the exact integrator is the solve_ivp loop to 1e-8):
    # 0.0280 rad, the figure docs/conventions.md quotes beside the control-instant one.
    cfg = SimConfig(duration=3.0)
    euler = simulate(paper_preset("pd-pd"), config=cfg)
    exact = simulate(paper_preset("pd-pd"), config=SimConfig(duration=3.0, integrator="exact"))
    err = np.abs(euler.states[:, 0] - exact.states[:, 0])
    assert round(float(err.max()), 4) == 0.0280
    assert round(float(err[::cfg.steps_per_control].max()), 4) == 0.0267


def test_rk4_converges_fourth_order_to_solve_ivp(ivp_truth):
    duration, truth = ivp_truth
    euler = _kernel_error(truth, duration, 0.005, "euler")
    errs = [_kernel_error(truth, duration, dt, "rk4") for dt in (0.005, 0.0025)]
    assert errs[0] < 1e-3 * euler
    assert 10.0 <= errs[0] / errs[1] <= 22.0, errs


def test_exact_integrator_is_the_sampled_data_loop_of_solve_ivp(ivp_truth):
    """``exact`` = the zero-order-hold loop integrated to tolerance, whatever dt is."""
    duration, truth = ivp_truth
    for dt in (0.005, 0.05):  # without disturbance dt only sets the output grid
        assert _kernel_error(truth, duration, dt, "exact") < 1e-8
    assert _kernel_error(truth, duration, 0.005, "rk4") > 10 * _kernel_error(truth, duration, 0.005, "exact")


def test_exact_integrator_holds_each_disturbance_sample_over_its_step():
    from scipy.integrate import solve_ivp

    p = PlantParams().to_dict()
    spec = paper_preset("fuzzy-fuzzy")
    cfg = SimConfig(duration=1.0, integrator="exact")
    traj = simulate(spec, config=cfg, disturbance="uniform", seed=7)
    d = np.random.default_rng(7).uniform(-10.0, 10.0, size=(200, 2))
    x = np.zeros(4)
    for n in range(20):
        u = control(x, *ref_step(n * 0.05), spec).u
        for j in range(10):
            d1, d2 = d[10 * n + j]
            sol = solve_ivp(lambda _t, y, u=u, d1=d1, d2=d2: ref_rhs(y, u, d1, d2, p),
                            (0.0, 0.005), x, method="DOP853", rtol=1e-12, atol=1e-13)
            x = sol.y[:, -1]
    np.testing.assert_allclose(traj.states[-1], x, rtol=0, atol=1e-8)
    assert np.max(np.abs(simulate(spec, config=SimConfig(duration=1.0, integrator="exact")).states[-1] - x)) > 1e-4


def test_exact_integrator_conserves_the_free_oscillation_energy():
    _traj, energy, momentum, _z = _free_oscillation("exact")
    np.testing.assert_allclose(energy, energy[0], rtol=1e-8)
    assert np.max(np.abs(momentum)) < 1e-9


def test_exact_integrator_reports_divergence():
    huge = ControllerSpec("pd-pd", kp1=1e6, kd1=0.0, kp2=1e6, kd2=0.0)
    traj = simulate(huge, config=SimConfig(integrator="exact", duration=1.0))
    assert traj.diverged and traj.cost == math.inf


# ---- exact energy growth of forward Euler (mu = 0, g = 0, u = 0) ----------------------

def _free_oscillation(integrator: str, dt: float = 0.005):
    plant = PlantParams(g=0.0, mu=0.0)
    zero = ControllerSpec("single-pd", kp=0.0, kd=0.0)  # u = 0 * e1 + 0 * e2 = 0 exactly
    # Only the flexible mode: total momentum I_l x2 + I_m x4 = 1*0.3 - 0.3*1 = 0.
    x0 = (0.02, 0.3, -0.05, -1.0)
    cfg = SimConfig(dt=dt, control_period=10 * dt, duration=2000 * dt, integrator=integrator)
    traj = simulate(zero, plant=plant, x0=x0, config=cfg)
    assert not traj.diverged
    assert np.all(traj.signals["u"] == 0.0)
    x = traj.states
    energy = (0.5 * plant.I_l * x[:, 1] ** 2 + 0.5 * plant.I_m * x[:, 3] ** 2
              + 0.5 * plant.k * (x[:, 0] - x[:, 2]) ** 2)
    momentum = plant.I_l * x[:, 1] + plant.I_m * x[:, 3]
    omega = math.sqrt(plant.k * (1.0 / plant.I_l + 1.0 / plant.I_m))
    return traj, energy, momentum, omega * dt


def test_euler_energy_grows_by_exact_factor():
    _traj, energy, momentum, z = _free_oscillation("euler")
    n = np.arange(energy.size)
    expected = energy[0] * (1.0 + z * z) ** n
    np.testing.assert_allclose(energy, expected, rtol=1e-9)
    assert energy[-1] / energy[0] > 1e4  # the growth is large: the test is not vacuous
    assert np.max(np.abs(momentum)) < 1e-9


def test_rk4_nearly_conserves_energy():
    _traj, energy, momentum, z = _free_oscillation("rk4")
    # RK4 amplification of a mode i*omega: |1 + h + h^2/2 + h^3/6 + h^4/24|, h = i z.
    r2 = (1.0 - z**2 / 2 + z**4 / 24) ** 2 + (z - z**3 / 6) ** 2
    n = np.arange(energy.size)
    np.testing.assert_allclose(energy, energy[0] * r2 ** n, rtol=1e-9)
    assert abs(energy[-1] / energy[0] - 1.0) < 1e-4
    assert np.max(np.abs(momentum)) < 1e-9


# ---- each specialization of the one loop source has its own cache entry ----------------

def _cache_index(dispatcher) -> str | None:
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    return getattr(cache_file, "_index_path", None)


def test_specializations_do_not_share_a_cache_entry():
    from flexjoint.controllers import CASCADE
    from flexjoint.kernel import SINGLE_LINK, compiled_kernel

    paths = [_cache_index(compiled_kernel(SINGLE_LINK, CASCADE, name)) for name in ("euler", "rk4", "exact")]
    assert None not in paths and len(set(paths)) == 3
