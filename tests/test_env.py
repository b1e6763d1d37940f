from __future__ import annotations

import itertools
import math
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

import flexjoint
from flexjoint import (
    ConfigError,
    ControllerSpec,
    Disturbance,
    ParameterError,
    PlantParams,
    Reference,
    control,
    paper_preset,
    simulate,
    simulate_batch,
)
from flexjoint.env import (
    DEFAULT_U_MAX,
    ENV_ID,
    MAX_EPISODE_STEPS,
    RANDOMIZED_FIELDS,
    FlexibleJointEnv,
    register_envs,
    resolve_u_max,
)
from flexjoint.tuning import default_space

#: The box-optimal pd-pd gains of the project's tuner benchmark (README, "Tuners").
BOX_OPTIMUM = ControllerSpec("pd-pd", kp1=102.62176687991288, kd1=11.98517390685388,
                             kp2=149.99999999994412, kd2=9.454565344643004)
F64 = {"dtype": "float64"}


def pd_policy(
    obs: NDArray[Any], spec: ControllerSpec, plant: PlantParams | None = None, u_max: float = DEFAULT_U_MAX,
) -> NDArray[np.float64]:
    """The controller's torque as a float64 action (applied exactly by the env)."""
    u = control(obs[:4], obs[4], obs[5], spec, plant).u
    return np.array([u / u_max])


def rollout(
    env: gym.Env[Any, Any], seed: int | None, n: int, policy: Any = None, rng_seed: int = 0,
    options: dict[str, Any] | None = None,
) -> tuple[NDArray[Any], NDArray[np.float64], list[bool]]:
    obs, _ = env.reset(seed=seed, options=options)
    act_rng = np.random.default_rng(rng_seed)
    observations = [obs]
    rewards = []
    terms = []
    for _ in range(n):
        action = policy(obs) if policy else act_rng.uniform(-0.3, 0.3, size=1).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        terms.append(terminated)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), terms


def euler_oracle(x0: NDArray[np.float64], torques: NDArray[np.float64], p: PlantParams) -> NDArray[np.float64]:
    """Plain-Python forward Euler of the plant's equations, 10 steps per torque (the tests' own)."""
    x1, x2, x3, x4 = (float(v) for v in x0)
    out = [(x1, x2, x3, x4)]
    dt = 0.005
    for u in torques:
        for _ in range(10):
            spring = p.k * (x1 - x3)
            f2 = -(p.m * p.g * p.l / p.I_l) * math.cos(x1) - spring / p.I_l
            f4 = spring / p.I_m - (p.mu / p.I_m) * x4 + u / p.I_m
            x1, x2, x3, x4 = x1 + dt * x2, x2 + dt * f2, x3 + dt * x4, x4 + dt * f4
        out.append((x1, x2, x3, x4))
    return np.array(out)


# ---------------------------------------------------------------- API conformance

CHECK_CONFIGS = [
    {},
    {"reference": "sine", "disturbance": "uniform"},
    {"reference": "square", "disturbance": Disturbance(kind="pulse", t0=0.0, width=0.2), "integrator": "rk4"},
    {"disturbance": "uniform", "randomize": 20},
    {"error_limit": 2.0, "torque_limit": 300.0, "duration": 2.0},
]


@pytest.mark.parametrize("kwargs", [*CHECK_CONFIGS, {"dtype": "float64", "randomize": {"k": 10}}])
def test_gymnasium_check_env_no_warnings(kwargs: dict[str, Any]) -> None:
    env = gym.make(ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("kwargs", CHECK_CONFIGS)
def test_sb3_check_env_no_warnings(kwargs: dict[str, Any]) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env, warn=True)
    env.close()


def test_sb3_warns_about_the_float64_option_only() -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with pytest.warns(UserWarning, match="float32"):
        sb3_checker.check_env(gym.make(ENV_ID, dtype="float64"), warn=True)


