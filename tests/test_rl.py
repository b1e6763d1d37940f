from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import flexjoint  # noqa: F401 - registers the environment
from flexjoint import ConfigError, ParameterError, PlantParams, control, paper_preset, simulate_batch
from flexjoint.env import ENV_ID
from flexjoint.rl import LEARNED_POLICY, MLPPolicy, PolicyEvaluation, evaluate_learned, evaluate_policy, load_policy

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "rl.json"


def batch_pd(spec: Any, plant: PlantParams | None = None, u_max: float = 512.0) -> Any:
    """A batch policy applying a controller's torque exactly (float64 actions)."""
    def policy(obs: np.ndarray) -> np.ndarray:
        return np.array([[control(o[:4], o[4], o[5], spec, plant).u / u_max] for o in obs])
    return policy


def random_policy(seed: int = 0, hidden: tuple[int, ...] = (8, 8), **kwargs: Any) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    sizes = (6, *hidden, 1)
    return MLPPolicy(
        weights=tuple(rng.normal(0, 0.5, (a, b)) for a, b in itertools.pairwise(sizes)),
        biases=tuple(rng.normal(0, 0.1, b) for b in sizes[1:]), **kwargs,
    )


# ---------------------------------------------------------------- evaluation = the cost J

@pytest.mark.parametrize("disturbance", ["none", "uniform"])
def test_evaluate_policy_gives_the_simulators_cost(disturbance: str) -> None:
    spec = paper_preset("pd-pd")
    seeds = [0, 3, 17]
    got = evaluate_policy(batch_pd(spec), seeds=seeds, disturbance=disturbance, dtype="float64")
    res = simulate_batch(spec, seeds=seeds, disturbance=disturbance, record=True)
    np.testing.assert_array_equal(got.cost, res.cost)  # the same episodes, the same J
    want = PolicyEvaluation.from_batch(res)
    np.testing.assert_array_equal(got.peak_torque, want.peak_torque)
    assert got.to_dict()["mean_cost"] == want.to_dict()["mean_cost"]
    assert got.scenario["disturbance"]["kind"] == disturbance


def test_evaluation_counts_divergence_and_summarizes() -> None:
    spec = paper_preset("single-pd")  # diverges at t ≈ 1.26 s
    u_max = 2.0**30
    ev = evaluate_policy(batch_pd(spec, u_max=u_max), seeds=[0, 1], u_max=u_max, dtype="float64")
    assert ev.diverged.all() and np.isinf(ev.cost).all() and ev.failure_rate == 1.0
    assert math.isnan(ev.mean_cost) and ev.to_dict()["mean_cost"] is None
    costs = np.array([5.0, 1.0, np.inf, 3.0] + [2.0] * 36)
    summary = PolicyEvaluation(cost=costs, diverged=np.isinf(costs), peak_torque=np.arange(40.0),
                               seeds=np.arange(40))
    finite = np.sort(costs[np.isfinite(costs)])  # 39 finite costs: CVaR95 is the mean of the worst 2
    assert summary.mean_cost == pytest.approx(finite.mean())
    assert summary.cvar95_cost == pytest.approx((5.0 + 3.0) / 2)
    assert summary.worst_cost == 5.0 and summary.failure_rate == 1 / 40 and summary.max_peak_torque == 39.0
    json.dumps(summary.to_dict(), allow_nan=False)


def test_evaluation_with_a_torque_limit_saturates_the_policy_torque() -> None:
    ev = evaluate_policy(lambda o: np.full((len(o), 1), 0.5), seeds=[0], torque_limit=100.0, duration=0.2)
    assert ev.peak_torque[0] == 100.0  # clip(512 · 0.5, ±100)
    ev = evaluate_policy(lambda o: np.full((len(o), 1), 0.1), seeds=[0], torque_limit=100.0, duration=0.2)
    assert ev.peak_torque[0] == pytest.approx(51.2)
    assert ev.scenario["torque_limit"] == 100.0


def test_evaluation_is_reproducible_and_takes_per_episode_plants() -> None:
    pol = random_policy(1, activation="relu")
    a = evaluate_policy(pol, seeds=range(6), disturbance="uniform", randomize=10)
    b = evaluate_policy(pol, seeds=range(6), disturbance="uniform", randomize=10)
    np.testing.assert_array_equal(a.cost, b.cost)
    plants = [PlantParams(k=80.0 + 10 * i) for i in range(3)]
    c = evaluate_policy(pol, seeds=[0, 0, 0], plant=plants)
    assert len(set(c.cost.tolist())) == 3 and c.scenario["plant"] == "per episode"
    with pytest.raises(ParameterError):
        evaluate_policy(pol, seeds=[])
    with pytest.raises(ParameterError):
        evaluate_policy(pol, seeds=[-1])


