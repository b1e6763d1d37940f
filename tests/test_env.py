from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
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
from flexjoint.env import ENV_ID, MAX_EPISODE_STEPS, FlexibleJointEnv, register_envs

U_MAX = 256.0


def pd_policy(
    obs: NDArray[np.float64], spec: ControllerSpec, plant: PlantParams | None = None,
    u_max: float = U_MAX,
) -> NDArray[np.float64]:
    u = control(obs[:4], obs[4], obs[5], spec, plant).u
    return np.array([u / u_max])


def rollout(
    env: gym.Env[Any, Any], seed: int | None, n: int, policy: Any = None,
    rng_seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[bool]]:
    obs, _ = env.reset(seed=seed)
    act_rng = np.random.default_rng(rng_seed)
    observations = [obs]
    rewards = []
    terms = []
    for _ in range(n):
        action = policy(obs) if policy else act_rng.uniform(-0.3, 0.3, size=1)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        terms.append(terminated)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), terms


# ---------------------------------------------------------------- API conformance

@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"reference": "sine", "disturbance": "uniform"},
        {"reference": "square", "disturbance": Disturbance(kind="pulse", t0=0.0, width=0.2),
         "integrator": "rk4"},
    ],
)
def test_check_env_no_warnings(kwargs: dict[str, Any]) -> None:
    env = gym.make(ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_check_env_with_render_no_warnings() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", disturbance="uniform")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also makes and renders a fresh rgb_array env
    env.reset(seed=0)
    env.step(np.array([0.5]))
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    env.close()
    env.close()


def test_render_without_mode_warns_and_returns_none() -> None:
    env = FlexibleJointEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render mode"):
        assert env.render() is None


def test_registration_and_make() -> None:
    assert ENV_ID in gym.registry
    assert gym.registry[ENV_ID].max_episode_steps == MAX_EPISODE_STEPS == 200
    register_envs()  # idempotent: no re-registration warning
    assert "FlexibleJointEnv" in flexjoint.__all__
    assert flexjoint.FlexibleJointEnv is FlexibleJointEnv
    env = gym.make(ENV_ID, reference="sine", disturbance="uniform")
    assert isinstance(env.unwrapped, FlexibleJointEnv)
    assert env.unwrapped.reference.kind == "sine"
    assert env.unwrapped.disturbance.kind == "uniform"
    env2 = gym.make("flexjoint:" + ENV_ID)
    assert isinstance(env2.unwrapped, FlexibleJointEnv)


def test_spaces_and_first_observation() -> None:
    env = FlexibleJointEnv(reference="sine", x0=[0.1, 0.0, 0.2, 0.0])
    assert env.action_space.shape == (1,) and env.action_space.dtype == np.float64
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    assert env.observation_space.shape == (6,) and env.observation_space.dtype == np.float64
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [0.1, 0.0, 0.2, 0.0, 0.0, 1.0])
    assert info == {"t": 0.0, "e1": -0.1, "diverged": False}
    obs, info = env.reset(options={"x0": [0.0, 0.5, 0.0, 0.0]})
    np.testing.assert_array_equal(obs[:4], [0.0, 0.5, 0.0, 0.0])
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[:4], [0.1, 0.0, 0.2, 0.0])


def test_time_limit_truncates_at_200_steps() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    spec = paper_preset("pd-pd")
    obs, _ = env.reset(seed=0)
    for n in range(200):
        obs, _, terminated, truncated, info = env.step(pd_policy(obs, spec))
        assert not terminated
        assert truncated == (n == 199)
    assert info["t"] == pytest.approx(10.0)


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
    env = FlexibleJointEnv(disturbance="uniform")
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


# ---------------------------------------------------------------- equality with the kernel

@pytest.mark.parametrize("reference", ["step", "sine", "square"])
@pytest.mark.parametrize("controller", ["pd-pd", "fuzzy-fuzzy"])
def test_return_equals_minus_cost_and_same_states(reference: str, controller: str) -> None:
    spec = paper_preset(controller)
    traj = simulate(spec, reference=reference)
    env = gym.make(ENV_ID, reference=reference)
    obs, rewards, terms = rollout(env, seed=0, n=300, policy=lambda o: pd_policy(o, spec))
    assert len(rewards) == 200 and not any(terms)  # truncated by TimeLimit at 200
    assert not traj.diverged
    assert abs(-float(np.sum(rewards)) - traj.cost) <= 1e-12
    assert -sum(rewards.tolist()) == traj.cost  # summed in the kernel's order: exact
    np.testing.assert_array_equal(obs[:, :4], traj.states[::10])
    np.testing.assert_array_equal(obs[:-1, 4], traj.x1d)
    np.testing.assert_array_equal(obs[:-1, 5], traj.x1d_dot)
    np.testing.assert_array_equal(-rewards, np.abs(traj.e1))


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
    env = FlexibleJointEnv(reference="sine", disturbance=disturbance, integrator=integrator)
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
    env = FlexibleJointEnv(plant={"m": 1.0, "k": 80.0}, x0=x0)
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


# ---------------------------------------------------------------- divergence

def test_huge_torque_terminates_with_finite_penalty() -> None:
    env = gym.make(ENV_ID, u_max=1e9, divergence_penalty=500.0)
    obs0, info0 = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([1.0]))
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
    env = FlexibleJointEnv(u_max=u_max)
    obs, rewards, terms = rollout(env, 0, 200, policy=lambda o: pd_policy(o, spec, u_max=u_max))
    assert terms[-1] and not any(terms[:-1])
    assert len(rewards) == res.n_control_done[0]
    np.testing.assert_array_equal(obs[-1, :4], res.final_state[0])


# ---------------------------------------------------------------- vector envs

def test_sync_vector_env_matches_single_envs() -> None:
    def make() -> gym.Env[Any, Any]:
        return gym.make(ENV_ID, reference="sine", disturbance="uniform")

    venv = gym.vector.SyncVectorEnv([make for _ in range(3)])
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (3, 6) and obs.dtype == np.float64
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, size=(20, 3, 1))
    v_obs = [obs]
    v_rew = []
    for a in actions:
        obs, reward, terminated, truncated, info = venv.step(a)
        assert not terminated.any() and not truncated.any()
        v_obs.append(obs)
        v_rew.append(reward)
    assert set(info) >= {"t", "e1", "diverged"}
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


def test_make_vec_full_episode_with_autoreset() -> None:
    venv = gym.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="sync", reference="sine", disturbance="uniform"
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
    costs = [simulate(spec, reference="sine", disturbance="uniform", seed=s).cost for s in (0, 1)]
    assert np.all(returns < 0) and np.all(-returns < 2 * max(costs))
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


def test_bad_reset_options_and_actions() -> None:
    env = FlexibleJointEnv()
    with pytest.raises(ConfigError, match="reset option"):
        env.reset(options={"x00": [0, 0, 0, 0]})
    with pytest.raises(ParameterError):
        env.reset(options={"x0": [0, 0, 0]})
    env.reset(seed=0)
    with pytest.raises(ParameterError, match="action"):
        env.step(np.zeros(2))