def test_check_env_with_render_no_warnings() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", disturbance="uniform")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also makes and renders a fresh rgb_array env
    env.reset(seed=0)
    env.step(np.array([0.5], dtype=np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    env.close()
    env.close()


def test_raw_env_steps_and_renders_before_reset() -> None:
    env = FlexibleJointEnv(render_mode="rgb_array")
    assert env.render().shape == (400, 400, 3)
    _, reward, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert reward == -1.0  # the first observation's error, as after reset()


def test_render_without_mode_warns_and_returns_none() -> None:
    env = FlexibleJointEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render mode"):
        assert env.render() is None


def test_registration_and_make() -> None:
    assert ENV_ID in gym.registry
    spec = gym.registry[ENV_ID]
    assert spec.max_episode_steps == MAX_EPISODE_STEPS == 200
    assert spec.vector_entry_point == "flexjoint.vector_env:FlexibleJointVectorEnv"
    register_envs()  # idempotent: no re-registration warning
    assert "FlexibleJointEnv" in flexjoint.__all__
    assert flexjoint.FlexibleJointEnv is FlexibleJointEnv
    env = gym.make(ENV_ID, reference="sine", disturbance="uniform")
    assert isinstance(env.unwrapped, FlexibleJointEnv)
    assert env.unwrapped.reference.kind == "sine"
    assert env.unwrapped.disturbance.kind == "uniform"
    env2 = gym.make("flexjoint:" + ENV_ID)
    assert isinstance(env2.unwrapped, FlexibleJointEnv)


def test_spaces_are_conventional_and_float64_on_request() -> None:
    env = FlexibleJointEnv(reference="sine", x0=[0.1, 0.0, 0.2, 0.0])
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
    assert env.observation_space == gym.spaces.Box(-1e6, 1e6, shape=(6,), dtype=np.float32)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs, np.array([0.1, 0.0, 0.2, 0.0, 0.0, 1.0], dtype=np.float32))
    assert info == {"t": 0.0, "e1": -0.1, "u": 0.0, "diverged": False}
    assert env.state.dtype == np.float64 and env.state[0] == 0.1  # the simulated state stays float64
    env64 = FlexibleJointEnv(dtype=np.float64)
    assert env64.action_space.dtype == np.float64 and env64.observation_space.dtype == np.float64
    obs64, _ = env64.reset(seed=0)
    assert obs64.dtype == np.float64 and env64.observation_space.contains(obs64)
    obs, info = env.reset(options={"x0": [0.0, 0.5, 0.0, 0.0]})
    np.testing.assert_array_equal(obs[:4], [0.0, 0.5, 0.0, 0.0])
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[:4], np.array([0.1, 0.0, 0.2, 0.0], dtype=np.float32))


def test_time_limit_truncates_at_200_steps() -> None:
    spec = paper_preset("pd-pd")
    for env in (gym.make(ENV_ID), FlexibleJointEnv()):  # the raw class truncates itself
        obs, _ = env.reset(seed=0)
        for n in range(200):
            obs, _, terminated, truncated, info = env.step(pd_policy(obs, spec))
            assert not terminated
            assert truncated == (n == 199)
        assert info["t"] == pytest.approx(10.0)


# ---------------------------------------------------------------- the torque scale

def test_default_u_max_comes_from_the_tuning_box() -> None:
    plant = PlantParams()
    space = default_space("pd-pd")
    hi = dict(zip(space.names, space.upper, strict=True))
    # the step from rest at t = 0 applies (kp1 I_l + m g l)(1 + kp2 / k), largest at the box's upper corner
    corner = control([0, 0, 0, 0], 1.0, 0.0, ControllerSpec("pd-pd", kp1=hi["kp1"], kd1=0.0,
                                                              kp2=hi["kp2"], kd2=0.0)).u
    assert corner == pytest.approx((hi["kp1"] * plant.I_l + plant.mgl) * (1 + hi["kp2"] / plant.k))
    assert corner == pytest.approx(387.5, abs=0.01)
    grid = np.linspace(0.0, 1.0, 7)
    for a, b, c, d in itertools.product(grid, grid, grid, grid):
        gains = ControllerSpec("pd-pd", kp1=a * hi["kp1"], kd1=b * hi["kd1"], kp2=c * hi["kp2"], kd2=d * hi["kd2"])
        assert control([0, 0, 0, 0], 1.0, 0.0, gains).u <= corner + 1e-9
    # the box-optimal gains over whole episodes, without and with the uniform disturbance
    nominal = simulate(BOX_OPTIMUM).metrics.peak_torque
    res = simulate_batch(BOX_OPTIMUM, seeds=np.arange(100), disturbance="uniform", record=True)
    disturbed = float(np.abs(res.signals[:, :, 4]).max())
    assert 270.0 < nominal < 290.0 and nominal < disturbed < 320.0
    need = max(corner, nominal, disturbed)
    assert DEFAULT_U_MAX == 2.0 ** math.ceil(math.log2(need)) == 512.0


