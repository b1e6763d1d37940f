from __future__ import annotations

import threading
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint  # noqa: F401 - registers the environment
from flexjoint import ConfigError, Disturbance, ParameterError, PlantParams, Reference
from flexjoint.env import ENV_ID, FlexibleJointEnv
from flexjoint.vector_env import FlexibleJointVectorEnv, _vector_step

N = 4


def make_pair(
    num_envs: int = N, per_env: dict[str, list[Any]] | None = None, mode: str = "NextStep", **kwargs: Any,
) -> tuple[FlexibleJointVectorEnv, SyncVectorEnv]:
    """The native vector env and SyncVectorEnv over gymnasium.make(...) with the same keywords."""
    per_env = per_env or {}
    native = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, **kwargs, **per_env)
    assert isinstance(native, FlexibleJointVectorEnv)
    kw = {k: v for k, v in kwargs.items() if k != "max_episode_steps"}
    steps = kwargs.get("max_episode_steps")

    def maker(i: int) -> Any:
        return lambda: gym.make(ENV_ID, max_episode_steps=steps, **kw, **{k: v[i] for k, v in per_env.items()})

    sync = SyncVectorEnv([maker(i) for i in range(num_envs)], autoreset_mode=AutoresetMode(mode))
    return native, sync


def assert_same(a: Any, b: Any, where: str) -> None:
    if isinstance(b, tuple):
        assert isinstance(a, tuple) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{k}]")
    elif isinstance(b, dict):
        assert isinstance(a, dict) and set(a) == set(b), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for key in b:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(b, np.ndarray) and b.dtype == object:
        assert a.dtype == object and a.shape == b.shape, where
        for x, y in zip(a, b, strict=True):
            assert (x is None and y is None) or (x.dtype == y.dtype and np.array_equal(x, y)), where
    else:
        assert isinstance(a, np.ndarray) and a.dtype == b.dtype, f"{where}: dtype {a.dtype} != {b.dtype}"
        np.testing.assert_array_equal(a, b, err_msg=where)


def compare(
    native: VectorEnv, sync: VectorEnv, steps: int, seed: Any = 0, scale: float = 0.3, rng_seed: int = 0,
    dtype: Any = np.float32, resets: dict[int, dict[str, Any]] | None = None,
) -> dict[str, int]:
    """Step both with the same random actions; compare everything; count episode ends."""
    resets = resets or {}
    assert_same(native.reset(seed=seed), sync.reset(seed=seed), "reset")
    rng = np.random.default_rng(rng_seed)
    ends = {"terminated": 0, "truncated": 0}
    for k in range(steps):
        if k in resets:
            kwargs = dict(resets[k])
            assert_same(native.reset(**kwargs), sync.reset(**kwargs), f"reset at {k}")
        actions = rng.uniform(-scale, scale, size=(native.num_envs, 1)).astype(dtype)
        got, want = native.step(actions), sync.step(actions)
        for name, a, b in zip(("obs", "reward", "terminated", "truncated", "info"), got, want, strict=True):
            assert_same(a, b, f"step {k} {name}")
        ends["terminated"] += int(want[2].sum())
        ends["truncated"] += int(want[3].sum())
        assert native.observation_space.contains(got[0]) and got[0].dtype == native.single_observation_space.dtype
    native.close()
    sync.close()
    return ends


# ---------------------------------------------------------------- equality with SyncVectorEnv

def test_default_env_over_two_episodes_with_autoreset() -> None:
    ends = compare(*make_pair(), steps=420)
    assert ends == {"terminated": 0, "truncated": 2 * N}


@pytest.mark.parametrize(
    "kwargs",
    [
        {"reference": "sine", "disturbance": "uniform", "randomize": 20, "x0": [0.1, 0.0, -0.1, 0.0]},
        {"disturbance": Disturbance(kind="uniform", amplitude=4.0, amplitude2=1.0, redraw="control"),
         "integrator": "rk4", "randomize": {"k": 30, "m": 5}},
        {"reference": "square", "disturbance": Disturbance(kind="pulse", amplitude=-20.0, t0=0.5, width=0.3)},
        {"disturbance": Disturbance(kind="step", amplitude=3.0, t0=1.0), "dtype": "float64"},
        {"disturbance": Disturbance(kind="sine", amplitude=4.0, frequency=0.5, phase=0.3), "duration": 3.0,
         "max_episode_steps": 37},
        {"torque_limit": 200.0, "max_episode_steps": 300, "duration": 2.5},
    ],
)
def test_equal_to_sync_vector_env(kwargs: dict[str, Any]) -> None:
    ends = compare(*make_pair(**kwargs), steps=230, seed=11)
    assert ends["truncated"] + ends["terminated"] >= N  # every env ended an episode and was reset


def test_equal_with_terminations_divergence_and_error_limit() -> None:
    ends = compare(*make_pair(u_max=2.0**30, disturbance="uniform"), steps=120, scale=1.0)
    assert ends["terminated"] >= N  # diverged and were reset on the next step
    ends = compare(*make_pair(error_limit=0.8, divergence_penalty=7.0, randomize=10), steps=150, scale=0.05)
    assert ends["terminated"] >= N


