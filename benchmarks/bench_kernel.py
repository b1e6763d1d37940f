"""Speed of the compiled simulation kernel.

What is timed (all episodes: fuzzy-fuzzy, paper gains, step reference, 10 s = 2000 Euler
steps, uniform ±10 rad/s² disturbance redrawn every Euler step, a new seed per episode):

1. ``kernel, 1 episode/call`` — ``flexjoint.kernel.run_batch_serial`` called from Python
   with one pre-packed episode (B = 1, record off): the compiled episode plus Numba's
   dispatch, on one core. This is the figure compared with the 85 µs target.
2. ``simulate_batch(B=1)`` — the public front end, ``simulate_batch(spec, seeds=s,
   disturbance="uniform", parallel=False)``: validation, packing and result objects included.
3. ``kernel, serial batch`` — one ``run_batch_serial`` call over B episodes, per episode.
4. ``plain-Python loop`` — the plain per-step loop of the same episode from
   ``tests/test_kernel.py`` (``reference_episode``, the test suite's independent oracle,
   Python floats and ``math``), with the disturbances drawn by
   ``numpy.random.default_rng(seed)``; and ``NumPy-array loop`` — the same episode with
   the state and the fuzzy rule evaluation as NumPy arrays per step
   (:func:`numpy_array_episode`). The speed-up target is checked against the faster of
   the two.
5. ``batch 1 thread`` / ``batch N threads`` — ``run_batch`` (parallel) over B = 4096
   episodes with ``numba.set_num_threads(1)`` and ``(N)``, best of 7 runs each: on this
   virtual machine the time of a two-thread batch varies by ±10 % from one moment to
   the next.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_kernel.py            # full run (~30 s)
    PYTHONPATH=src python benchmarks/bench_kernel.py --quick    # smoke run (~5 s)
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flexjoint import Disturbance, Reference, SimConfig, paper_preset, simulate_batch
from flexjoint.controllers import fuzzy_domain_array
from flexjoint.kernel import INTEGRATORS, N_CONTROL_SIGNALS, run_batch, run_batch_serial
from flexjoint.plant import PlantParams

ROOT = Path(__file__).resolve().parents[1]
TARGET_EPISODE_US = 85.0
TARGET_SPEEDUP_NUMPY = 100.0
TARGET_SPEEDUP_THREADS = 1.8


def load_oracle():
    """Import the independent reference loop from tests/test_kernel.py."""
    path = ROOT / "tests" / "test_kernel.py"
    spec = importlib.util.spec_from_file_location("flexjoint_test_kernel_oracle", path)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


class Packed:
    """Pre-packed kernel arguments for B episodes (record off)."""

    def __init__(self, B: int, first_seed: int = 0) -> None:
        spec = paper_preset("fuzzy-fuzzy")
        cfg = SimConfig()
        self.B = B
        self.modes = np.full(B, spec.mode, dtype=np.int64)
        self.gains = np.tile(spec.to_array(), (B, 1))
        self.plants = np.tile(PlantParams().to_array(), (B, 1))
        self.dom = fuzzy_domain_array(cfg.e_domain, cfg.de_domain)
        self.x0 = np.zeros((B, 4))
        self.seeds = np.arange(first_seed, first_seed + B, dtype=np.uint64)
        self.ref = Reference("step").to_array()
        self.dist = Disturbance("uniform").to_array()
        self.scalars = (cfg.dt, cfg.steps_per_control, cfg.n_control,
                        INTEGRATORS.index(cfg.integrator), cfg.divergence_limit, False)
        self.rec = (np.zeros((1, 1, 4)), np.zeros((1, 1, N_CONTROL_SIGNALS)), np.zeros((1, 1, 2)))
        self.cost = np.empty(B)
        self.diverged = np.zeros(B, dtype=np.bool_)
        self.n_done = np.zeros(B, dtype=np.int64)
        self.n_states = np.zeros(B, dtype=np.int64)
        self.final = np.empty((B, 4))

    def run(self, kernel) -> None:
        kernel(self.modes, self.gains, self.plants, self.dom, self.x0, self.seeds, self.ref,
               self.dist, *self.scalars, *self.rec, self.cost, self.diverged, self.n_done,
               self.n_states, self.final)


def best_of(repeats: int, fn) -> float:
    """Best wall time (s) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def time_single_kernel(calls: int, repeats: int) -> float:
    one = Packed(1)

    def loop() -> None:
        for i in range(calls):
            one.seeds[0] = i
            one.run(run_batch_serial)

    return best_of(repeats, loop) / calls


def time_front_end(calls: int, repeats: int) -> float:
    spec = paper_preset("fuzzy-fuzzy")

    def loop() -> None:
        for i in range(calls):
            simulate_batch(spec, seeds=i, disturbance="uniform", parallel=False)

    return best_of(repeats, loop) / calls