def test_box_optimal_gains_are_not_clipped_and_reproduce_simulate() -> None:
    env = FlexibleJointEnv()  # float32 spaces, default u_max
    traj = simulate(BOX_OPTIMUM)
    # the controller reads the float64 state (the observation is float32) and acts in float64
    _, rewards, _ = rollout(env, 0, 200, policy=lambda o: pd_policy(np.concatenate([env.state, o[4:]]),
                                                                    BOX_OPTIMUM))
    assert np.max(np.abs(traj.u)) / DEFAULT_U_MAX < 1.0
    assert -sum(rewards.tolist()) == traj.cost  # float64 actions are applied exactly


def test_torque_limit_sets_the_action_scale() -> None:
    assert resolve_u_max(None, None) == DEFAULT_U_MAX
    assert resolve_u_max(None, 120.0) == 120.0
    assert resolve_u_max(100.0, 120.0) == 100.0
    with pytest.raises(ParameterError, match="exceeds torque_limit"):
        resolve_u_max(200.0, 120.0)
    with pytest.raises(ParameterError, match="torque_limit"):
        FlexibleJointEnv(torque_limit=-1.0)
    env = FlexibleJointEnv(torque_limit=120.0)
    assert env.u_max == 120.0 and env.torque_limit == 120.0
    env.reset(seed=0)
    for a in (5.0, -3.0, 0.5):
        *_, info = env.step(np.array([a], dtype=np.float32))
        assert abs(info["u"]) <= 120.0 and info["u"] == 120.0 * max(-1.0, min(1.0, a))


# ---------------------------------------------------------------- exact torques and states

@pytest.mark.parametrize("reference", ["step", "sine", "square"])
@pytest.mark.parametrize("controller", ["pd-pd", "fuzzy-fuzzy"])
def test_return_equals_minus_cost_and_same_states(reference: str, controller: str) -> None:
    spec = paper_preset(controller)
    traj = simulate(spec, reference=reference)
    env = gym.make(ENV_ID, reference=reference, **F64)
    obs, rewards, terms = rollout(env, seed=0, n=300, policy=lambda o: pd_policy(o, spec))
    assert len(rewards) == 200 and not any(terms)  # truncated at 200
    assert not traj.diverged
    assert abs(-float(np.sum(rewards)) - traj.cost) <= 1e-12
    assert -sum(rewards.tolist()) == traj.cost  # summed in the kernel's order: exact
    np.testing.assert_array_equal(obs[:, :4], traj.states[::10])
    np.testing.assert_array_equal(obs[:-1, 4], traj.x1d)
    np.testing.assert_array_equal(obs[:-1, 5], traj.x1d_dot)
    np.testing.assert_array_equal(-rewards, np.abs(traj.e1))


