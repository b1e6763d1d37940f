"""Speed of the native vector environment against Gymnasium's SyncVectorEnv.

What is timed, side by side in one run, for ``N`` environments (1024 by default), the
default environment (step reference, no disturbance) and the paper's uniform
disturbance, with random float32 actions:

1. :class:`flexjoint.vector_env.FlexibleJointVectorEnv` (``gymnasium.make_vec(...,
   vectorization_mode="vector_entry_point")``): best of 5 blocks of ``--steps`` vector
   steps, after a warm-up that compiles the kernel. Autoresets happen inside (episodes
   of 200 steps).
2. ``gymnasium.vector.SyncVectorEnv`` of ``gymnasium.make(...)`` single environments
   (``vectorization_mode="sync"``) with the same ``N``: best of 3 blocks of
   ``--sync-steps`` vector steps.

Printed: environment steps per second (``N`` × vector steps / s), the ratio, and the
targets (≥ 10⁶ env steps/s; ≥ 50× SyncVectorEnv). Also the per-call overhead at
``N = 1``. The machine's load average is printed: on a busy machine both figures drop.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_vector_env.py [--output benchmarks/results/vector_env.json]
    PYTHONPATH=src python benchmarks/bench_vector_env.py --quick
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import flexjoint  # noqa: F401 - registers the environment
from flexjoint.env import ENV_ID

SCENARIOS: dict[str, dict[str, Any]] = {"default": {}, "uniform": {"disturbance": "uniform"}}


def time_steps(envs: Any, actions: np.ndarray, steps: int, blocks: int) -> float:
    """Best wall time of ``blocks`` runs of ``steps`` vector steps, s per vector step."""
    best = math.inf
    for b in range(blocks):
        t0 = time.perf_counter()
        for k in range(steps):
            envs.step(actions[(b * steps + k) % len(actions)])
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=400, help="native vector steps per timed block")
    parser.add_argument("--sync-steps", type=int, default=10, help="SyncVectorEnv vector steps per timed block")
    parser.add_argument("--quick", action="store_true", help="a smoke run (few steps)")
    parser.add_argument("--output", type=Path, default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)
    n = args.num_envs
    steps, sync_steps, blocks = (args.steps, args.sync_steps, 5) if not args.quick else (20, 2, 2)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"flexjoint native vector env vs SyncVectorEnv, N = {n}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}")
    if load > 1.0:
        print("  note: the machine is busy (load average > 1); figures are lower than on an idle machine")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(64, n, 1)).astype(np.float32)
    rows = []
    for name, kwargs in SCENARIOS.items():
        native = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        native.reset(seed=0)
        time_steps(native, actions, 5, 1)  # compile / warm up
        t_native = time_steps(native, actions, steps, blocks)
        native.close()
        sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
        sync.reset(seed=0)
        time_steps(sync, actions, 1, 1)
        t_sync = time_steps(sync, actions, sync_steps, min(blocks, 3))
        sync.close()
        row = {"scenario": name, "num_envs": n, "native_env_steps_per_s": n / t_native,
               "sync_env_steps_per_s": n / t_sync, "speedup": t_sync / t_native,
               "native_us_per_vector_step": 1e6 * t_native, "sync_ms_per_vector_step": 1e3 * t_sync}
        rows.append(row)
        print(f"  {name:8s} native {row['native_env_steps_per_s'] / 1e6:6.2f} M env steps/s "
              f"({row['native_us_per_vector_step']:7.1f} µs per vector step)   "
              f"SyncVectorEnv {row['sync_env_steps_per_s'] / 1e3:6.1f} k env steps/s   "
              f"ratio {row['speedup']:6.1f}x")
    one = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point")
    one.reset(seed=0)
    overhead = time_steps(one, np.zeros((1, 1, 1), dtype=np.float32), max(steps, 200) * 5, blocks)
    one.close()
    print(f"  per-call overhead at N = 1: {1e6 * overhead:.1f} µs per step")
    worst = min(rows, key=lambda r: r["native_env_steps_per_s"])
    lowest_ratio = min(r["speedup"] for r in rows)
    ok_speed = worst["native_env_steps_per_s"] >= 1e6
    ok_ratio = lowest_ratio >= 50
    print(f"targets: >= 1e6 env steps/s at N = {n}: {'met' if ok_speed else 'NOT met'} "
          f"({worst['native_env_steps_per_s'] / 1e6:.2f} M); >= 50x SyncVectorEnv: "
          f"{'met' if ok_ratio else 'NOT met'} ({lowest_ratio:.0f}x)")
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        result = {"load_average": load, "cpus": os.cpu_count(), "rows": rows,
                  "overhead_us_per_step_n1": 1e6 * overhead, "quick": args.quick}
        args.output.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