def test_equal_with_the_exact_integrator_and_float64_actions() -> None:
    ends = compare(*make_pair(integrator="exact", disturbance="uniform", max_episode_steps=6), steps=14,
                   dtype=np.float64)
    assert ends["truncated"] == 2 * N


def test_equal_in_same_step_mode() -> None:
    ends = compare(*make_pair(mode="SameStep", disturbance="uniform", max_episode_steps=30, randomize=5),
                   steps=95, scale=0.3)
    assert ends["truncated"] == 3 * N
    ends = compare(*make_pair(mode="SameStep", u_max=2.0**30), steps=40, scale=1.0)
    assert ends["terminated"] >= N


def test_equal_with_per_env_plants_references_and_x0() -> None:
    per_env = {
        "plant": [PlantParams(), {"m": 1.0}, PlantParams(k=80.0, mu=0.3), None],
        "reference": ["step", "sine", Reference(kind="square", period=2.0), {"kind": "sine", "omega": 2.0}],
        "disturbance": ["none", "uniform", "uniform", Disturbance(kind="pulse", t0=0.2)],
        "x0": [[0.0, 0.0, 0.0, 0.0], [0.2, 0.0, 0.1, 0.0], [0.0, 1.0, 0.0, 0.0], [-0.1, 0.0, 0.0, 0.5]],
    }
    native, sync = make_pair(per_env=per_env, randomize=15)
    assert native.episode(1).reference.kind == "sine"
    compare(native, sync, steps=210, seed=[5, 9, 2, 1000])


def test_equal_with_reset_options_and_partial_resets() -> None:
    mask = np.array([True, False, True, False])
    resets = {
        30: {"options": {"plant": {"k": 90.0}, "reference": "sine", "x0": [0.3, 0, 0, 0]}},
        60: {"seed": 3, "options": {"reset_mask": mask.copy(), "randomize": 25, "disturbance": "uniform"}},
        90: {"options": {"reset_mask": ~mask}},
        130: {"seed": [1, 2, 3, 4]},
    }
    compare(*make_pair(disturbance="uniform"), steps=400, resets=resets)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**63 - 3),
    actions=st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=2, max_size=2),
                     min_size=1, max_size=25),
    disturbance=st.sampled_from(["none", "uniform", "sine"]),
    steps=st.integers(1, 9),
    spread=st.one_of(st.none(), st.floats(0.0, 99.0)),
)
def test_property_any_actions_match_the_single_env(
    seed: int, actions: list[list[float]], disturbance: str, steps: int, spread: float | None
) -> None:
    # any float32 actions (huge, infinite or NaN ones diverge), any seed, short episodes
    kwargs = {"disturbance": disturbance, "max_episode_steps": steps, "randomize": spread}
    native, sync = make_pair(num_envs=2, **kwargs)
    assert_same(native.reset(seed=seed), sync.reset(seed=seed), "reset")
    for a in actions:
        act = np.array(a, dtype=np.float32).reshape(2, 1)
        got, want = native.step(act), sync.step(act)
        assert_same(got, want, "step")
        assert native.observation_space.contains(got[0])
        assert np.all(got[1] <= 0.0)


# ---------------------------------------------------------------- Gymnasium contract