# ---------------------------------------------------------------- the NumPy policy

def test_policy_file_round_trip(tmp_path: Path) -> None:
    pol = random_policy(2, obs_mean=np.arange(6.0), obs_var=np.ones(6), obs_clip=5.0,
                        metadata={"algorithm": "test"})
    path = pol.save(tmp_path / "p.npz")
    again = MLPPolicy.load(path)
    obs = np.random.default_rng(0).normal(size=(20, 6))
    np.testing.assert_array_equal(pol(obs), again(obs))
    assert again.metadata == {"algorithm": "test"} and again.n_parameters == pol.n_parameters
    assert pol(obs[0]).shape == (1,) and pol(obs).shape == (20, 1) and pol(obs).dtype == np.float32
    assert np.all(np.abs(pol(obs * 100)) <= 1.0)


def test_bad_policies_and_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="6 inputs"):
        MLPPolicy(weights=(np.zeros((5, 1)),), biases=(np.zeros(1),))
    with pytest.raises(ParameterError, match="1 output"):
        MLPPolicy(weights=(np.zeros((6, 2)),), biases=(np.zeros(2),))
    with pytest.raises(ParameterError, match="non-finite"):
        MLPPolicy(weights=(np.full((6, 1), np.nan),), biases=(np.zeros(1),))
    with pytest.raises(ConfigError, match="activation"):
        random_policy(activation="gelu")
    with pytest.raises(ParameterError, match="both"):
        random_policy(obs_mean=np.zeros(6))
    with pytest.raises(ConfigError, match="JSON"):
        random_policy(metadata={"x": object()})
    with pytest.raises(ConfigError, match="not found"):
        MLPPolicy.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="cannot read"):
        MLPPolicy.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ConfigError, match="not a flexjoint policy"):
        MLPPolicy.load(tmp_path / "other.npz")
    with pytest.raises(ParameterError, match="shape"):
        random_policy()(np.zeros((3, 5)))


def test_packaged_learned_policy_loads_and_its_result_reproduces() -> None:
    pol = load_policy()
    assert LEARNED_POLICY.endswith(".npz") and pol.metadata["algorithm"] == "PPO"
    record = json.loads(RESULTS.read_text(encoding="utf-8"))
    assert record["training"]["env_steps"] == pol.metadata["training"]["env_steps"]
    rows = [row for row in record["results"] if row["controller"] == "learned"]
    assert {row["scenario"] for row in rows} == {"nominal", "uniform"}
    for row in rows:  # the first 20 episodes of each scenario, re-evaluated
        ev = evaluate_learned(seeds=row["seeds"][:20], disturbance=row["disturbance"])
        assert not ev.diverged.any()
        np.testing.assert_allclose(ev.cost, row["costs"][:20], rtol=1e-9)


# ---------------------------------------------------------------- Stable-Baselines3 (flexjoint[rl])

@pytest.fixture
def sb3() -> Any:
    return pytest.importorskip("stable_baselines3")


def test_policy_from_sb3_equals_predict(sb3: Any) -> None:
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env = gym.make(ENV_ID)
    obs = np.random.default_rng(0).normal(0.0, 2.0, size=(64, 6)).astype(np.float32)
    for algo, kwargs in ((PPO, {}), (SAC, {"buffer_size": 1000})):
        model = algo("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, seed=1, device="cpu", **kwargs)
        want, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(MLPPolicy.from_sb3(model)(obs), want, atol=2e-6)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID, disturbance="uniform")]))
    venv.reset()
    for _ in range(30):
        venv.step(np.random.default_rng(1).uniform(-0.1, 0.1, (1, 1)).astype(np.float32))
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, seed=1, device="cpu")
    want, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(MLPPolicy.from_sb3(model, venv)(obs), want, atol=2e-6)


def test_sb3_vec_env_equals_dummy_vec_env_over_episodes(sb3: Any) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from flexjoint.rl.sb3 import SB3VecEnv

    kw = {"disturbance": "uniform", "reference": "sine", "randomize": 10}
    for extra, steps, scale in (({}, 430, 0.3), ({"u_max": 2.0**30}, 60, 1.0), ({"error_limit": 0.7}, 120, 0.1)):
        ours = SB3VecEnv(3, max_episode_steps=200, **kw, **extra)
        theirs = DummyVecEnv([lambda e=extra: gym.make(ENV_ID, **kw, **e) for _ in range(3)])
        ours.seed(21)
        theirs.seed(21)
        np.testing.assert_array_equal(ours.reset(), theirs.reset())
        assert ours.reset_infos == theirs.reset_infos
        rng = np.random.default_rng(4)
        dones = 0
        for k in range(steps):
            actions = rng.uniform(-scale, scale, size=(3, 1)).astype(np.float32)
            got, want = ours.step(actions), theirs.step(actions)
            for a, b in zip(got[:3], want[:3], strict=True):
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
            for a, b in zip(got[3], want[3], strict=True):
                assert a.keys() == b.keys()
                for key in b:
                    if key == "terminal_observation":
                        assert a[key].dtype == b[key].dtype
                        np.testing.assert_array_equal(a[key], b[key])
                    else:
                        assert a[key] == b[key], (k, key)
            assert ours.reset_infos == theirs.reset_infos
            dones += int(want[2].sum())
        assert dones >= 3
        ours.close()


