"""Episode cost of the classical baselines against the paper's controllers, side by side.

What is timed: ``simulate_batch`` of ``--episodes`` episodes (serial, one thread; the
paper's 10 s step, uniform ±10 rad/s² disturbance, default parameters / published gains)
for ``pd-pd``, ``fuzzy-fuzzy``, ``lqr``, ``feedback-linearization`` and ``composite``, in
interleaved rounds; the best round of each is kept. Times are the thread's CPU time
(``time.thread_time``), so waiting for a core on a shared machine is not counted. Before
timing, every kernel is compiled (or loaded from Numba's cache) once.

The LQR's gain is designed in Python before the kernel (one ``dlqr`` per distinct
parameter set and model, cached); the batch shares one parameter row, so that cost is
paid once and is reported separately (``lqr design``: the first, uncached design).

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_baselines.py            # full run
    PYTHONPATH=src python benchmarks/bench_baselines.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flexjoint import paper_preset, simulate_batch
from flexjoint.baselines import BASELINES, LQRSpec, default_spec, lqr_design


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="200 episodes, 2 rounds")
    args = parser.parse_args()
    n, rounds = (200, 2) if args.quick else (args.episodes, args.rounds)
    specs = [paper_preset("pd-pd"), paper_preset("fuzzy-fuzzy"), *(default_spec(b) for b in BASELINES)]
    seeds = np.arange(n)
    for spec in specs:  # compile / load the kernels
        simulate_batch(spec, seeds=seeds[:2], disturbance="uniform", parallel=False)
    best = {s.name: np.inf for s in specs}
    for _ in range(rounds):
        for spec in specs:
            t0 = time.thread_time()
            simulate_batch(spec, seeds=seeds, disturbance="uniform", parallel=False)
            best[spec.name] = min(best[spec.name], time.thread_time() - t0)
    base = best["pd-pd"]
    print(f"{n} episodes per controller, best of {rounds} rounds, thread CPU time")
    for name, t in best.items():
        print(f"  {name:<24} {t * 1e6 / n:8.1f} µs/episode   {t / base:5.2f} × pd-pd")
    t0 = time.thread_time()
    lqr_design(LQRSpec(log10_q1=4.123456), None, 1.0, 0.05)
    print(f"  lqr design (one dlqr, uncached): {(time.thread_time() - t0) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