def test_make_vec_returns_the_native_vector_env() -> None:
    for mode in (None, "vector_entry_point"):
        envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode=mode, reference="sine")
        assert isinstance(envs, FlexibleJointVectorEnv) and isinstance(envs, VectorEnv)
        assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        assert envs.num_envs == 3 and envs.max_episode_steps == 200
        assert envs.spec is not None and envs.spec.id == ENV_ID
        envs.close()
    assert isinstance(gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync"), SyncVectorEnv)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_spaces_agree_with_the_single_env(dtype: str) -> None:
    envs = FlexibleJointVectorEnv(5, dtype=dtype)
    single = FlexibleJointEnv(dtype=dtype)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == batch_space(single.observation_space, 5)
    assert envs.action_space == batch_space(single.action_space, 5)
    obs, _ = envs.reset(seed=0)
    assert obs.dtype == np.dtype(dtype) and envs.observation_space.contains(obs)
    envs.action_space.seed(0)
    for _ in range(5):
        obs, *_ = envs.step(envs.action_space.sample())
        assert obs.dtype == np.dtype(dtype) and envs.observation_space.contains(obs)


def test_reset_seed_is_deterministic() -> None:
    def run(seed: Any) -> list[Any]:
        envs = FlexibleJointVectorEnv(3, disturbance="uniform", randomize=10, max_episode_steps=20)
        out = [envs.reset(seed=seed)[0]]
        actions = np.random.default_rng(2).uniform(-0.2, 0.2, size=(50, 3, 1)).astype(np.float32)
        for a in actions:
            out.extend(envs.step(a)[:2])
        envs.close()
        return out

    a, b, c = run(8), run(8), run(9)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not all(np.array_equal(x, z) for x, z in zip(a, c, strict=True))
    unseeded = [run(None) for _ in range(2)]  # fresh entropy: another episode each time
    assert not all(np.array_equal(x, y) for x, y in zip(*unseeded, strict=True))


def test_close_is_idempotent_and_final() -> None:
    envs = FlexibleJointVectorEnv(2, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert frames is not None and len(frames) == 2 and frames[0].shape == (400, 400, 3)
    envs.close()
    assert envs.closed
    envs.close()
    with pytest.raises(ConfigError, match="closed"):
        envs.step(np.zeros((2, 1)))
    with pytest.raises(ConfigError, match="closed"):
        envs.reset()


def test_disabled_autoreset_needs_explicit_resets() -> None:
    envs = FlexibleJointVectorEnv(2, autoreset_mode="Disabled", max_episode_steps=3)
    envs.reset(seed=0)
    for _ in range(3):
        *_, truncated, _ = envs.step(np.zeros((2, 1)))
    assert truncated.all()
    with pytest.raises(ConfigError, match="reset_mask"):
        envs.step(np.zeros((2, 1)))
    _, info = envs.reset(options={"reset_mask": np.array([True, False])})
    assert info["_t"].tolist() == [True, False]
    with pytest.raises(ConfigError, match=r"\[1\]"):
        envs.step(np.zeros((2, 1)))


def test_episode_reports_the_drawn_plant_and_options() -> None:
    envs = FlexibleJointVectorEnv(3, randomize=20)
    single = FlexibleJointEnv(randomize=20)
    envs.reset(seed=4)
    for i in range(3):
        single.reset(seed=4 + i)
        assert envs.episode(i) == single.episode
    envs.reset(options={"reference": ["sine", "step", "square"]})
    assert [envs.episode(i).reference.kind for i in range(3)] == ["sine", "step", "square"]
    with pytest.raises(ParameterError):
        envs.episode(3)


def test_steps_release_the_gil_and_threads_agree() -> None:
    assert _vector_step.targetoptions.get("nogil") is True
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, size=(100, 64, 1)).astype(np.float32)

    def run(out: list[Any]) -> None:
        envs = FlexibleJointVectorEnv(64, disturbance="uniform")
        envs.reset(seed=1)
        out.append([envs.step(a)[0] for a in actions][-1])

    serial: list[Any] = []
    run(serial)
    results: list[Any] = []
    threads = [threading.Thread(target=run, args=(results,)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r, serial[0])


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"num_envs": 0}, ParameterError),
        ({"num_envs": 2.5}, ParameterError),
        ({"num_envs": True}, ParameterError),
        ({"max_episode_steps": 0}, ParameterError),
        ({"autoreset_mode": "Later"}, ConfigError),
        ({"reference": ["step", "sine"]}, ConfigError),
        ({"plant": [PlantParams()] * 5}, ConfigError),
        ({"x0": np.zeros((3, 4))}, ParameterError),
        ({"x0": np.zeros((4, 3))}, ParameterError),
        ({"reference": "triangle"}, ConfigError),
        ({"randomize": 100}, ParameterError),
        ({"dtype": "int8"}, ConfigError),
    ],
)
def test_bad_arguments(kwargs: dict[str, Any], error: type) -> None:
    kwargs = {"num_envs": N, **kwargs}
    with pytest.raises(error):
        FlexibleJointVectorEnv(**kwargs)


def test_bad_step_and_reset_input() -> None:
    envs = FlexibleJointVectorEnv(N)
    with pytest.raises(ConfigError, match="reset"):
        envs.step(np.zeros((N, 1)))
    envs.reset(seed=0)
    for bad in (np.zeros((N, 2)), np.zeros(N + 1), np.zeros((N, 1, 1))):
        with pytest.raises(ParameterError, match="shape"):
            envs.step(bad)
    with pytest.raises(ParameterError, match="numbers"):
        envs.step(np.array([["a"]] * N))
    with pytest.raises(ParameterError, match="num_envs"):
        envs.reset(seed=[1, 2])
    with pytest.raises(ParameterError, match="seed"):
        envs.reset(seed=2**63 - 2)  # the last environment's seed would leave the range
    with pytest.raises(ParameterError, match="seed"):
        envs.reset(seed=-1)
    with pytest.raises(ConfigError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True] * N})
    with pytest.raises(ConfigError, match="at least one"):
        envs.reset(options={"reset_mask": np.zeros(N, dtype=bool)})
    with pytest.raises(ConfigError, match="unknown reset option"):
        envs.reset(options={"plant2": {}})
    with pytest.raises(ConfigError, match="num_envs"):
        envs.reset(options={"reference": ["sine"]})
    with pytest.raises(ParameterError, match="randomize"):
        envs.reset(options={"randomize": 120})
    obs, _ = envs.step(np.zeros((N, 1)))[:2]  # still usable after refused input
    assert obs.shape == (N, 6)
