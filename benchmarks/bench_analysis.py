"""Speed of the analyses the tuners and the report lean on.

What is timed:

1. ``region_of_attraction`` on a 200 × 200 grid (40 000 ten-second episodes through the
   batch kernel, paper gains) for pd-pd and fuzzy-fuzzy, on the axis pairs
   link angle × link velocity and link angle × motor angle, on one thread and on all
   threads (``numba.set_num_threads``).
2. The vectorized stability check ``spectral_radius_batch`` (Euler and exact-ZOH
   one-period maps) and ``is_stable_batch`` per gain set, for batches of 1, 100 and
   20 000 gain sets drawn uniformly from the paper's tuning box, next to the
   per-spec route (``discretize(linearize(spec))``, what ``analyze`` does) on 200 sets;
   the two routes are compared number for number.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_analysis.py            # full run (~1 min)
    PYTHONPATH=src python benchmarks/bench_analysis.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numba
import numpy as np

from flexjoint import ControllerSpec, paper_preset
from flexjoint.analysis import discretize, is_stable_batch, linearize, region_of_attraction, spectral_radius_batch
from flexjoint.controllers import GAIN_FIELDS
from flexjoint.tuning import default_space

AXES = (("x1", "x2"), ("x1", "x3"))


def best_of(fn, repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls, s."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def box_gains(controller: str, n: int, seed: int = 0) -> np.ndarray:
    """``n`` packed gain sets uniform in the paper's box (FLR bounds of the paper preset)."""
    space = default_space("pd-pd")
    rng = np.random.default_rng(seed)
    base = paper_preset(controller).to_array()
    out = np.tile(base, (n, 1))
    flat = rng.uniform(space.lower, space.upper, size=(n, len(space.names)))
    rows = space.gains_array([dict(zip(space.names, row, strict=True)) for row in flat])
    out[:, :4] = rows[:, :4]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller grids and batches")
    args = ap.parse_args()
    n_grid = 60 if args.quick else 200
    big = 2000 if args.quick else 20_000
    threads = numba.config.NUMBA_NUM_THREADS
    print(f"flexjoint analysis benchmark{' (--quick)' if args.quick else ''}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, {threads} Numba threads")
    print()

    # warm-up (compilation, symbolic caches)
    for name in ("pd-pd", "fuzzy-fuzzy"):
        region_of_attraction(paper_preset(name), n=8)
        spectral_radius_batch(name, box_gains(name, 4))

    print(f"1. region of attraction, {n_grid} × {n_grid} grid = {n_grid * n_grid} episodes of 10 s")
    for name in ("pd-pd", "fuzzy-fuzzy"):
        spec = paper_preset(name)
        for axes in AXES:
            numba.set_num_threads(1)
            t1 = best_of(lambda spec=spec, axes=axes: region_of_attraction(spec, axes=axes, n=n_grid), 1)
            numba.set_num_threads(threads)
            tn = best_of(lambda spec=spec, axes=axes: region_of_attraction(spec, axes=axes, n=n_grid), 1)
            roa = region_of_attraction(spec, axes=axes, n=n_grid)
            print(f"   {name:<12} {axes[0]} × {axes[1]}:  1 thread {t1:6.2f} s,  {threads} threads "
                  f"{tn:6.2f} s   ({100 * roa.converged.mean():.1f} % converge)")
    print()

    print("2. stability check, µs per gain set (gains uniform in the paper's box)")
    for name in ("pd-pd", "fuzzy-fuzzy"):
        for method in ("euler", "zoh"):
            cells = []
            for b in (1, 100, big):
                g = box_gains(name, b, seed=b)
                t = best_of(lambda g=g, method=method, name=name: spectral_radius_batch(name, g, method=method),
                            3 if b == big else 20)
                cells.append(f"B={b}: {1e6 * t / b:9.1f}")
            print(f"   spectral_radius_batch {name:<12} {method:<6} " + "   ".join(cells))
        g = box_gains(name, big, seed=1)
        t = best_of(lambda g=g, name=name: is_stable_batch(name, g), 3)
        print(f"   is_stable_batch       {name:<12} both   B={big}: {1e6 * t / big:9.1f}  (Euler and exact-ZOH maps)")
        # the per-spec route, and agreement with it
        few = box_gains(name, 200, seed=2)
        specs = [ControllerSpec.from_flat(name, dict(zip(GAIN_FIELDS, row, strict=True))) for row in few]
        t0 = time.perf_counter()
        slow = np.array([discretize(linearize(s), "euler").spectral_radius for s in specs])
        t_slow = (time.perf_counter() - t0) / len(specs)
        fast = spectral_radius_batch(name, few)
        print(f"   per spec (linearize + discretize) {name:<12} {1e6 * t_slow:9.1f} µs/set; "
              f"max |difference| {np.max(np.abs(slow - fast)):.1e}")
    print()


if __name__ == "__main__":
    main()