def test_float32_actions_are_applied_exactly() -> None:
    rng = np.random.default_rng(3)
    actions = rng.uniform(-0.4, 0.4, size=(60, 1)).astype(np.float32)
    env32, env64 = FlexibleJointEnv(), FlexibleJointEnv(dtype="float64")
    env32.reset(seed=0)
    env64.reset(seed=0)
    torques = []
    for a in actions:
        o32, r32, *_, i32 = env32.step(a)
        o64, r64, *_, i64 = env64.step(a.astype(np.float64))
        assert i32["u"] == 512.0 * float(a[0]) == i64["u"]  # u = 512 a exactly for every float32 a
        assert r32 == r64
        np.testing.assert_array_equal(o32, o64.astype(np.float32))
        np.testing.assert_array_equal(env32.state, env64.state)
        torques.append(i32["u"])
    oracle = euler_oracle(np.zeros(4), np.array(torques), PlantParams())
    np.testing.assert_allclose(env32.state, oracle[-1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "disturbance",
    [
        Disturbance(kind="uniform"),
        Disturbance(kind="uniform", amplitude=5.0, amplitude2=2.0, redraw="control"),
        Disturbance(kind="step", amplitude=3.0, t0=2.0),
        Disturbance(kind="sine", amplitude=4.0, frequency=0.5, phase=0.3),
        Disturbance(kind="pulse", amplitude=-20.0, t0=1.0, width=0.2),
    ],
)
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_disturbed_episode_matches_kernel(disturbance: Disturbance, integrator: str) -> None:
    seed = 11
    spec = paper_preset("pd-pd")
    res = simulate_batch(
        spec, seeds=seed, reference="sine", disturbance=disturbance, record=True,
        config=flexjoint.SimConfig(integrator=integrator),
    )
    traj = res.trajectory(0)
    env = FlexibleJointEnv(reference="sine", disturbance=disturbance, integrator=integrator, **F64)
    # Gymnasium's np_random(seed) is default_rng(seed), the kernel's stream; draws in its order
    obs, _ = env.reset(seed=seed)
    states = [obs[:4]]
    total = 0.0
    for _ in range(200):
        obs, reward, terminated, _, _ = env.step(pd_policy(obs, spec))
        states.append(obs[:4])
        total += reward
        assert not terminated
    np.testing.assert_array_equal(np.array(states), traj.states[::10])
    assert -total == traj.cost


def test_plant_and_x0_passed_through() -> None:
    plant = PlantParams(m=1.0, k=80.0)
    x0 = [0.2, 0.0, 0.1, 0.0]
    spec = paper_preset("pd-pd")
    traj = simulate(spec, plant=plant, x0=x0)
    env = FlexibleJointEnv(plant={"m": 1.0, "k": 80.0}, x0=x0, **F64)
    obs, rewards, _ = rollout(env, 0, 200, policy=lambda o: pd_policy(o, spec, plant))
    np.testing.assert_array_equal(obs[:, :4], traj.states[::10])
    assert -sum(rewards.tolist()) == traj.cost


def test_clipping_and_u_max() -> None:
    a = FlexibleJointEnv(u_max=100.0)
    b = FlexibleJointEnv(u_max=100.0)
    a.reset(seed=0)
    b.reset(seed=0)
    oa = a.step(np.array([5.0]))[0]
    ob = b.step(np.array([1.0]))[0]
    np.testing.assert_array_equal(oa, ob)
    c = FlexibleJointEnv(u_max=50.0)
    c.reset(seed=0)
    oc = c.step(np.array([2.0]))[0]  # 50 N·m * 1 (clipped) != 100 N·m
    assert not np.array_equal(oa, oc)


# ---------------------------------------------------------------- the end of the horizon

@pytest.mark.parametrize("reference", ["step", "sine", "square"])
def test_last_observation_shows_the_reference_of_the_last_control_instant(reference: str) -> None:
    spec = paper_preset("pd-pd")
    traj = simulate(spec, reference=reference)
    env = gym.make(ENV_ID, reference=reference, **F64)
    obs, _, _ = rollout(env, 0, 200, policy=lambda o: pd_policy(o, spec))
    ref = Reference.from_name(reference)
    x1d_last, x1d_dot_last = ref.evaluate(199 * env.unwrapped.control_period)
    assert obs.shape == (201, 6)
    np.testing.assert_array_equal(obs[-1, :4], traj.states[-1])  # the state at t = 10 s
    assert obs[-1, 4] == x1d_last == traj.x1d[-1] and obs[-1, 5] == x1d_dot_last
    if reference == "step":  # evaluated at t = 10 s the paper's step would already be 0
        assert ref.evaluate(10.0)[0] == 0.0 and obs[-1, 4] == 1.0


def test_last_observation_follows_duration_and_a_shorter_time_limit() -> None:
    step = Reference(kind="step", switch_time=5.0)
    env = FlexibleJointEnv(reference=step, duration=5.0, **F64)
    obs, _, _ = rollout(env, 0, 500, policy=lambda o: np.zeros(1))
    assert obs.shape == (101, 6) and obs[-1, 4] == 1.0  # the step's last value, not the switch at 5 s
    short = gym.make(ENV_ID, max_episode_steps=50, reference="sine", **F64)
    obs, _, _ = rollout(short, 0, 500, policy=lambda o: np.zeros(1))
    sine_50 = Reference(kind="sine").evaluate(50 * short.unwrapped.control_period)[0]
    assert obs.shape == (51, 6) and obs[-1, 4] == sine_50


def test_stepping_an_ended_episode_raises() -> None:
    env = FlexibleJointEnv(duration=0.1)
    env.reset(seed=0)
    env.step(np.zeros(1))
    *_, truncated, _ = env.step(np.zeros(1))
    assert truncated
    with pytest.raises(ConfigError, match="call reset"):
        env.step(np.zeros(1))
    env.reset()
    env.step(np.zeros(1))  # a reset starts the next episode


# ---------------------------------------------------------------- reset options and randomization

def test_reset_options_change_one_episode() -> None:
    spec = paper_preset("pd-pd")
    plant = PlantParams(m=1.1, k=90.0)
    opts = {"plant": {"m": 1.1, "k": 90.0}, "reference": "sine", "disturbance": "uniform",
            "x0": [0.1, 0.0, 0.0, 0.0]}
    env = FlexibleJointEnv(**F64)
    got, rew_got, _ = rollout(env, 4, 200, policy=lambda o: pd_policy(o, spec, plant), options=opts)
    assert env.episode.plant == plant and env.episode.reference.kind == "sine"
    want = simulate(spec, plant=plant, reference="sine", disturbance="uniform", seed=4, x0=opts["x0"])
    np.testing.assert_array_equal(got[:, :4], want.states[::10])
    assert -sum(rew_got.tolist()) == want.cost
    obs, _ = env.reset(seed=4)  # no options: the constructor's values again
    assert env.episode == flexjoint.env.Episode(PlantParams(), Reference(), Disturbance(), (0.0, 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(obs, [0, 0, 0, 0, 1, 0])


def test_randomized_plant_is_the_documented_draw_and_is_what_runs() -> None:
    env = FlexibleJointEnv(randomize=20, disturbance="uniform", **F64)
    spec = paper_preset("pd-pd")
    nominal = PlantParams().to_array()
    seen = []
    for seed in (0, 1, 2):
        obs, rewards, _ = rollout(env, seed, 200, policy=lambda o: pd_policy(o, spec, env.episode.plant))
        drawn = env.episode.plant
        # independent: the six doubles of SeedSequence(seed, spawn_key=(2,)) mapped by hand
        r = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,))).random(6)
        expect = {name: nominal[i] for i, name in enumerate(flexjoint.plant.PLANT_FIELDS)}
        for name, ri in zip(RANDOMIZED_FIELDS, r, strict=True):
            lo, hi = expect[name] * 0.8, expect[name] * 1.2
            expect[name] = lo + (hi - lo) * ri
        assert drawn.to_dict() == expect
        # the simulator's randomization draws the same plant from the same seed
        from flexjoint.scenarios import Randomization

        sim = Randomization.percent(20).draw(nominal, [seed])[0]
        np.testing.assert_array_equal(sim, drawn.to_array())
        assert drawn.g == 9.8
        # the disturbance stream is untouched by the plant draw: simulate with the drawn plant agrees
        want = simulate(spec, plant=drawn, disturbance="uniform", seed=seed)
        np.testing.assert_array_equal(obs[:, :4], want.states[::10])
        assert -sum(rewards.tolist()) == want.cost
        seen.append(drawn)
    assert len(set(seen)) == 3
    env.reset(seed=1)
    assert env.episode.plant == seen[1]  # same seed, same plant
    env.reset()
    assert env.episode.plant not in seen  # an unseeded reset continues the plant stream


