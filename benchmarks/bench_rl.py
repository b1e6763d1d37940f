"""A learned controller: PPO on the native vector environment, scored like the others.

1. Trains Stable-Baselines3's PPO for a fixed budget of environment steps on
   :class:`flexjoint.rl.sb3.SB3VecEnv` (the native vector environment, 64 copies): the
   paper's step reference, its uniform ±10 rad/s² disturbance, the default torque scale
   (512 N·m), observations and rewards normalized by ``VecNormalize``. Episodes whose
   tracking error exceeds 3 rad end early (``error_limit``, penalty 200): without it
   PPO does not learn this task (the random early policies spin the link, and those
   episodes' huge costs swamp the learning signal). One PyTorch thread.
2. Exports the deterministic actor as a NumPy :class:`flexjoint.rl.MLPPolicy` (the
   package's ``data/learned_ppo.npz``, a few kB).
3. Evaluates it with the paper's cost ``J = Σ_{n=0}^{199} |e1(t_n)|`` (no error limit,
   nothing but the plain environment) on the same episodes as the controllers — the
   paper's pd-pd and fuzzy-fuzzy (published gains) and the box-optimal pd-pd gains of the
   tuner benchmark — and zero torque, in two scenarios: the nominal step and the step under
   the uniform disturbance, 100 seeded episodes each (``evaluate_policy`` / ``simulate_batch``).

Run from the repository root (a few CPU-minutes; the figures go to the README)::

    PYTHONPATH=src python benchmarks/bench_rl.py                 # train, save, evaluate
    PYTHONPATH=src python benchmarks/bench_rl.py --evaluate-only # evaluate the saved policy
    PYTHONPATH=src python benchmarks/bench_rl.py --quick         # smoke run, writes nothing
    PYTHONPATH=src python benchmarks/bench_rl.py --error-limit none --env-steps 600000 --no-save  # ablation
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

import flexjoint
from flexjoint import ControllerSpec, paper_preset, simulate_batch
from flexjoint.rl import MLPPolicy, PolicyEvaluation, evaluate_policy, load_policy

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "src" / "flexjoint" / "data" / "learned_ppo.npz"
RESULTS = ROOT / "benchmarks" / "results" / "rl.json"
TUNERS = ROOT / "benchmarks" / "results" / "tuners.json"
SCENARIOS = {"nominal": "none", "uniform": "uniform"}
TRAIN_ENV: dict[str, Any] = {"disturbance": "uniform", "error_limit": 3.0, "divergence_penalty": 200.0,
                             "max_episode_steps": 200}
PPO_KWARGS: dict[str, Any] = {"n_steps": 128, "batch_size": 2048, "n_epochs": 10, "learning_rate": 3e-4,
                              "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2}
POLICY_KWARGS: dict[str, Any] = {"net_arch": [64, 64], "log_std_init": -2.0}


def train(env_steps: int, num_envs: int, seed: int, train_env: dict[str, Any]) -> tuple[MLPPolicy, dict[str, Any]]:
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from flexjoint.rl.sb3 import SB3VecEnv

    torch.set_num_threads(1)
    env = VecNormalize(VecMonitor(SB3VecEnv(num_envs, **train_env)), norm_obs=True, norm_reward=True,
                       gamma=PPO_KWARGS["gamma"])
    model = PPO("MlpPolicy", env, policy_kwargs=POLICY_KWARGS, seed=seed, device="cpu", **PPO_KWARGS)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=env_steps)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    returns = [float(e["r"]) for e in model.ep_info_buffer]
    training = {
        "env_steps": int(model.num_timesteps), "budget": env_steps, "num_envs": num_envs, "seed": seed,
        "wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "torch_threads": 1,
        "last_100_training_returns_mean": float(np.mean(returns)) if returns else None,
        "train_env": train_env, "ppo": PPO_KWARGS, "policy": {**POLICY_KWARGS, "activation": "tanh"},
        "versions": {"flexjoint": flexjoint.__version__, "stable_baselines3": stable_baselines3.__version__,
                     "torch": torch.__version__},
        "load_average_at_end": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    meta = {"algorithm": "PPO", "env": {"u_max": 512.0, "dtype": "float32"}, "training": training}
    policy = MLPPolicy.from_sb3(model, env, metadata=meta)
    env.close()
    return policy, training


def box_optimum() -> ControllerSpec | None:
    """The pd-pd box optimum of the tuner benchmark (its DE reference), if that file is present."""
    if not TUNERS.exists():
        return None
    params = json.loads(TUNERS.read_text(encoding="utf-8"))["pd-pd/none"]["de"]["params"]
    return ControllerSpec("pd-pd", **params)


def evaluate(policy: MLPPolicy, episodes: int) -> list[dict[str, Any]]:
    seeds = list(range(episodes))
    controllers: list[tuple[str, str, ControllerSpec | None]] = [
        ("pd-pd", "published", paper_preset("pd-pd")),
        ("fuzzy-fuzzy", "published", paper_preset("fuzzy-fuzzy")),
        ("pd-pd", "box-optimal", box_optimum()),
        ("learned", "ppo", None),
        ("zero-torque", "none", None),
    ]
    rows = []
    for scenario, disturbance in SCENARIOS.items():
        for name, gains, spec in controllers:
            if name == "learned":
                ev = evaluate_policy(policy, seeds=seeds, disturbance=disturbance,
                                     u_max=policy.metadata["env"]["u_max"], dtype=policy.metadata["env"]["dtype"])
            elif name == "zero-torque":  # doing nothing: what any learner has to beat
                ev = evaluate_policy(lambda obs: np.zeros((len(obs), 1)), seeds=seeds, disturbance=disturbance)
            elif spec is None:
                continue
            else:
                ev = PolicyEvaluation.from_batch(simulate_batch(spec, seeds=seeds, disturbance=disturbance,
                                                                record=True))
            row = {"controller": name, "gains": gains, "scenario": scenario, "disturbance": disturbance,
                   **{k: v for k, v in ev.to_dict().items() if k != "scenario"},
                   "seeds": seeds, "costs": [None if not np.isfinite(c) else float(c) for c in ev.cost]}
            rows.append(row)
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    print(f"{'scenario':9s} {'controller':12s} {'gains':12s} {'mean J':>8s} {'CVaR95':>8s} {'worst':>8s} "
          f"{'fail':>6s} {'peak |u|':>9s}")
    for r in rows:
        def f(v: Any) -> str:
            return "n/a" if v is None else f"{v:.4g}"
        print(f"{r['scenario']:9s} {r['controller']:12s} {r['gains']:12s} {f(r['mean_cost']):>8s} "
              f"{f(r['cvar95_cost']):>8s} {f(r['worst_cost']):>8s} {100 * r['failure_rate']:5.1f}% "
              f"{f(r['peak_torque']):>9s}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=1_500_000, help="training budget (environment steps)")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per scenario")
    parser.add_argument("--evaluate-only", action="store_true", help="evaluate the saved policy, do not train")
    parser.add_argument("--error-limit", default=str(TRAIN_ENV["error_limit"]), metavar="RAD|none",
                        help="training episodes end when |e1| exceeds this (default 3; 'none': never)")
    parser.add_argument("--no-save", action="store_true", help="do not write the policy or the results file")
    parser.add_argument("--quick", action="store_true", help="smoke run: 20 000 steps, 10 episodes, no files")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_rl on {platform.machine()}, {os.cpu_count()} CPUs, load average {load:.2f}")
    if args.evaluate_only:
        policy = load_policy(POLICY)
        training = policy.metadata["training"]
    else:
        steps = 20_000 if args.quick else args.env_steps
        print(f"training PPO for {steps} environment steps on {args.num_envs} native environments ...", flush=True)
        train_env = dict(TRAIN_ENV)
        train_env["error_limit"] = None if args.error_limit == "none" else float(args.error_limit)
        policy, training = train(steps, args.num_envs, args.seed, train_env)
        print(f"  {training['env_steps']} steps in {training['wall_s']} s wall, {training['cpu_s']} s CPU "
              f"(mean training return of the last episodes {training['last_100_training_returns_mean']:.4g})")
        if not (args.quick or args.no_save):
            policy.save(POLICY)
            print(f"  saved {POLICY.relative_to(ROOT)} ({POLICY.stat().st_size} bytes, "
                  f"{policy.n_parameters} parameters)")
    rows = evaluate(policy, 10 if args.quick else args.episodes)
    print_table(rows)
    if not (args.quick or args.no_save):
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps({"training": training, "results": rows}, indent=1) + "\n", encoding="utf-8")
        print(f"wrote {RESULTS.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
