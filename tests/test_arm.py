"""The n-link arm (flexjoint.arm) against independent computations.

* the paper's single-link plant and law (``plant_rhs``, ``control_law``, ``simulate``) for n = 1, bit for bit;
* the SymPy Lagrangian (D, Christoffel C, g) for n = 1, 2, 3;
* the plain-Python Newton–Euler oracle of ``tests/arm_reference.py`` (plant, cascade, whole episodes);
* ``solve_ivp`` (energy conservation) and the exact Euler energy factor;
* finite differences, the single-link analysis, one-period simulations (linearization and maps).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from arm_reference import Arm, cascade, energy, episode, rhs, step_reference
from flexjoint import ControllerSpec, Disturbance, PlantParams, paper_preset, simulate
from flexjoint.analysis import discretize, linearize
from flexjoint.arm import (
    ARM_CONTROLLERS,
    ARM_FIELDS,
    ARM_PRESETS,
    ARM_SIGNALS,
    JOINT_GAIN_FIELDS,
    N_JOINT_GAINS,
    ArmGains,
    ArmParams,
    arm_cascade_law,
    arm_cascade_law_for,
    arm_control,
    arm_dynamics,
    arm_energy,
    arm_gain_names,
    arm_model_terms,
    arm_model_terms_for,
    arm_model_terms_n,
    arm_offset,
    arm_param_size,
    arm_rhs,
    arm_rhs_for,
    arm_rhs_n,
    arm_terms,
    arm_work_size,
    load_arm,
    load_arm_gains,
)
from flexjoint.arm.analysis import (
    arm_discretize,
    arm_equilibrium,
    arm_is_stable_batch,
    arm_linearize,
    arm_spectral_radius_batch,
    effective_arm_gains_batch,
)
from flexjoint.arm.params import LC, B, I, J, K, L, M
from flexjoint.arm.symbolic import lagrangian_model
from flexjoint.controllers import GAIN_FIELDS, control_law, fuzzy_domain_array
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.plant import plant_rhs

SETTINGS = settings(max_examples=40, deadline=None)
DOM = fuzzy_domain_array()
TWO = ArmParams.preset("two-link")

positive = st.floats(0.05, 5.0)


@st.composite
def plants(draw) -> PlantParams:
    """Single-link plants with a positive inertia about the centre of mass (I_l > m l²)."""
    m, l = draw(positive), draw(st.floats(0.05, 1.0))
    return PlantParams(g=draw(st.floats(0.0, 20.0)), m=m, l=l, I_l=m * l * l + draw(st.floats(1e-3, 5.0)),
                       I_m=draw(positive), k=draw(st.floats(1.0, 300.0)), mu=draw(st.floats(0.0, 2.0)))


states = st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4)


def random_arm(rng: np.random.Generator, n: int, b_zero: bool = False) -> ArmParams:
    l = rng.uniform(0.3, 1.5, n)
    return ArmParams(
        m=rng.uniform(0.3, 3.0, n), l=l, lc=l * rng.uniform(0.1, 1.0, n), I=rng.uniform(0.01, 1.0, n),
        J=rng.uniform(0.05, 1.0, n), K=rng.uniform(20.0, 300.0, n), B=np.zeros(n) if b_zero else rng.uniform(0, 1, n),
        g=float(rng.uniform(0.0, 12.0)),
    )


def oracle_arm(arm: ArmParams) -> Arm:
    return Arm(**{f: list(getattr(arm, f)) for f in ARM_FIELDS}, g=arm.g)


def oracle_gains(g: ArmGains) -> list[dict]:
    out = []
    for i in range(g.n):
        j = {"kp1": g.kp1[i], "kd1": g.kd1[i], "kp2": g.kp2[i], "kd2": g.kd2[i]}
        for f in ("flr1", "flr2"):
            b = getattr(g, f)
            j[f] = {"kp": (0.0, 0.0), "kd": (0.0, 0.0)} if b is None else {"kp": b[i].kp, "kd": b[i].kd}
        out.append(j)
    return out


def random_gains(rng: np.random.Generator, name: str, n: int) -> ArmGains:
    from flexjoint.controllers import FLRBounds

    def bounds() -> tuple[FLRBounds, ...]:
        return tuple(FLRBounds(kp=tuple(rng.uniform(-15, 15, 2)), kd=tuple(rng.uniform(-3, 3, 2))) for _ in range(n))

    return ArmGains(name=name, kp1=rng.uniform(10, 100, n), kd1=rng.uniform(2, 20, n), kp2=rng.uniform(10, 150, n),
                    kd2=rng.uniform(1, 10, n), flr1=bounds(), flr2=bounds())


def rhs_of(x, u, d, arm: ArmParams) -> np.ndarray:
    out = np.empty(4 * arm.n)
    arm_rhs(np.asarray(x, float), np.asarray(u, float), np.asarray(d, float), arm.to_array(),
            np.empty(arm_work_size(arm.n)), out)
    return out


def pieces_episode(
    gains: ArmGains, plant: ArmParams, x0, ref_rows, d=None, model: ArmParams | None = None,
    n_control: int = 200, dt: float = 0.005, spc: int = 10, limit: float = 1e6,
):
    """The sampled-data loop in Python around the compiled arm_rhs and arm_cascade_law."""
    n = plant.n
    p = plant.to_array()
    mdl = p if model is None else model.to_array()
    ga = gains.to_array()
    work = np.empty(arm_work_size(n))
    f = np.empty(4 * n)
    u = np.empty(n)
    sig = np.empty((n, len(ARM_SIGNALS)))
    x = np.array(x0, dtype=float)
    states, torques, signals = [x.copy()], [], []
    cost = np.zeros(n)
    j = 0
    for k in range(n_control):
        r = ref_rows(k * spc * dt)
        cost += np.abs(r[:, 0] - x[:n])
        arm_cascade_law(gains.mode, x, r, ga, mdl, DOM, work, u, sig)
        torques.append(u.copy())
        signals.append(sig.copy())
        for _ in range(spc):
            arm_rhs(x, u, np.zeros(2 * n) if d is None else d[j], p, work, f)
            new = x + dt * f
            if not np.all(np.abs(new) <= limit):
                return math.inf, True, np.array(states), np.array(torques), np.array(signals)
            x = new
            states.append(x.copy())
            j += 1
    return float(cost.sum()), False, np.array(states), np.array(torques), np.array(signals)


def rows(target) -> callable:
    r = np.zeros((len(target), 5))
    r[:, 0] = target
    return lambda t: r


# --------------------------------------------------------------------------- parameters


def test_two_link_preset_is_two_paper_links():
    p = PlantParams()
    assert TWO.n == 2 and ARM_PRESETS == ("two-link",)
    assert TWO.m == (p.m, p.m) and TWO.lc == (p.l, p.l) and TWO.l == (2 * p.l, 2 * p.l)
    assert (TWO.J, TWO.K, TWO.B, TWO.g) == ((p.I_m, p.I_m), (p.k, p.k), (p.mu, p.mu), p.g)
    for i in range(2):
        assert TWO.I[i] + TWO.m[i] * TWO.lc[i] * TWO.lc[i] == p.I_l
        assert TWO.I[i] == pytest.approx(p.I_l - p.m * p.l**2, rel=1e-15)
    assert load_arm("two-link") == TWO


def test_packed_layout():
    a = TWO.to_array()
    expected = [2, 9.8, *TWO.m, *TWO.l, *TWO.lc, *TWO.I, *TWO.J, *TWO.K, *TWO.B]
    np.testing.assert_array_equal(a, expected)
    assert a.size == arm_param_size(2) == 16
    assert ARM_FIELDS == ("m", "l", "lc", "I", "J", "K", "B")
    for name, f in zip(ARM_FIELDS, (M, L, LC, I, J, K, B), strict=True):
        assert a[arm_offset(f, 2) + 1] == getattr(TWO, name)[1]
    assert ArmParams.from_array(a) == TWO
    with pytest.raises(ParameterError):
        ArmParams.from_array(a[:-1])


@given(plant=plants())
@SETTINGS
def test_from_single_link_reproduces_the_joint_inertia_exactly_when_a_double_can(plant):
    arm = ArmParams.from_single_link(plant)
    assert arm.n == 1 and arm.lc == (plant.l,) and arm.l == (2 * plant.l,)
    a = plant.m * plant.l * plant.l
    total = arm.I[0] + a
    # brute force: does any double within 64 ulps of I_l - m l² give I_l exactly?
    reachable = False
    for toward in (math.inf, 0.0):
        v = plant.I_l - a
        for _ in range(64):
            reachable |= v + a == plant.I_l
            v = math.nextafter(v, toward)
    assert (total == plant.I_l) == reachable
    assert abs(total - plant.I_l) <= math.ulp(plant.I_l)
    assert arm.I[0] == pytest.approx(plant.I_l - a, rel=1e-14)


def test_papers_link_is_reproduced_exactly():
    arm = ArmParams.from_single_link(PlantParams())
    assert arm.I[0] + arm.m[0] * arm.lc[0] * arm.lc[0] == PlantParams().I_l


def test_from_single_link_refuses_impossible_inertia():
    with pytest.raises(ParameterError, match="I_l"):
        ArmParams.from_single_link(PlantParams(I_l=0.1))
    with pytest.raises(ParameterError, match="lc"):
        ArmParams.from_single_link(PlantParams(), l=0.1)


@pytest.mark.parametrize("name", ARM_FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0, "1.0", None, True])
def test_invalid_values_rejected_with_their_name(name, bad):
    with pytest.raises(ParameterError, match=rf"\b{name}\[2\]"):
        TWO.replace(**{name: (getattr(TWO, name)[0], bad)})


@pytest.mark.parametrize("name", [f for f in ARM_FIELDS if f != "B"])
def test_zero_rejected_except_friction(name):
    with pytest.raises(ParameterError, match=rf"\b{name}\[1\]"):
        TWO.replace(**{name: (0.0, getattr(TWO, name)[1])})
    assert TWO.replace(B=(0.0, 0.0), g=0.0).B == (0.0, 0.0)


def test_structure_errors():
    with pytest.raises(ParameterError, match="lengths"):
        TWO.replace(m=(1.0, 1.0, 1.0))
    with pytest.raises(ParameterError, match="empty"):
        TWO.replace(m=())
    with pytest.raises(ParameterError, match="sequence"):
        TWO.replace(m=1.0)
    with pytest.raises(ParameterError, match="exceeds"):
        TWO.replace(lc=(0.9, 0.4))
    with pytest.raises(ParameterError, match="g"):
        TWO.replace(g=-1.0)
    with pytest.raises(ConfigError):
        TWO.replace(mass=(1.0, 1.0))
    assert ArmParams.stack(TWO, ArmParams.from_single_link()).n == 3
    with pytest.raises(ConfigError):
        ArmParams.preset("three-link")


def write(tmp_path, text: str):
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    return path


ARM_TOML = """
[arm]
g = 9.81
m = [1.0, 0.8, 0.5]
l = [0.8, 0.6, 0.4]
lc = [0.4, 0.3, 0.2]
I = [0.6, 0.4, 0.3]
J = [0.4, 0.3, 0.2]
K = [100.0, 80.0, 60.0]
B = [0.1, 0.0, 0.05]
"""


def test_arm_file_round_trip(tmp_path):
    arm = load_arm(write(tmp_path, ARM_TOML))
    assert arm.n == 3 and arm.g == 9.81 and arm.B == (0.1, 0.0, 0.05)
    assert ArmParams.from_mapping(arm.to_dict()) == arm
    assert load_arm(write(tmp_path, ARM_TOML.replace("g = 9.81\n", ""))).g == 9.8


@pytest.mark.parametrize(("text", "error", "match"), [
    (ARM_TOML.replace("B = [", "mu = 1\nB = ["), ConfigError, "unknown key"),
    (ARM_TOML + "\n[gains]\nkp1 = 1\n", ConfigError, "unknown key"),
    (ARM_TOML.replace("K = [100.0, 80.0, 60.0]\n", ""), ConfigError, "missing K"),
    ("m = [1.0]\n", ConfigError, "unknown key"),
    ("", ConfigError, "no \\[arm\\] table"),
    ("[arm\n", ConfigError, "not valid TOML"),
    (ARM_TOML.replace("J = [0.4, 0.3, 0.2]", "J = [0.4, -0.3, 0.2]"), ParameterError, r"J\[2\]"),
    (ARM_TOML.replace("J = [0.4, 0.3, 0.2]", "J = [0.4, 0.3]"), ParameterError, "lengths"),
    (ARM_TOML.replace("J = [0.4, 0.3, 0.2]", 'J = "0.2"'), ParameterError, "sequence"),
])
def test_bad_arm_files(tmp_path, text, error, match):
    with pytest.raises(error, match=match):
        load_arm(write(tmp_path, text))


def test_missing_arm_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_arm(tmp_path / "nope.toml")


# --------------------------------------------------------------------------- dynamics, n = 1


@given(plant=plants(), x=states, u=st.floats(-50, 50), d=st.lists(st.floats(-10, 10), min_size=2, max_size=2))
@SETTINGS
def test_one_link_equals_the_papers_plant_bit_for_bit(plant, x, u, d):
    arm = ArmParams.from_single_link(plant)
    expected = plant_rhs(*x, u, *d, plant.to_array())
    got = rhs_of(x, [u], d, arm)
    if arm.I[0] + arm.m[0] * arm.lc[0] * arm.lc[0] == plant.I_l:
        assert tuple(got) == tuple(expected)
    else:  # I_l not reachable as a double sum (see from_single_link): one ulp in the inertia
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14 * max(1.0, np.max(np.abs(expected))))


def test_one_link_with_an_unrounded_inertia_agrees_to_1e14():
    # I = I_l - m lc² as typed: I + m lc² may differ from I_l in the last place, nothing more.
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(200):
        p = PlantParams(m=rng.uniform(0.5, 2), l=rng.uniform(0.1, 0.5), I_l=rng.uniform(1, 3), I_m=rng.uniform(0.1, 1),
                        k=rng.uniform(10, 200), mu=rng.uniform(0, 1))
        arm = ArmParams(m=(p.m,), l=(1.0,), lc=(p.l,), I=(p.I_l - p.m * p.l**2,), J=(p.I_m,), K=(p.k,), B=(p.mu,),
                        g=p.g)
        x = rng.normal(size=4) * 2
        a = rhs_of(x, [1.0], [0.3, -0.2], arm)
        b = np.array(plant_rhs(*x, 1.0, 0.3, -0.2, p.to_array()))
        worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))))
    assert worst < 1e-14


# --------------------------------------------------------------------------- dynamics, general n


@pytest.mark.parametrize("n", [1, 2, 3])
def test_specialized_paths_equal_the_general_path_and_the_dispatcher(n):
    rng = np.random.default_rng(n)
    for _ in range(50):
        arm = random_arm(rng, n)
        p = arm.to_array()
        x, u, d = rng.normal(size=4 * n) * 2, rng.normal(size=n) * 10, rng.normal(size=2 * n)
        w1, w2, w3 = np.empty(arm_work_size(n)), np.empty(arm_work_size(n)), np.empty(arm_work_size(n))
        a, b, c = np.empty(4 * n), np.empty(4 * n), np.empty(4 * n)
        arm_rhs_for(n)(x, u, d, p, w1, a)
        arm_rhs_n(x, u, d, p, w2, b)
        arm_rhs(x, u, d, p, w3, c)
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(a, c)
        arm_model_terms_for(n)(x, p, w1)
        arm_model_terms_n(x, p, w2)
        arm_model_terms(x, p, w3)
        np.testing.assert_allclose(w1[: n * n + 2 * n], w2[: n * n + 2 * n], rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(w1[: n * n + 2 * n], w3[: n * n + 2 * n])
        g = random_gains(rng, "fuzzy-fuzzy", n)
        r = rng.normal(size=(n, 5))
        outs = []
        for law in (arm_cascade_law_for(n), arm_cascade_law):
            u_out, sig = np.empty(n), np.empty((n, 5))
            law(g.mode, x, r, g.to_array(), p, DOM, np.empty(arm_work_size(n)), u_out, sig)
            outs.append((u_out, sig))
        np.testing.assert_array_equal(outs[0][0], outs[1][0])
        np.testing.assert_array_equal(outs[0][1], outs[1][1])


@pytest.mark.parametrize("n", [1, 2, 3])
def test_compiled_terms_equal_the_sympy_lagrangian(n):
    sm = lagrangian_model(n)
    rng = np.random.default_rng(10 + n)
    for _ in range(20):
        arm = random_arm(rng, n)
        q, qd = rng.normal(size=n) * 2, rng.normal(size=n) * 3
        d_sym, c_sym, g_sym = sm.evaluate(q, qd, arm)
        t = arm_terms(q, qd, arm)
        np.testing.assert_allclose(t.D, d_sym, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(t.Cqdot, c_sym @ qd, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(t.g, g_sym, rtol=1e-12, atol=1e-12)
        x, u, d = np.concatenate([q, qd, rng.normal(size=2 * n)]), rng.normal(size=n), rng.normal(size=2 * n)
        qdd = np.linalg.solve(d_sym, -(c_sym @ qd) - g_sym - np.asarray(arm.K) * (q - x[2 * n:3 * n])) + d[:n]
        np.testing.assert_allclose(rhs_of(x, u, d, arm)[n:2 * n], qdd, rtol=1e-11, atol=1e-11)


def test_sympy_coriolis_is_christoffel_form():
    # Ḋ − 2C is skew-symmetric for the Christoffel C (passivity of the rigid part).
    import sympy as sp

    sm = lagrangian_model(2)
    ddot = sp.Matrix(2, 2, lambda a, b: sum(sp.diff(sm.D[a, b], qi) * vi for qi, vi in zip(sm.q, sm.qdot, strict=True)))
    s = ddot - 2 * sm.C
    assert sp.simplify(s + s.T) == sp.zeros(2, 2)
    assert sm.D[0, 0].free_symbols.isdisjoint({sm.q[0]})  # D does not depend on q1


@pytest.mark.parametrize("n", [1, 2, 3])
def test_rhs_equals_the_newton_euler_oracle(n):
    rng = np.random.default_rng(20 + n)
    for _ in range(30):
        arm = random_arm(rng, n)
        x, u, d = rng.normal(size=4 * n) * 2, rng.normal(size=n) * 10, rng.normal(size=2 * n)
        expected = np.array(rhs(list(x), list(u), list(d), oracle_arm(arm)))
        np.testing.assert_allclose(rhs_of(x, u, d, arm), expected, rtol=1e-12, atol=1e-11)
        assert arm_energy(x, arm) == pytest.approx(energy(list(x), oracle_arm(arm)), rel=1e-12, abs=1e-12)


def test_mass_matrix_symmetric_positive_definite():
    rng = np.random.default_rng(5)
    for n in (2, 3, 4):
        for _ in range(20):
            arm = random_arm(rng, n)
            dm = arm_terms(rng.normal(size=n) * 3, rng.normal(size=n), arm).D
            np.testing.assert_allclose(dm, dm.T, rtol=1e-14, atol=1e-14)
            assert np.all(np.linalg.eigvalsh(dm) > 0)


def test_rhs_does_not_read_stale_scratch_and_needs_no_more():
    rng = np.random.default_rng(6)
    for n in (1, 2, 3, 5):
        arm = random_arm(rng, n)
        x, u, d = rng.normal(size=4 * n), rng.normal(size=n), rng.normal(size=2 * n)
        clean = rhs_of(x, u, d, arm)
        work = np.full(arm_work_size(n) + 4, np.nan)  # guard cells past the documented size
        out = np.empty(4 * n)
        arm_rhs(x, u, d, arm.to_array(), work[: arm_work_size(n)], out)
        np.testing.assert_array_equal(out, clean)
        assert np.all(np.isnan(work[arm_work_size(n):]))


def test_arm_dynamics_validates_shapes():
    assert arm_dynamics(np.zeros(8), np.zeros(2), TWO).shape == (8,)
    for bad in (dict(x=np.zeros(7), u=np.zeros(2)), dict(x=np.zeros(8), u=np.zeros(3)),
                dict(x=np.zeros(8), u=np.zeros(2), d=np.zeros(2)), dict(x="abc", u=np.zeros(2))):
        with pytest.raises(ParameterError):
            arm_dynamics(params=TWO, **bad)
    with pytest.raises(ParameterError):
        arm_dynamics(np.zeros(8), np.zeros(2), PlantParams())


# --------------------------------------------------------------------------- energy


@pytest.mark.parametrize("n", [2, 3])
def test_energy_conserved_without_friction_input_and_disturbance(n):
    rng = np.random.default_rng(30 + n)
    arm = random_arm(rng, n, b_zero=True)
    x0 = rng.normal(size=4 * n) * 0.5
    e0 = arm_energy(x0, arm)
    sol = solve_ivp(lambda t, x: arm_dynamics(x, np.zeros(n), arm), (0.0, 2.0), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    drift = max(abs(arm_energy(sol.sol(t), arm) - e0) for t in np.linspace(0.0, 2.0, 21))
    scale = e0 - arm_energy(np.zeros(4 * n), arm) + 1.0
    assert drift < 1e-9 * scale


def euler_energy_gain(arm: ArmParams, x0: np.ndarray, dt: float, duration: float) -> float:
    x = x0.copy()
    for _ in range(round(duration / dt)):
        x = x + dt * rhs_of(x, np.zeros(arm.n), np.zeros(2 * arm.n), arm)
    return arm_energy(x, arm) - arm_energy(x0, arm)


def test_euler_energy_drift_is_first_order():
    arm = TWO.replace(B=(0.0, 0.0))
    x0 = np.array([0.3, -0.5, 0.35, -0.45, 1.0, -2.0, 0.5, 1.0])
    gains = [euler_energy_gain(arm, x0, dt, 0.25) for dt in (0.0025, 0.00125, 0.000625)]
    assert all(g > 0 for g in gains)  # forward Euler pumps energy in
    ratios = [gains[0] / gains[1], gains[1] / gains[2]]
    assert all(1.9 < r < 2.5 for r in ratios), ratios


def test_euler_energy_factor_of_the_one_link_flexible_mode():
    # g = 0, B = 0, u = 0, I_l q̇ + J θ̇ = 0: each Euler step multiplies E by exactly 1 + ω² dt².
    plant = PlantParams(g=0.0, mu=0.0)
    arm = ArmParams.from_single_link(plant)
    omega2 = plant.k * (1 / plant.I_l + 1 / plant.I_m)
    x = np.array([0.1, plant.I_m * 0.5, -0.1, -plant.I_l * 0.5])
    e = arm_energy(x, arm)
    for _ in range(50):
        x = x + 0.005 * rhs_of(x, [0.0], [0.0, 0.0], arm)
        e_new = arm_energy(x, arm)
        assert e_new / e == pytest.approx(1 + omega2 * 0.005**2, rel=1e-9)
        e = e_new


# --------------------------------------------------------------------------- control law


def test_gain_layout_names():
    assert tuple(f for f in GAIN_FIELDS if f not in ("kp", "kd")) == JOINT_GAIN_FIELDS
    assert N_JOINT_GAINS == 12 and ARM_SIGNALS == ("theta_d", "dkp1", "dkd1", "dkp2", "dkd2")
    g = random_gains(np.random.default_rng(0), "fuzzy-fuzzy", 3)
    packed = g.to_array()
    names = arm_gain_names(3)
    assert packed.size == len(names) == 36
    flat = g.flat()
    for k, name in enumerate(names):
        assert packed[k] == flat[name]
    assert packed[1 * 12 + JOINT_GAIN_FIELDS.index("flr2_kd_u")] == g.flr2[1].kd[1]
    assert ArmGains.from_flat("fuzzy-fuzzy", flat, 3) == g
    assert ArmGains(name="pd-pd", kp1=(1, 2), kd1=(1, 2), kp2=(1, 2), kd2=(1, 2)).to_array()[4:12].tolist() == [0] * 8


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_one_link_law_equals_the_papers_law_bit_for_bit(name):
    rng = np.random.default_rng(ARM_CONTROLLERS.index(name))
    exact = 0
    for trial in range(300):
        spec = paper_preset(name)
        if trial % 2 == 0:
            spec = ControllerSpec.from_flat(name, random_gains(rng, name, 1).joint(1).flat())
        plant = PlantParams(m=rng.uniform(0.5, 2), l=rng.uniform(0.1, 0.5), I_l=rng.uniform(1, 3),
                            k=rng.uniform(10, 200)) if trial % 3 else PlantParams()
        arm = ArmParams.from_single_link(plant)
        x = rng.normal(size=4) * 3
        r = rng.normal(size=2) * 2
        expected = control_law(spec.mode, *x, r[0], r[1], spec.to_array(), plant.to_array(), DOM)
        out = arm_control(x, [[r[0], r[1]]], ArmGains._from_joints(name, [spec]), arm)
        got = (out.u[0], out.theta_d[0], out.dkp1[0], out.dkd1[0], out.dkp2[0], out.dkd2[0])
        if arm.I[0] + arm.m[0] * arm.lc[0] * arm.lc[0] == plant.I_l:
            exact += 1
            assert got == tuple(expected)
        else:  # one ulp in the inertia (see from_single_link)
            np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-12)
    assert exact > 250


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_law_equals_the_oracle_cascade_with_model_mismatch(name, n):
    rng = np.random.default_rng(100 + n)
    for _ in range(20):
        plant_model = random_arm(rng, n)
        g = random_gains(rng, name, n)
        x = rng.normal(size=4 * n)
        ref = rng.normal(size=(n, 5))
        out = arm_control(x, ref, g, plant_model)
        u, sig = cascade(name, list(x), ref[:, :2].tolist(), oracle_gains(g), oracle_arm(plant_model))
        np.testing.assert_allclose(out.u, u, rtol=1e-12, atol=1e-10)
        got = np.column_stack([out.theta_d, out.dkp1, out.dkd1, out.dkp2, out.dkd2])
        np.testing.assert_allclose(got, np.array(sig), rtol=1e-12, atol=1e-12)
        assert ref[:, 2:].any()  # columns 2-4 are passed and ignored by the cascade
        np.testing.assert_array_equal(arm_control(x, ref[:, :2], g, plant_model).u, out.u)


def test_unused_regulators_report_zero():
    g = random_gains(np.random.default_rng(1), "pd-pd", 2)
    x = np.random.default_rng(2).normal(size=8)
    for name, (f1, f2) in {"pd-pd": (0, 0), "fuzzy-pd": (1, 0), "pd-fuzzy": (0, 1), "fuzzy-fuzzy": (1, 1)}.items():
        out = arm_control(x, [1.0, 0.5], g.with_controller(name), TWO)
        assert (np.any(out.dkp1 != 0) or np.any(out.dkd1 != 0)) == bool(f1)
        assert (np.any(out.dkp2 != 0) or np.any(out.dkd2 != 0)) == bool(f2)


def test_gains_validation(tmp_path):
    with pytest.raises(ConfigError, match="unknown arm controller"):
        ArmGains(name="single-pd", kp1=(1,), kd1=(1,), kp2=(1,), kd2=(1,))
    with pytest.raises(ConfigError, match="one value per joint"):
        ArmGains(name="pd-pd", kp1=(1, 2), kd1=(1,), kp2=(1, 2), kd2=(1, 2))
    with pytest.raises(ConfigError, match="needs flr1"):
        ArmGains(name="fuzzy-pd", kp1=(1,), kd1=(1,), kp2=(1,), kd2=(1,))
    with pytest.raises(ConfigError, match="2 joints"):
        ArmGains(
            name="fuzzy-fuzzy", kp1=(1,), kd1=(1,), kp2=(1,), kd2=(1,),
            flr1={"kp": [[1, 2], [1, 2]], "kd": [[1, 2], [1, 2]]}, flr2={"kp": [[1, 2]], "kd": [[1, 2]]})
    with pytest.raises(ParameterError):
        ArmGains(name="pd-pd", kp1=(math.nan,), kd1=(1,), kp2=(1,), kd2=(1,))
    for name in ARM_CONTROLLERS:
        g = ArmGains.preset(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(g.to_toml(), encoding="utf-8")
        assert load_arm_gains(path, name) == g == load_arm_gains("two-link", name)
    path = tmp_path / "bad.toml"
    for text, match in (("kp1 = [1]\nkd1 = [1]\nkp2 = [1]\nkd2 = [1]\nkp = 3\n", "unknown key"),
                        ("kp1 = [1]\nkd1 = [1]\nkp2 = [1]\n", "missing kd2"),
                        ("kp1 = [1]\nkd1 = [1]\nkp2 = [1]\nkd2 = [1]\n[flr1]\nkp = [[1, 2]]\n", "missing kd"),
                        ("kp1 = [1]\nkd1 = [1]\nkp2 = [1]\nkd2 = [1]\n[flr1]\nkp = [[1, 2, 3]]\nkd = [[1, 2]]\n",
                         "pair"),
                        ("kp1 = 1\nkd1 = [1]\nkp2 = [1]\nkd2 = [1]\n", "one value per joint")):
        path.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=match):
            load_arm_gains(path, "fuzzy-fuzzy")


def test_controller_rests_at_the_equilibrium():
    for name in ARM_CONTROLLERS:
        g = ArmGains.preset(name)
        eq = arm_equilibrium(g, TWO, [1.0, 0.5])
        out = arm_control(eq.x, [1.0, 0.5], g, TWO)
        np.testing.assert_allclose(out.u, arm_terms([1.0, 0.5], [0, 0], TWO).g, rtol=1e-13)
        np.testing.assert_allclose(out.theta_d, eq.x[4:6], rtol=1e-14)
        assert eq.residual < 1e-12


# --------------------------------------------------------------------------- episodes


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_episode_equals_the_oracle_loop(name):
    rng = np.random.default_rng(ARM_CONTROLLERS.index(name) + 50)
    g = ArmGains.preset(name)
    d = rng.uniform(-10, 10, size=(600, 4))
    model = TWO.replace(m=(1.4, 1.1), K=(90.0, 110.0))
    x0 = [0.1, -0.2, 0.0, 0.1, 0.0, 0.0, 0.05, 0.0]
    cost, div, states, torques, signals = pieces_episode(g, TWO, x0, rows([1.0, 0.5]), d, model=model, n_control=60)
    ref = episode(name, oracle_gains(g), oracle_arm(TWO), x0, step_reference([1.0, 0.5]), d, oracle_arm(model),
                  n_control=60)
    assert not div and not ref.diverged
    assert cost == pytest.approx(ref.cost, rel=1e-12)
    np.testing.assert_allclose(states, ref.states, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(torques, ref.torques, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(signals, ref.signals, rtol=1e-11, atol=1e-11)


def test_three_link_episode_equals_the_oracle_loop(tmp_path):
    arm = load_arm(write(tmp_path, ARM_TOML))
    g = ArmGains(name="fuzzy-fuzzy", kp1=(30, 30, 30), kd1=(4, 4, 4), kp2=(80, 80, 80), kd2=(6, 6, 6),
                 flr1=(paper_preset().flr1,) * 3, flr2=(paper_preset().flr2,) * 3)
    assert arm_spectral_radius_batch("fuzzy-fuzzy", g.to_array(), arm, [0.5, 0.3, -0.2])[0] < 1
    cost, div, states, _, _ = pieces_episode(g, arm, np.zeros(12), rows([0.5, 0.3, -0.2]), n_control=40)
    assert not div
    ref = episode("fuzzy-fuzzy", oracle_gains(g), oracle_arm(arm), [0.0] * 12, step_reference([0.5, 0.3, -0.2]),
                  n_control=40)
    assert cost == pytest.approx(ref.cost, rel=1e-12)
    np.testing.assert_allclose(states, ref.states, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_one_link_episode_equals_simulate_bit_for_bit(name):
    spec = paper_preset(name)
    dist = Disturbance("uniform")
    traj = simulate(spec, disturbance=dist, seed=7)
    d = dist.sample(7, 2000)
    cost, div, states, torques, signals = pieces_episode(
        ArmGains._from_joints(name, [spec]), ArmParams.from_single_link(), np.zeros(4), rows([1.0]), d)
    assert not div
    np.testing.assert_array_equal(states, traj.states)
    np.testing.assert_array_equal(torques[:, 0], traj.signals["u"])
    np.testing.assert_array_equal(signals[:, 0, 0], traj.signals["x3d"])
    assert cost == traj.metrics.cost


def test_divergence_is_reported_like_the_oracle():
    g = ArmGains(name="pd-pd", kp1=(50, 50), kd1=(10, 10), kp2=(100, 100), kd2=(30, 30))  # sampled motor loop unstable
    cost, div, states, _, _ = pieces_episode(g, TWO, np.zeros(8), rows([1.0, 0.5]))
    ref = episode("pd-pd", oracle_gains(g), oracle_arm(TWO), [0.0] * 8, step_reference([1.0, 0.5]))
    assert div and ref.diverged and math.isinf(cost) and math.isinf(ref.cost)
    assert len(states) == len(ref.states)


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_default_gains_track_the_documented_step(name):
    from flexjoint.metrics import step_metrics

    cost, div, states, _, _ = pieces_episode(ArmGains.preset(name), TWO, np.zeros(8), rows([1.0, 0.5]))
    t = np.arange(len(states)) * 0.005
    assert not div and cost < 7.0
    for i, target in enumerate((1.0, 0.5)):
        overshoot, settling = step_metrics(t[:-1], states[:-1, i], target, 0.0)
        assert overshoot <= 5.0 and settling is not None and settling < 1.0
        assert abs(states[-1, i] - target) < 1e-3


# --------------------------------------------------------------------------- analysis


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_one_link_linearization_equals_the_single_link_analysis(name):
    spec = paper_preset(name)
    lin = arm_linearize(ArmGains._from_joints(name, [spec]), ArmParams.from_single_link(), [1.0])
    ref = linearize(spec, PlantParams(), 1.0)
    np.testing.assert_allclose(lin.A, ref.A, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(lin.B[:, 0], ref.B, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(lin.K[0], ref.K, rtol=1e-12, atol=1e-10)
    for method in ("zoh", "euler", "rk4"):
        assert arm_discretize(lin, method).spectral_radius == pytest.approx(discretize(ref, method).spectral_radius,
                                                                          rel=1e-10)


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_exact_jacobians_match_finite_differences(name):
    rng = np.random.default_rng(7)
    for n in (2, 3):
        arm = random_arm(rng, n)
        lin = arm_linearize(random_gains(rng, name, n), arm, rng.uniform(-1, 1, n))
        assert lin.K_method == "exact"
        scale = max(1.0, float(np.max(np.abs(lin.K))))
        assert lin.fd_error["A"] < 1e-5 and lin.fd_error["B"] < 1e-6 and lin.fd_error["K"] < 1e-6 * scale


def test_model_mismatch_equilibrium_and_linearization():
    model = TWO.replace(m=(1.4, 1.1))
    g = ArmGains.preset("fuzzy-fuzzy")
    lin = arm_linearize(g, TWO, [1.0, 0.5], model=model)
    eq = lin.equilibrium
    assert not eq.nominal and eq.residual < 1e-8 and lin.K_method == "finite-difference"
    assert not np.allclose(eq.x[:2], [1.0, 0.5])  # a steady-state offset
    np.testing.assert_allclose(eq.x[[2, 3, 6, 7]], 0.0)


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_sampled_data_map_predicts_one_control_period(method):
    g = ArmGains.preset("pd-pd")
    lin = arm_linearize(g, TWO, [1.0, 0.5])
    dmap = arm_discretize(lin, method)
    x_eq = np.array(lin.equilibrium.x)
    delta = np.random.default_rng(8).normal(size=8)
    eps = 1e-6
    x = x_eq + eps * delta
    u = arm_control(x, [1.0, 0.5], g, TWO).u
    if method == "euler":
        for _ in range(10):
            x = x + 0.005 * rhs_of(x, u, np.zeros(4), TWO)
    else:
        x = solve_ivp(lambda t, y: arm_dynamics(y, u, TWO), (0, 0.05), x, method="DOP853", rtol=1e-13,
                      atol=1e-15).y[:, -1]
    np.testing.assert_allclose((x - x_eq) / eps, dmap.M @ delta, rtol=1e-3, atol=1e-3)


def test_batch_spectral_radius_equals_per_gain_analysis():
    rng = np.random.default_rng(9)
    for name in ("pd-pd", "fuzzy-fuzzy", "pd-fuzzy"):
        gains = [random_gains(rng, name, 2) for _ in range(6)]
        packed = np.stack([gg.to_array() for gg in gains])
        for method in ("euler", "zoh"):
            rho = arm_spectral_radius_batch(name, packed, TWO, [1.0, 0.5], method)
            one = [arm_discretize(arm_linearize(gg, TWO, [1.0, 0.5]), method).spectral_radius for gg in gains]
            np.testing.assert_allclose(rho, one, rtol=1e-10)
        np.testing.assert_array_equal(arm_is_stable_batch(name, packed, TWO, [1.0, 0.5]),
                                      arm_spectral_radius_batch(name, packed, TWO, [1.0, 0.5]) < 1)
    eff = effective_arm_gains_batch("fuzzy-fuzzy", gains[0].to_array())
    lin = arm_linearize(gains[0].with_controller("fuzzy-fuzzy"), TWO, [1.0, 0.5])
    np.testing.assert_allclose(eff[0], lin.gains, rtol=1e-14)


def test_spectral_radius_separates_converging_from_growing_loops():
    good = ArmGains.preset("pd-pd")
    bad = ArmGains(name="pd-pd", kp1=(50, 50), kd1=(10, 10), kp2=(100, 100), kd2=(14, 14))
    rho = arm_spectral_radius_batch("pd-pd", np.stack([good.to_array(), bad.to_array()]), TWO, [1.0, 0.5])
    assert rho[0] < 1 < rho[1]
    for g, grows in ((good, False), (bad, True)):
        eq = arm_equilibrium(g, TWO, [1.0, 0.5])
        x0 = np.array(eq.x) + 1e-4 * np.random.default_rng(1).normal(size=8)
        _, div, states, _, _ = pieces_episode(g, TWO, x0, rows([1.0, 0.5]), n_control=100)
        err0 = np.max(np.abs(states[0] - eq.x))
        err = np.max(np.abs(states[-1] - eq.x)) if not div else math.inf
        assert (err > 10 * err0) == grows


def test_analysis_input_errors():
    g = ArmGains.preset("pd-pd")
    with pytest.raises(ParameterError):
        arm_spectral_radius_batch("pd-pd", np.zeros((2, 13)), TWO, [1.0, 0.5])
    with pytest.raises(ConfigError):
        arm_spectral_radius_batch("pd-pd", g.to_array(), TWO, [1.0, 0.5], "trapezoid")
    with pytest.raises(ConfigError):
        arm_spectral_radius_batch("single-pd", g.to_array(), TWO, [1.0, 0.5])
    with pytest.raises(ParameterError):
        arm_linearize(g, TWO, [1.0])
    with pytest.raises(ParameterError):
        arm_is_stable_batch("pd-pd", g.to_array(), TWO, [1.0, 0.5], margin=1.0)
    with pytest.raises(ParameterError):
        arm_linearize(g, ArmParams.from_single_link(), [1.0])