def test_randomize_mapping_and_option() -> None:
    env = FlexibleJointEnv(randomize={"k": 30, "I_m": 10})
    for seed in range(5):
        env.reset(seed=seed)
        p = env.episode.plant
        assert 70.0 <= p.k <= 130.0 and 0.27 <= p.I_m <= 0.33
        assert (p.m, p.l, p.I_l, p.mu, p.g) == (1.2756, 0.4, 1.0, 0.1, 9.8)
    env.reset(seed=0, options={"randomize": None})
    assert env.episode.plant == PlantParams()
    plain = FlexibleJointEnv()
    plain.reset(seed=0, options={"randomize": 5, "plant": {"k": 50.0}})
    assert 47.5 <= plain.episode.plant.k <= 52.5 and plain.episode.plant.k != 50.0
    plain.reset(seed=0)
    assert plain.episode.plant == PlantParams()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**63 - 1),
       spread=st.dictionaries(st.sampled_from(RANDOMIZED_FIELDS), st.floats(0.0, 99.99), min_size=1))
def test_property_randomized_parameters_stay_in_their_band(seed: int, spread: dict[str, float]) -> None:
    env = FlexibleJointEnv(randomize=spread)
    env.reset(seed=seed)
    drawn, nominal = env.episode.plant.to_dict(), PlantParams().to_dict()
    for name, value in nominal.items():
        p = spread.get(name, 0.0) / 100.0
        assert value * (1 - p) <= drawn[name] <= value * (1 + p) * (1 + 1e-15)
        if p == 0.0:
            assert drawn[name] == value


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"x00": [0, 0, 0, 0]}, ConfigError, "reset option"),
        ({"x0": [0, 0, 0]}, ParameterError, "x0"),
        ({"x0": [0, float("nan"), 0, 0]}, ParameterError, "x0"),
        ({"plant": {"mass": 1.0}}, ConfigError, "mass"),
        ({"plant": {"m": -1.0}}, ParameterError, "plant m"),
        ({"plant": [1.0]}, ConfigError, "plant"),
        ({"randomize": 100}, ParameterError, r"\[0, 100\)"),
        ({"randomize": -1}, ParameterError, "randomize"),
        ({"randomize": float("inf")}, ParameterError, "finite"),
        ({"randomize": "10"}, ConfigError, "percentage"),
        ({"randomize": True}, ConfigError, "percentage"),
        ({"randomize": {"g": 5}}, ConfigError, "'g'"),
        ({"randomize": {"k": 200}}, ParameterError, "k"),
        ({"reference": "triangle"}, ConfigError, "unknown reference"),
        ({"reference": Reference(kind="sine", amplitude=1e4, omega=1e3)}, ParameterError, "observation bound"),
        ({"disturbance": 3}, ConfigError, "disturbance"),
    ],
)
def test_bad_reset_options(options: dict[str, Any], error: type, match: str) -> None:
    env = FlexibleJointEnv()
    with pytest.raises(error, match=match):
        env.reset(seed=0, options=options)
    obs, _ = env.reset(seed=0)  # the env is unharmed
    np.testing.assert_array_equal(obs, [0, 0, 0, 0, 1, 0])