def time_numpy_loop(oracle, episodes: int) -> tuple[float, float]:
    gains = {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636,
             "flr1": {"kp": (15.27, -11.61), "kd": (0.1, -3.228)},
             "flr2": {"kp": (2.997, -16.94), "kd": (0.9537, -0.1)}}
    plant = PlantParams().to_dict()
    costs = []
    t0 = time.perf_counter()
    for seed in range(episodes):
        d = np.random.default_rng(seed).uniform(-10, 10, size=(2000, 2))
        res = oracle.reference_episode("fuzzy-fuzzy", gains, plant, (0, 0, 0, 0),
                                       oracle.ref_step, d)
        costs.append(res.cost)
    per = (time.perf_counter() - t0) / episodes
    # sanity: the loop computes the same episodes as the kernel
    check = Packed(episodes)
    check.run(run_batch_serial)
    err = float(np.max(np.abs(check.cost - np.array(costs)) / np.abs(check.cost)))
    return per, err


def numpy_array_episode(oracle, d: np.ndarray) -> float:
    """The same fuzzy-fuzzy episode with NumPy arrays per step (state, membership, rules).

    Written here for timing only, from docs/method.md (the rule tables come from the test
    oracle): ``x`` is a length-4 array updated by array arithmetic, and each FLR is
    ``outer(mu_e, mu_de)`` against the singleton matrices. Returns the cost J.
    """
    p = PlantParams()
    kp_table, kd_table = np.array(oracle.KP_TABLE), np.array(oracle.KD_TABLE)
    terms = np.arange(5)

    def flr(e, de, kp_b, kd_b):
        def grades(v, lo, hi):
            w = (hi - lo) / 4.0
            return np.maximum(0.0, 1.0 - np.abs(np.clip(v, lo, hi) - (lo + terms * w)) / w)

        weights = np.outer(grades(e, -np.pi, np.pi), grades(de, -5.0, 5.0))
        c_kp = kp_b[0] + kp_table * (kp_b[1] - kp_b[0]) / 4.0
        c_kd = kd_b[0] + kd_table * (kd_b[1] - kd_b[0]) / 4.0
        total = weights.sum()
        return (weights * c_kp).sum() / total, (weights * c_kd).sum() / total

    mgl = p.m * p.g * p.l
    a = np.array([[0.0, 1.0, 0.0, 0.0], [-p.k / p.I_l, 0.0, p.k / p.I_l, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [p.k / p.I_m, 0.0, -p.k / p.I_m, -p.mu / p.I_m]])
    x = np.zeros(4)
    cost, j = 0.0, 0
    for n in range(200):
        x1d = 1.0 if n * 0.05 < 10.0 else 0.0
        e1, e2 = x1d - x[0], -x[1]
        cost += abs(e1)
        dkp1, dkd1 = flr(e1, e2, (15.27, -11.61), (0.1, -3.228))
        u_pd1 = (52.19 + dkp1) * e1 + (10.18 + dkd1) * e2
        x3d = u_pd1 * p.I_l / p.k + x[0] + mgl * np.cos(x[0]) / p.k
        e3, e4 = x3d - x[2], -x[3]
        dkp2, dkd2 = flr(e3, e4, (2.997, -16.94), (0.9537, -0.1))
        u = (144.5 + dkp2) * e3 + (8.636 + dkd2) * e4 + u_pd1 * p.I_l + mgl * np.cos(x[0])
        for _ in range(10):
            f = a @ x
            f[1] += -(mgl / p.I_l) * np.cos(x[0]) + d[j, 0]
            f[3] += u / p.I_m + d[j, 1]
            x = x + 0.005 * f
            j += 1
    return cost


def time_numpy_array_loop(oracle, episodes: int) -> tuple[float, float]:
    costs = []
    t0 = time.perf_counter()
    for seed in range(episodes):
        d = np.random.default_rng(seed).uniform(-10, 10, size=(2000, 2))
        costs.append(numpy_array_episode(oracle, d))
    per = (time.perf_counter() - t0) / episodes
    check = Packed(episodes)
    check.run(run_batch_serial)
    err = float(np.max(np.abs(check.cost - np.array(costs)) / np.abs(check.cost)))
    return per, err


def time_batches(B: int, thread_counts: tuple[int, ...], repeats: int) -> list[tuple[float, float]]:
    """Best wall time of a parallel batch per thread count, and CPU time / wall time of that run.

    Each thread count is timed in its own block of ``repeats`` runs after one warm-up run
    (alternating them lets OpenMP's spinning idle worker steal time from the one-thread
    runs); the best run of each block is kept.
    """
    batch = Packed(B)
    best = [(math.inf, math.nan) for _ in thread_counts]
    try:
        for k, threads in enumerate(thread_counts):
            numba.set_num_threads(threads)
            batch.run(run_batch)  # warm the thread pool
            for _ in range(repeats):
                c0, w0 = time.process_time(), time.perf_counter()
                batch.run(run_batch)
                wall = time.perf_counter() - w0
                if wall < best[k][0]:
                    best[k] = (wall, (time.process_time() - c0) / wall)
        return best
    finally:
        numba.set_num_threads(1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fast smoke run (fewer repetitions)")
    ap.add_argument("--batch", type=int, default=4096, help="episodes in the threaded batch")
    ap.add_argument("--threads", type=int, default=min(2, numba.config.NUMBA_NUM_THREADS),
                    help="threads for the parallel batch")
    args = ap.parse_args(argv)
    quick = args.quick
    calls, repeats = (200, 3) if quick else (2000, 7)
    fe_calls = 50 if quick else 500
    numpy_episodes = 3 if quick else 20
    batch_repeats = 2 if quick else 7
    B = min(args.batch, 512) if quick else args.batch

    numba.set_num_threads(1)
    t0 = time.perf_counter()
    Packed(1).run(run_batch_serial)  # compile or load from cache
    Packed(2).run(run_batch)
    simulate_batch(paper_preset("fuzzy-fuzzy"), disturbance="uniform", parallel=False)
    warm = time.perf_counter() - t0
    oracle = load_oracle()

    single = time_single_kernel(calls, repeats)
    front = time_front_end(fe_calls, repeats)
    serial_batch = Packed(B)
    serial = best_of(batch_repeats, lambda: serial_batch.run(run_batch_serial)) / B
    numpy_loop, numpy_err = time_numpy_loop(oracle, numpy_episodes)
    array_loop, array_err = time_numpy_array_loop(oracle, max(2, numpy_episodes // 4))
    (one_thread, usage_1), (n_thread, usage_n) = time_batches(B, (1, args.threads), batch_repeats)

    us = 1e6
    rows = [
        ("kernel, 1 episode/call (run_batch_serial, B=1)", single * us, "µs/episode"),
        ("simulate_batch(B=1, parallel=False)", front * us, "µs/episode"),
        (f"kernel, serial batch (B={B})", serial * us, "µs/episode"),
        ("plain-Python per-step loop (tests/test_kernel.py)", numpy_loop * us, "µs/episode"),
        ("NumPy-array per-step loop (numpy_array_episode)", array_loop * us, "µs/episode"),
        (f"batch B={B}, 1 thread (run_batch)", one_thread * 1e3,
         f"ms/batch  (CPU/wall {usage_1:.2f})"),
        (f"batch B={B}, {args.threads} threads (run_batch)", n_thread * 1e3,
         f"ms/batch  (CPU/wall {usage_n:.2f})"),
    ]
    print(f"flexjoint kernel benchmark{' (--quick)' if quick else ''}: fuzzy-fuzzy, 10 s episode, "
          "uniform disturbance redrawn every Euler step")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}, compile/cache load {warm:.1f} s")
    if load > 1.0:
        print("warning: the machine is busy; timings (the thread speed-up above all) are pessimistic")
    print()
    width = max(len(r[0]) for r in rows)
    for name, value, unit in rows:
        print(f"  {name:<{width}}  {value:12.1f} {unit}")
    print()
    speed_numpy = min(numpy_loop, array_loop) / single  # the faster of the two loops
    speed_threads = one_thread / n_thread
    checks = [
        ("single episode", f"{single * us:.1f} µs", f"<= {TARGET_EPISODE_US:.0f} µs",
         single * us <= TARGET_EPISODE_US),
        ("faster loop / kernel", f"{speed_numpy:.0f}x", f">= {TARGET_SPEEDUP_NUMPY:.0f}x",
         speed_numpy >= TARGET_SPEEDUP_NUMPY),
        (f"1 thread / {args.threads} threads", f"{speed_threads:.2f}x",
         f">= {TARGET_SPEEDUP_THREADS}x", speed_threads >= TARGET_SPEEDUP_THREADS),
    ]
    for name, value, target, ok in checks:
        print(f"  {name:<24} {value:>10}   target {target:<10} {'ok' if ok else 'MISSED'}")
    if args.threads > 1 and usage_n < 1.3:
        print("  note: run_batch used about one CPU with several threads: the parallel kernel "
              "was loaded\n  from a cache entry written by the serial one (see docs/conventions.md)")
    print(f"\n  loops vs kernel cost, max relative difference: plain Python {numpy_err:.1e}, "
          f"NumPy arrays {array_err:.1e}")
    print("\nrerun: PYTHONPATH=src python benchmarks/bench_kernel.py" + (" --quick" if quick else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
