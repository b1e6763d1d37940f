"""The n-link arm in the batch kernel and the simulation front end.

Independent references: the plain-Python Newton-Euler oracle ``tests/arm_reference.py``
(episodes, disturbances, model mismatch, divergence), the single-link kernel (n = 1, bit
for bit, real-machine effects on), NumPy's own disturbance stream (``Disturbance.sample``),
``Reference.derivatives`` for the per-joint references, the arm's energy under the
``exact`` integrator, and recomputation of the per-joint metrics from the recorded signals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arm_reference import Arm, episode
from flexjoint import ControllerSpec, Disturbance, Reference, SimConfig, paper_preset, simulate, simulate_batch
from flexjoint.arm import ARM_CONTROLLERS, ARM_FIELDS, ArmGains, ArmParams, arm_energy
from flexjoint.arm.kernel import arm_controller_family, arm_integrate_for, arm_plant_family, arm_step_work_size
from flexjoint.arm.simulate import (
    ArmBatchResult,
    ArmTrajectory,
    arm_control_signal_names,
    arm_disturbance_names,
    arm_state_names,
)
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.integrators import EXACT_RTOL
from flexjoint.kernel import effect_names
from flexjoint.metrics import step_metrics
from flexjoint.scenarios import Scenario

TWO = ArmParams.preset("two-link")
SHORT = SimConfig(duration=3.0)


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


def numpy_disturbance(dist: Disturbance, seed: int, steps: int, n: int) -> np.ndarray:
    """The arm's uniform disturbance from NumPy's own stream: per step, joint by joint, link side first."""
    pairs = dist.sample(seed, steps * n).reshape(steps, n, 2)
    return np.concatenate([pairs[:, :, 0], pairs[:, :, 1]], axis=1)


def three_link() -> ArmParams:
    return ArmParams(m=(1.0, 0.8, 0.5), l=(0.8, 0.6, 0.4), lc=(0.4, 0.3, 0.2), I=(0.6, 0.4, 0.3),
                     J=(0.4, 0.3, 0.2), K=(100.0, 80.0, 60.0), B=(0.1, 0.0, 0.05), g=9.81)


def three_link_gains() -> ArmGains:
    return ArmGains(name="fuzzy-fuzzy", kp1=(30, 30, 30), kd1=(4, 4, 4), kp2=(80, 80, 80), kd2=(6, 6, 6),
                    flr1=(paper_preset().flr1,) * 3, flr2=(paper_preset().flr2,) * 3)


# ------------------------------------------------------------------------ families


def test_families_are_compile_time_specializations():
    assert arm_plant_family(1).name == "arm1" and arm_plant_family(2).name == "arm2"
    assert arm_plant_family(3) is arm_plant_family(7)  # the general family
    assert arm_controller_family(2) is arm_controller_family(2)
    assert arm_controller_family(1).law is not arm_controller_family(2).law
    assert arm_controller_family(5).work_size_sq == 1 and arm_controller_family(2).work_size_sq == 0


# ------------------------------------------------------------------------ oracle episodes


@pytest.mark.parametrize("name", ["pd-pd", "fuzzy-fuzzy"])
def test_two_link_episode_equals_the_oracle_with_disturbance_and_mismatch(name):
    g = ArmGains.preset(name)
    model = TWO.replace(m=(1.4, 1.1), K=(90.0, 110.0))
    dist = Disturbance("uniform")
    x0 = [0.1, -0.2, 0.0, 0.1, 0.0, 0.0, 0.05, 0.0]
    res = simulate_batch(g, plant=TWO, x0=x0, seeds=11, disturbance=dist, config=SHORT, record=True,
                         scenario=Scenario(model_plant=model), reference=[Reference(amplitude=1.0),
                                                                          Reference(amplitude=0.5)])
    d = numpy_disturbance(dist, 11, SHORT.n_steps, 2)
    np.testing.assert_array_equal(res.disturbance_values[0], d)  # the kernel draws NumPy's stream
    ref = episode(name, oracle_gains(g), oracle_arm(TWO), x0, lambda t: [(1.0, 0.0), (0.5, 0.0)], d,
                  oracle_arm(model), n_control=SHORT.n_control)
    tr = res.trajectory(0)
    assert not tr.diverged and not ref.diverged
    assert tr.cost == pytest.approx(ref.cost, rel=1e-12)
    np.testing.assert_allclose(tr.cost_per_joint, ref.cost_per_joint, rtol=1e-12)
    np.testing.assert_allclose(tr.states, ref.states, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(tr.per_joint("u"), ref.torques, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(tr.per_joint("theta_d"), ref.signals[:, :, 0], rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(tr.per_joint("dkp2"), ref.signals[:, :, 3], rtol=1e-11, atol=1e-11)


def test_three_link_episode_equals_the_oracle():
    arm, g = three_link(), three_link_gains()
    target = [0.5, 0.3, -0.2]
    dist = Disturbance("uniform", amplitude=2.0)
    cfg = SimConfig(duration=2.0)
    tr = simulate(g, plant=arm, reference=[Reference(amplitude=a) for a in target], disturbance=dist, seed=3,
                  config=cfg)
    d = numpy_disturbance(dist, 3, cfg.n_steps, 3)
    ref = episode("fuzzy-fuzzy", oracle_gains(g), oracle_arm(arm), [0.0] * 12,
                  lambda t: [(a, 0.0) for a in target], d, n_control=cfg.n_control)
    assert isinstance(tr, ArmTrajectory) and tr.n_joints == 3 and not tr.diverged
    assert tr.cost == pytest.approx(ref.cost, rel=1e-12)
    np.testing.assert_allclose(tr.states, ref.states, rtol=1e-11, atol=1e-11)


def test_divergence_is_reported_like_the_oracle():
    g = ArmGains(name="pd-pd", kp1=(50, 50), kd1=(10, 10), kp2=(100, 100), kd2=(30, 30))  # motor loop unstable
    tr = simulate(g, plant=TWO)
    ref = episode("pd-pd", oracle_gains(g), oracle_arm(TWO), [0.0] * 8, lambda t: [(1.0, 0.0), (0.5, 0.0)])
    assert tr.diverged and ref.diverged and math.isinf(tr.cost)
    assert tr.states.shape == ref.states.shape
    np.testing.assert_allclose(tr.states, ref.states, rtol=1e-9, atol=1e-6)
    assert all(math.isinf(c) for c in tr.cost_per_joint)
    res = simulate_batch(g, plant=TWO)
    assert res.diverged[0] and math.isinf(res.cost[0])


# ------------------------------------------------------------------------ n = 1


@pytest.mark.parametrize("name", ARM_CONTROLLERS)
def test_one_link_arm_episode_equals_the_single_link_kernel_exactly(name):
    spec = paper_preset(name)
    kw = {"disturbance": "uniform", "seed": 5, "reference": Reference("sine")}
    a = simulate(spec, **kw)
    b = simulate(ArmGains._from_joints(name, [spec]), plant=ArmParams.from_single_link(), **kw)
    np.testing.assert_array_equal(b.states, a.states)
    np.testing.assert_array_equal(b.disturbance_values, a.disturbance_values)
    np.testing.assert_array_equal(b.u_1, a.signals["u"])
    np.testing.assert_array_equal(b.theta_d_1, a.signals["x3d"])
    np.testing.assert_array_equal(b.dkp1_1, a.signals["dkp1"])
    assert b.cost == a.cost


def test_one_link_arm_equals_the_single_link_kernel_with_every_effect_on():
    spec = ControllerSpec(name="fuzzy-fuzzy", kp1=20.0, kd1=6.0, kp2=60.0, kd2=3.0, flr1=paper_preset().flr1,
                          flr2=paper_preset().flr2)
    scen = Scenario(torque_limit=40.0, slew_limit=900.0, sensor_noise=(1e-3, 1e-2, 2e-3, 2e-2),
                    quantization=2 * math.pi / 4096, delay=2)
    seeds = np.arange(4)
    a = simulate_batch(spec, seeds=seeds, disturbance="uniform", scenario=scen, record=True)
    b = simulate_batch(ArmGains._from_joints(spec.name, [spec]), plant=ArmParams.from_single_link(), seeds=seeds,
                       disturbance="uniform", scenario=scen, record=True)
    np.testing.assert_array_equal(b.cost, a.cost)
    np.testing.assert_array_equal(b.states, a.states)
    np.testing.assert_array_equal(b.signals, a.signals)
    np.testing.assert_array_equal(b.peak_torque, a.peak_torque)
    np.testing.assert_array_equal(b.energy, a.energy)


# ------------------------------------------------------------------------ effects per joint


def test_effects_act_on_every_joint():
    g = ArmGains.preset("pd-pd")
    scen = Scenario(torque_limit=150.0, delay=2)
    tr = simulate_batch(g, plant=TWO, scenario=scen, config=SHORT, record=True).trajectory(0)
    u, cmd = tr.per_joint("u"), tr.per_joint("u_cmd")
    np.testing.assert_array_equal(u[:2], 0.0)  # zero torque before the delay
    np.testing.assert_array_equal(u[2:], np.clip(cmd[:-2], -150.0, 150.0))
    assert tr.metrics.peak_torque == 150.0


def test_effects_row_layout_for_an_arm():
    from flexjoint.arm.simulate import _arm_effects

    scen = Scenario(torque_limit=10.0, sensor_noise=(1.0, 2.0, 3.0, 4.0), quantization=0.5, delay=1)
    row = _arm_effects(scen, 2)[0]
    names = effect_names(arm_state_names(2))
    assert len(row) == len(names)
    values = dict(zip(names, row.tolist(), strict=True))
    assert values["noise_q_2"] == 1.0 and values["noise_qdot_1"] == 2.0 and values["noise_thetadot_2"] == 4.0
    assert values["torque_limit"] == 10.0 and values["quantization"] == 0.5 and values["delay"] == 1.0


def test_quantized_measurement_moves_the_arm_to_the_grid():
    g = ArmGains.preset("pd-pd")
    fine = simulate_batch(g, plant=TWO, config=SHORT, scenario=Scenario(quantization=1e-9), record=True)
    coarse = simulate_batch(g, plant=TWO, config=SHORT, scenario=Scenario(quantization=0.05), record=True)
    exact = simulate_batch(g, plant=TWO, config=SHORT, record=True)
    np.testing.assert_allclose(fine.states, exact.states, atol=1e-6)
    assert np.max(np.abs(coarse.states - exact.states)) > 1e-3


def numpy_arm_draw(arm: ArmParams, seed: int, pct: dict[str, float]) -> ArmParams:
    """The documented arm randomization, written again with NumPy's own generator.

    Parameter by parameter in g, m, l, I_l, I_m, k, mu order, link by link, one double r of
    Generator(PCG64(SeedSequence(seed, spawn_key=(2,)))) each, factor 1 + f (2 r - 1);
    l scales l and lc together.
    """
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(2,))))
    fields = {"m": ("m",), "l": ("l", "lc"), "I_l": ("I",), "I_m": ("J",), "k": ("K",), "mu": ("B",)}
    values = {f: list(getattr(arm, f)) for f in ARM_FIELDS}
    g = arm.g
    for name in ("g", "m", "l", "I_l", "I_m", "k", "mu"):
        if name not in pct:
            continue
        f = pct[name] / 100.0
        if name == "g":
            g *= 1.0 + f * (2.0 * rng.random() - 1.0)
            continue
        for i in range(arm.n):
            c = 1.0 + f * (2.0 * rng.random() - 1.0)
            for field in fields[name]:
                values[field][i] *= c
    return ArmParams(g=g, **{k: tuple(v) for k, v in values.items()})


def test_randomized_arm_draws_every_link_from_the_episode_plant_stream():
    from flexjoint.scenarios import Randomization

    g = ArmGains.preset("pd-pd")
    seeds = np.array([0, 7, 2**62 + 5])
    res = simulate_batch(g, plant=TWO, seeds=seeds, config=SHORT, scenario="randomized")  # ±20 % on six names
    pct = dict.fromkeys(("m", "l", "I_l", "I_m", "k", "mu"), 20.0)
    drawn = [numpy_arm_draw(TWO, int(s), pct) for s in seeds]
    np.testing.assert_allclose(res.plants, np.stack([a.to_array() for a in drawn]), rtol=1e-15, atol=0)
    np.testing.assert_array_equal(res.model_plants, np.broadcast_to(TWO.to_array(), res.model_plants.shape))
    assert len({tuple(r) for r in res.plants}) == 3 and not np.array_equal(res.plants[0], TWO.to_array())
    # the episode is the nominal-model episode of the drawn arm
    one = simulate_batch(g, plant=[ArmParams.from_array(r) for r in res.plants], seeds=seeds, config=SHORT,
                         scenario=Scenario(model_plant=TWO))
    np.testing.assert_array_equal(res.cost, one.cost)
    # g and one parameter: only those move, g drawn first
    only = simulate_batch(g, plant=TWO, seeds=3, config=SHORT,
                          scenario=Scenario(randomize=Randomization({"g": ("pct", 10.0), "k": ("pct", 5.0)})))
    np.testing.assert_allclose(only.plants[0], numpy_arm_draw(TWO, 3, {"g": 10.0, "k": 5.0}).to_array(),
                               rtol=1e-15, atol=0)
    with pytest.raises(ConfigError, match="percentages"):
        simulate_batch(g, plant=TWO, scenario=Scenario(randomize=Randomization({"k": ("uniform", 90.0, 110.0)})))


@settings(max_examples=40, deadline=None)
@given(pct=st.floats(0.0, 99.0), seed=st.integers(0, 2**63 - 1), n=st.integers(1, 4))
def test_randomized_arms_stay_in_their_box_and_physical(pct, seed, n):
    from flexjoint.arm.simulate import arm_randomize
    from flexjoint.scenarios import Randomization

    arm = ArmParams.stack(*[ArmParams.from_single_link()] * n)
    nominal = arm.to_array()[None, :]
    out = arm_randomize(nominal, Randomization.percent(pct), np.array([seed, seed]), n)
    np.testing.assert_array_equal(out[0], out[1])  # one stream per seed
    f = pct / 100.0
    ratio = out[0] / nominal[0]
    assert np.all(ratio[2:] >= (1.0 - f) * (1 - 1e-15)) and np.all(ratio[2:] <= (1.0 + f) * (1 + 1e-15))
    assert out[0][0] == n and out[0][1] == arm.g  # g is not in the percentage's names
    drawn = ArmParams.from_array(out[0])  # lc <= l and every value positive
    np.testing.assert_array_equal(np.array(drawn.lc) / np.array(drawn.l), np.array(arm.lc) / np.array(arm.l))


def test_model_scale_scales_every_link_of_the_controllers_model():
    g = ArmGains.preset("fuzzy-fuzzy")
    res = simulate_batch(g, plant=TWO, config=SHORT, scenario="mismatch")  # m 1.2, I_l 0.8, I_m 1.2, k 0.8
    model = TWO.replace(m=tuple(1.2 * v for v in TWO.m), I=tuple(0.8 * v for v in TWO.I),
                        J=tuple(1.2 * v for v in TWO.J), K=tuple(0.8 * v for v in TWO.K))
    np.testing.assert_array_equal(res.model_plants[0], model.to_array())
    np.testing.assert_array_equal(res.plants[0], TWO.to_array())
    same = simulate_batch(g, plant=TWO, config=SHORT, scenario=Scenario(model_plant=model))
    np.testing.assert_array_equal(res.cost, same.cost)
    assert res.cost[0] != simulate_batch(g, plant=TWO, config=SHORT).cost[0]
    lengths = simulate_batch(g, plant=TWO, config=SHORT, scenario=Scenario(model_scale={"l": 0.5}))
    half = TWO.replace(l=tuple(0.5 * v for v in TWO.l), lc=tuple(0.5 * v for v in TWO.lc))
    np.testing.assert_array_equal(lengths.model_plants[0], half.to_array())


def test_scenarios_with_a_model_of_the_wrong_plant_are_refused():
    g = ArmGains.preset("pd-pd")
    with pytest.raises(ParameterError, match="model has 1 links"):
        simulate_batch(g, plant=TWO, scenario=Scenario(model_plant=ArmParams.from_single_link()))
    from flexjoint import PlantParams

    with pytest.raises(ConfigError, match="ArmParams"):
        simulate_batch(paper_preset(), scenario=Scenario(model_plant=TWO))
    with pytest.raises(ConfigError, match="must be ArmParams"):
        simulate_batch(g, plant=TWO, scenario=Scenario(model_plant=PlantParams()))


# ------------------------------------------------------------------------ energy


def test_energy_is_conserved_by_the_exact_integrator_to_its_tolerance():
    arm = TWO.replace(B=(0.0, 0.0))
    step = arm_integrate_for(2, "exact")
    x = np.array([0.3, -0.4, 0.0, 0.1, 0.5, -0.2, 0.0, 0.3])
    e0 = arm_energy(x, arm)
    work = np.empty(arm_step_work_size(2))
    d = np.zeros((400, 4))
    assert not step(x, np.zeros(2), d, arm.to_array(), 0.005, 1e6, work)  # 2 s, u = 0, d = 0
    drift = abs(arm_energy(x, arm) - e0)
    assert drift <= 400 * 10 * EXACT_RTOL * abs(e0)
    y = np.array([0.3, -0.4, 0.0, 0.1, 0.5, -0.2, 0.0, 0.3])
    assert not arm_integrate_for(2, "euler")(y, np.zeros(2), d, arm.to_array(), 0.005, 1e6, work)
    assert abs(arm_energy(y, arm) - e0) > 1e4 * drift  # Euler's first-order drift is far larger


# ------------------------------------------------------------------------ front end


def test_trajectory_names_references_and_metrics():
    quintic = [Reference("quintic", amplitude=0.8, move_time=1.5), Reference("sine", amplitude=0.3)]
    g = ArmGains.preset("fuzzy-fuzzy")
    tr = simulate(g, plant=TWO, reference=quintic, config=SHORT)
    assert tr.state_names == arm_state_names(2) == ("q_1", "q_2", "qdot_1", "qdot_2", "theta_1", "theta_2",
                                                    "thetadot_1", "thetadot_2")
    assert tr.disturbance_names == arm_disturbance_names(2)
    assert tuple(tr.signals) == arm_control_signal_names(2)
    for i, ref in enumerate(quintic):
        want = ref.derivatives(tr.t_control)
        np.testing.assert_array_equal(tr.joint("q_d", i + 1), want[:, 0])
        np.testing.assert_array_equal(tr.joint("q_d_dot", i + 1), want[:, 1])
        np.testing.assert_array_equal(tr.joint("e1", i + 1), want[:, 0] - tr.joint("q", i + 1)[::10][:-1])
        assert tr.time_of(f"q_{i + 1}") is tr.t and tr.time_of(f"e1_{i + 1}") is tr.t_control
    np.testing.assert_array_equal(tr.q_2, tr.states[:, 1])
    assert tr.signal_units["thetadot_2"] == "rad/s" and tr.signal_units["u_1"] == "N·m"
    per_joint = [float(np.sum(np.abs(tr.joint("e1", i + 1)))) for i in range(2)]
    assert tr.cost_per_joint == pytest.approx(per_joint, rel=1e-15)
    assert tr.cost == pytest.approx(sum(per_joint), rel=1e-13)
    assert tr.metrics.peak_torque == max(m.peak_torque for m in tr.joint_metrics)
    assert tr.metrics.iae == pytest.approx(SHORT.control_period * sum(per_joint), rel=1e-13)
    assert tr.metrics.overshoot_pct is None  # no step


def test_default_step_metrics_per_joint():
    tr = simulate(ArmGains.preset("pd-pd"), plant=TWO)
    assert [r.amplitude for r in tr.reference] == [1.0, 0.5]
    for i, target in enumerate((1.0, 0.5)):
        over, settle = step_metrics(tr.t[:-1], tr.states[:-1, i], target, 0.0)
        assert tr.joint_metrics[i].overshoot_pct == over and tr.joint_metrics[i].settling_time_s == settle
    assert tr.metrics.settling_time_s == max(m.settling_time_s for m in tr.joint_metrics)
    assert tr.cost == pytest.approx(6.8239, abs=1e-4)  # docs/arm.md, "Default gains"


def test_batch_with_per_episode_arms_gains_and_states():
    arms = [TWO, TWO.replace(m=(1.5, 1.0)), TWO.replace(K=(120.0, 80.0))]
    gains = [ArmGains.preset("pd-pd"), ArmGains.preset("fuzzy-pd"), ArmGains.preset("pd-fuzzy")]
    x0 = np.zeros((3, 8))
    x0[1, 0] = 0.2
    res = simulate_batch(gains, plant=arms, x0=x0, seeds=[1, 2, 3], disturbance="uniform", config=SHORT)
    assert isinstance(res, ArmBatchResult) and len(res) == 3
    for b in range(3):
        one = simulate(gains[b], plant=arms[b], x0=x0[b], seed=b + 1, disturbance="uniform", config=SHORT)
        assert res.cost[b] == one.cost
        rec = res[b]
        assert rec.plant == arms[b] and rec.x0 == tuple(x0[b])
        assert rec.controller == ArmGains.from_packed(gains[b].name, gains[b].to_array())
    named = simulate_batch("pd-pd", np.stack([gains[0].to_array()] * 2), plant=TWO, seeds=[1, 2],
                           disturbance="uniform", config=SHORT)
    assert named.cost[0] == simulate(gains[0], plant=TWO, seed=1, disturbance="uniform", config=SHORT).cost
    again = simulate_batch("pd-pd", np.stack([gains[0].to_array()] * 2), plant=TWO, seeds=[1, 2],
                           disturbance="uniform", config=SHORT)
    assert named == again


def test_trajectory_exports(tmp_path):
    tr = simulate(ArmGains.preset("pd-pd"), plant=TWO, disturbance="uniform", config=SimConfig(duration=1.0))
    cols, data = tr.control_rate_table()
    assert cols == ["t", *arm_state_names(2), *arm_control_signal_names(2)] and data.shape == (20, len(cols))
    tr.to_csv(tmp_path / "a.csv")
    tr.states_to_csv(tmp_path / "s.csv")
    header = (tmp_path / "s.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", *arm_state_names(2), *arm_disturbance_names(2)]
    d = tr.to_dict()
    assert d["plant"] == {"arm": TWO.to_dict()} and len(d["metrics_per_joint"]) == 2
    assert [r["amplitude"] for r in d["reference"]] == [1.0, 0.5]
    resp = tr.to_response()
    assert resp.outputs.shape == (10, tr.t.size) and resp.inputs.shape == (6, tr.t.size)
    fig = tr.plot()
    assert len(fig.axes) == 8
    df = tr.to_pandas("integration")
    assert list(df.columns[:8]) == list(arm_state_names(2)) and df.attrs["units"]["d_m_2"] == "rad/s²"


def test_arm_input_errors():
    g = ArmGains.preset("pd-pd")
    with pytest.raises(ConfigError, match="per-joint gains"):
        simulate_batch(paper_preset("pd-pd"), plant=TWO)
    with pytest.raises(ParameterError, match="shape \\(8,\\)"):
        simulate(g, plant=TWO, x0=np.zeros(4))
    with pytest.raises(ParameterError, match="for 2 joints, the arm has 3"):
        simulate(g, plant=three_link())
    with pytest.raises(ConfigError, match="one reference per joint"):
        simulate(g, plant=TWO, reference=["step"])
    with pytest.raises(ConfigError, match="unknown arm controller"):
        simulate_batch("single-pd", np.zeros(24), plant=TWO)
    with pytest.raises(ParameterError, match="shape \\(B, 24\\)"):
        simulate_batch("pd-pd", np.zeros(14), plant=TWO)
    with pytest.raises(ParameterError, match="same number of links"):
        simulate_batch(g, plant=[TWO, three_link()])
    with pytest.raises(ConfigError, match="one ArmParams"):
        simulate(g, plant=[TWO, TWO])