@pytest.mark.parametrize("seed", [-1, 2**63, True, 1.5])
def test_bad_seeds(seed: Any) -> None:
    with pytest.raises(ParameterError, match="seed"):
        FlexibleJointEnv().reset(seed=seed)


def test_error_limit_terminates_without_divergence() -> None:
    env = FlexibleJointEnv(error_limit=1.5, divergence_penalty=50.0)
    env.reset(seed=0)
    steps = 0
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.array([-0.05], dtype=np.float32))
        steps += 1
        if terminated:
            break
    assert terminated and not truncated and not info["diverged"] and steps > 1
    assert abs(info["e1"]) > 1.5 and reward < -50.0
    assert abs(float(obs[4] - obs[0])) == pytest.approx(abs(info["e1"]), rel=1e-6)


# ---------------------------------------------------------------- seeding

def test_same_seed_same_rollout_different_seed_differs() -> None:
    env = FlexibleJointEnv(reference="sine", disturbance="uniform")
    obs_a, rew_a, _ = rollout(env, seed=42, n=50)
    obs_b, rew_b, _ = rollout(env, seed=42, n=50)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, rew_c, _ = rollout(env, seed=43, n=50)
    assert not np.array_equal(obs_a, obs_c)
    assert not np.array_equal(rew_a, rew_c)
    # a fresh instance with the same seed agrees too
    obs_d, rew_d, _ = rollout(FlexibleJointEnv(reference="sine", disturbance="uniform"), 42, 50)
    np.testing.assert_array_equal(obs_a, obs_d)
    np.testing.assert_array_equal(rew_a, rew_d)