def test_sb3_vec_env_contract(sb3: Any) -> None:
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize

    from flexjoint.rl.sb3 import SB3VecEnv

    spec = paper_preset("pd-pd")
    raw = SB3VecEnv(2, dtype="float64", max_episode_steps=200)
    env = VecMonitor(VecCheckNan(raw, raise_exception=True))
    env.seed(0)
    obs = env.reset()
    returns = []
    for _ in range(200):
        obs, _, dones, infos = env.step(batch_pd(spec)(obs))
        returns += [info["episode"]["r"] for info in infos if "episode" in info]
    cost = simulate_batch(spec, seeds=[0]).cost[0]
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    np.testing.assert_allclose(returns, [-cost, -cost], rtol=1e-6)  # VecMonitor keeps float32-ish sums
    assert raw.get_attr("render_mode") == [None, None] and raw.get_attr("u_max", [1]) == [512.0]
    assert raw.env_is_wrapped(gym.Wrapper) == [False, False]
    raw.set_options({"x0": [0.5, 0.0, 0.0, 0.0]})
    obs = raw.reset()
    assert obs[:, 0].tolist() == [0.5, 0.5]
    raw.set_options([{"x0": [0.1, 0, 0, 0]}, {"reference": "sine"}])
    obs = raw.reset()
    assert obs[0, 0] == 0.1 and obs[1, 4] == 0.0 and obs[1, 5] == 1.0
    with pytest.raises(ConfigError):
        raw.set_attr("u_max", 1.0, indices=[0])
    with pytest.raises(ConfigError, match="same step"):
        SB3VecEnv(2, autoreset_mode="NextStep")
    norm = VecNormalize(SB3VecEnv(4, disturbance="uniform"))
    norm.reset()
    for _ in range(5):
        norm.step(np.zeros((4, 1), dtype=np.float32))
    env.close()


def test_ppo_runs_end_to_end_on_the_native_vector_env(sb3: Any, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    from flexjoint.rl.sb3 import SB3VecEnv

    env = SB3VecEnv(8, disturbance="uniform", error_limit=3.0)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16, 16]},
                seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    pol = MLPPolicy.from_sb3(model, metadata={"algorithm": "PPO"})
    obs = env.reset()
    want, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(pol(obs), want, atol=2e-6)
    ev = evaluate_policy(MLPPolicy.load(pol.save(tmp_path / "ppo.npz")), seeds=range(4))
    assert ev.episodes == 4
    env.close()


# ------------------------------------------------------------------ the learned controller in the kernel

def test_learned_controller_in_the_kernel_equals_the_vector_env_evaluation() -> None:
    from flexjoint import simulate_batch
    from flexjoint.rl import evaluate_learned
    from flexjoint.rl.law import LearnedSpec, pack_policy, unpack_policy

    spec = LearnedSpec.packaged()
    policy, u_max = unpack_policy(pack_policy(spec.policy, spec.u_max))
    assert u_max == spec.u_max
    for a, b in zip(policy.weights, spec.policy.weights, strict=True):
        np.testing.assert_array_equal(a, b)
    seeds = np.arange(8)
    kernel = simulate_batch(spec, seeds=seeds, disturbance="uniform")
    env = evaluate_learned(seeds=seeds, disturbance="uniform")
    np.testing.assert_allclose(kernel.cost, env.cost, rtol=1e-9)
    rec = simulate_batch(spec, seeds=[0], disturbance="uniform", record=True).trajectory(0)
    assert rec.controller.name == "learned" and rec.controller.u_max == spec.u_max


@pytest.mark.parametrize(("argv", "message"), [
    (["analyze", "--controller", "learned"], "learned has no linearized loop to analyze"),
    (["tune", "--controller", "learned", "--study", "{tmp}/s.db", "--budget", "2"],
     "learned has no parameters to tune"),
])
def test_learned_is_refused_where_it_has_nothing_to_offer(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from flexjoint.cli import main

    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "s.db").exists()  # nothing half-made
