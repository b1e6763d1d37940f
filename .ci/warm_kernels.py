"""Compile the Numba kernels the test suite uses once, before it runs (CI only).

A fresh clone has no Numba cache, and the two pytest-xdist workers would otherwise compile
the same kernels side by side. ``python .ci/warm_kernels.py K N`` compiles every N-th job
starting at K (run N of them at once); each job is a tiny episode batch, so what it costs is
the compilation, which Numba caches on disk for the test processes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable


def _single_link(name: str, integrator: str, it2: bool = False) -> Callable[[], object]:
    def job() -> object:
        from flexjoint import SimConfig, paper_preset, simulate_batch
        from flexjoint.controllers import load_gains

        spec = paper_preset(name) if name in ("single-pd", "pd-pd", "fuzzy-fuzzy") else load_gains("paper", name)
        if it2:
            from flexjoint.fuzzy_it2 import Footprint

            spec = spec.with_footprint(Footprint()) if hasattr(spec, "with_footprint") else spec
        return simulate_batch(spec, seeds=[0, 1], disturbance="uniform",
                              config=SimConfig(duration=0.1, integrator=integrator))
    return job


def _arm(integrator: str) -> Callable[[], object]:
    def job() -> object:
        from flexjoint import SimConfig, simulate_batch
        from flexjoint.arm import ArmParams
        from flexjoint.arm.control import ArmGains

        return simulate_batch(ArmGains.preset("fuzzy-fuzzy"), plant=ArmParams.preset("two-link"), seeds=[0, 1],
                              config=SimConfig(duration=0.1, integrator=integrator))
    return job


def _vector_env() -> object:
    import gymnasium as gym

    import flexjoint  # noqa: F401 - registers the environments

    env = gym.make_vec("flexjoint/FlexibleJoint-v0", num_envs=2)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    return env


JOBS: list[tuple[str, Callable[[], object]]] = [
    *[(f"cascade/{i}", _single_link("fuzzy-fuzzy", i)) for i in ("euler", "rk4", "exact")],
    *[(f"arm/{i}", _arm(i)) for i in ("euler", "rk4", "exact")],
    *[(f"{b}/{i}", _single_link(b, i)) for b in ("lqr", "feedback-linearization", "composite", "learned")
      for i in ("euler", "rk4", "exact")],
    ("vector-env", _vector_env),
]


def main(argv: list[str]) -> int:
    """Run jobs ``K, K + N, …`` (``argv = [K, N]``; all jobs without arguments)."""
    k, n = (int(argv[0]), int(argv[1])) if len(argv) == 2 else (0, 1)
    for name, job in JOBS[k::n]:
        t0 = time.perf_counter()
        try:
            job()
        except Exception as exc:  # warming is best effort; the tests report real failures
            print(f"warm {name}: skipped ({type(exc).__name__}: {exc})", flush=True)
            continue
        print(f"warm {name}: {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