def test_reset_seed_then_unseeded_resets_reproducible() -> None:
    env = FlexibleJointEnv(disturbance="uniform", randomize=10)
    first = [rollout(env, seed=7, n=5)[0]] + [rollout(env, seed=None, n=5)[0] for _ in range(2)]
    second = [rollout(env, seed=7, n=5)[0]] + [rollout(env, seed=None, n=5)[0] for _ in range(2)]
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[1], first[2])  # the stream continues across resets


def test_no_disturbance_does_not_depend_on_seed() -> None:
    env = FlexibleJointEnv()
    np.testing.assert_array_equal(rollout(env, 1, 20)[0], rollout(env, 2, 20)[0])


def test_uniform_disturbance_draws_come_from_np_random() -> None:
    env = FlexibleJointEnv(disturbance=Disturbance(kind="uniform", amplitude=3.0))
    env.reset(seed=3)
    expected = np.random.default_rng(0)
    env.np_random = np.random.default_rng(0)
    d = env._disturbance_block(0)
    np.testing.assert_array_equal(d, expected.uniform(-3.0, 3.0, size=(10, 2)))
    assert np.all(np.abs(d) <= 3.0)
    env_c = FlexibleJointEnv(disturbance=Disturbance(kind="uniform", redraw="control"))
    env_c.reset(seed=3)
    d = env_c._disturbance_block(0)
    assert d.shape == (10, 2) and np.all(d == d[0])


# ---------------------------------------------------------------- divergence

def test_huge_torque_terminates_with_finite_penalty() -> None:
    env = gym.make(ENV_ID, u_max=1e9, divergence_penalty=500.0)
    obs0, info0 = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
    assert terminated and not truncated and info["diverged"]
    assert np.isfinite(float(reward)) and reward == -abs(info0["e1"]) - 500.0
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    obs, info = env.reset(seed=0)  # recovers
    assert not info["diverged"]
    np.testing.assert_array_equal(obs, obs0)


def test_nan_action_terminates() -> None:
    env = FlexibleJointEnv()
    env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.array([np.nan]))
    assert terminated and info["diverged"] and np.isfinite(reward)
    assert np.all(np.isfinite(obs))


def test_divergence_matches_kernel() -> None:
    spec = paper_preset("single-pd")  # diverges in simulation (docs/method.md §4.1)
    res = simulate_batch(spec)
    assert res.diverged[0]
    u_max = 2.0**30
    env = FlexibleJointEnv(u_max=u_max, **F64)
    obs, rewards, terms = rollout(env, 0, 200, policy=lambda o: pd_policy(o, spec, u_max=u_max))
    assert terms[-1] and not any(terms[:-1])
    assert len(rewards) == res.n_control_done[0]
    np.testing.assert_array_equal(obs[-1, :4], res.final_state[0])


# ---------------------------------------------------------------- Gymnasium's own vector envs

def test_sync_vector_env_matches_single_envs() -> None:
    def make() -> gym.Env[Any, Any]:
        return gym.make(ENV_ID, reference="sine", disturbance="uniform")

    venv = gym.vector.SyncVectorEnv([make for _ in range(3)])
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (3, 6) and obs.dtype == np.float32
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, size=(20, 3, 1)).astype(np.float32)
    v_obs = [obs]
    v_rew = []
    for a in actions:
        obs, reward, terminated, truncated, info = venv.step(a)
        assert not terminated.any() and not truncated.any()
        v_obs.append(obs)
        v_rew.append(reward)
    assert set(info) >= {"t", "e1", "u", "diverged"}
    venv.close()
    for i in range(3):
        env = make()
        o, _ = env.reset(seed=5 + i)
        singles = [o]
        rews = []
        for a in actions:
            o, r, *_ = env.step(a[i])
            singles.append(o)
            rews.append(r)
        np.testing.assert_array_equal(np.array(v_obs)[:, i], np.array(singles))
        np.testing.assert_array_equal(np.array(v_rew)[:, i], np.array(rews))


def test_make_vec_sync_full_episode_with_autoreset() -> None:
    venv = gym.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="sync", reference="sine", disturbance="uniform", **F64
    )
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 6)
    spec = paper_preset("pd-pd")
    returns = np.zeros(3)
    for n in range(200):
        actions = np.stack([pd_policy(o, spec) for o in obs])
        obs, reward, terminated, truncated, _ = venv.step(actions)
        returns += reward
        assert not terminated.any()
        assert truncated.all() == (n == 199)
    costs = [simulate(spec, reference="sine", disturbance="uniform", seed=s).cost for s in (0, 1, 2)]
    np.testing.assert_allclose(-returns, costs, rtol=1e-12)
    # next step autoresets (Gymnasium's next-step mode): observation back at t = 0
    obs, reward, *_ = venv.step(np.zeros((3, 1)))
    np.testing.assert_array_equal(obs[:, :4], np.zeros((3, 4)))
    venv.close()


# ---------------------------------------------------------------- bad arguments

@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"reference": "triangle"}, ConfigError),
        ({"reference": 3}, ConfigError),
        ({"reference": {"kind": "sine", "omegaa": 2.0}}, ConfigError),
        ({"disturbance": "gaussian"}, ConfigError),
        ({"disturbance": Disturbance}, ConfigError),
        ({"plant": {"m": float("nan")}}, ParameterError),
        ({"plant": {"mass": 1.0}}, ConfigError),
        ({"plant": [1.0, 2.0]}, ConfigError),
        ({"x0": [0.0, 0.0]}, ParameterError),
        ({"x0": [0.0, float("inf"), 0.0, 0.0]}, ParameterError),
        ({"x0": [2e6, 0.0, 0.0, 0.0]}, ParameterError),
        ({"x0": "abcd"}, ParameterError),
        ({"integrator": "rk5"}, ConfigError),
        ({"integrator": 0}, ConfigError),
        ({"u_max": 0.0}, ParameterError),
        ({"u_max": float("nan")}, ParameterError),
        ({"divergence_penalty": -1.0}, ParameterError),
        ({"render_mode": "ansi"}, ConfigError),
        ({"reference": Reference(kind="sine", amplitude=1e4, omega=1e3)}, ParameterError),
        ({"randomize": 150}, ParameterError),
        ({"randomize": [10]}, ConfigError),
        ({"torque_limit": 0.0}, ParameterError),
        ({"u_max": 600.0, "torque_limit": 300.0}, ParameterError),
        ({"duration": 0.0}, ParameterError),
        ({"duration": 0.123}, ParameterError),
        ({"dtype": "float16"}, ConfigError),
        ({"dtype": "nonsense"}, ConfigError),
        ({"error_limit": 0.0}, ParameterError),
    ],
)
def test_bad_kwargs_raise_flexjoint_errors(kwargs: dict[str, Any], error: type) -> None:
    with pytest.raises(error):
        FlexibleJointEnv(**kwargs)


def test_bad_kwargs_through_make() -> None:
    with pytest.raises(ConfigError, match="unknown reference"):
        gym.make(ENV_ID, reference="triangle")
    with pytest.raises(ParameterError, match="plant m"):
        gym.make(ENV_ID, plant={"m": float("nan")})


def test_bad_actions() -> None:
    env = FlexibleJointEnv()
    env.reset(seed=0)
    with pytest.raises(ParameterError, match="action"):
        env.step(np.zeros(2))
