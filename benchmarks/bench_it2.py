"""Cost of one interval type-2 regulator evaluation against type-1, side by side in one run.

What is timed: compiled loops (Numba, one core) of 10⁶ regulator evaluations each,

* ``type-1`` — :func:`flexjoint.fuzzy.flr_scalar`,
* ``IT2-KM`` / ``IT2-NT`` — :func:`flexjoint.fuzzy_it2.flr_it2_scalar` with Karnik–Mendel
  and Nie–Tan type reduction (footprint ``--blur``/``--height``, the defaults by default),

on two input sets: the (e1, e2) and (e3, e4) inputs that FLR1 and FLR2 see in
fuzzy-fuzzy episodes (paper gains, step reference, uniform ±10 rad/s² disturbance,
several seeds; each control step evaluates FLR1 then FLR2 with their own bounds, as the
kernel does), and inputs drawn uniformly over the input domains (harder on branch
prediction). The loops run in interleaved rounds; the best round of each is kept. Times
are the thread's CPU time (``time.thread_time``), so the time the process waits for a
core on a shared machine is not counted; cache and memory contention still is.

Whole episodes are timed too: type-1, IT2-KM and IT2-NT fuzzy-fuzzy batches through
``simulate_batch`` (serial, uniform disturbance, the compiled kernel with the IT2 engine
inlined), in the same rounds; their ratios are the targets (KM ≤ 2×, NT ≤ 1.3× type-1).
The episode-level effect is also predicted from the per-call difference: a fuzzy-fuzzy
episode evaluates ``2 × n_control = 400`` regulators, so

    predicted episode ratio = (t_episode + 400 (t_IT2 − t_T1)) / t_episode,

with ``t_episode`` the type-1 fuzzy-fuzzy episode measured in the same rounds through
``simulate_batch`` (serial, uniform disturbance).

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_it2.py            # full run (~1 min)
    PYTHONPATH=src python benchmarks/bench_it2.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import numba
import numpy as np

from flexjoint import SimConfig, paper_preset, simulate, simulate_batch
from flexjoint.fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from flexjoint.fuzzy_it2 import DEFAULT_BLUR, DEFAULT_HEIGHT, TR_KM, TR_NT, Footprint, flr_it2_scalar

TARGET_KM = 2.0  # IT2-KM fuzzy-fuzzy episode / type-1 episode
TARGET_NT = 1.3  # IT2-NT likewise


@numba.njit(nogil=True, cache=False)
def loop_t1(x, b, dom):  # pragma: no cover - compiled
    acc = 0.0
    for n in range(x.shape[0]):
        p1, d1 = flr_scalar(x[n, 0], x[n, 1], dom[0], dom[1], dom[2], dom[3], b[0], b[1], b[2], b[3])
        p2, d2 = flr_scalar(x[n, 2], x[n, 3], dom[0], dom[1], dom[2], dom[3], b[4], b[5], b[6], b[7])
        acc += p1 + d1 + p2 + d2
    return acc


@numba.njit(nogil=True, cache=False)
def loop_it2(x, b, dom, f, method):  # pragma: no cover - compiled
    acc = 0.0
    for n in range(x.shape[0]):
        p1, d1 = flr_it2_scalar(x[n, 0], x[n, 1], dom[0], dom[1], dom[2], dom[3], b[0], b[1], b[2], b[3],
                                f[0], f[1], f[2], f[3], method)
        p2, d2 = flr_it2_scalar(x[n, 2], x[n, 3], dom[0], dom[1], dom[2], dom[3], b[4], b[5], b[6], b[7],
                                f[0], f[1], f[2], f[3], method)
        acc += p1 + d1 + p2 + d2
    return acc


def episode_inputs(steps: int, seeds: int) -> np.ndarray:
    """(steps, 4) regulator inputs (e1, e2, e3, e4) recorded from fuzzy-fuzzy episodes, tiled."""
    spec = paper_preset("fuzzy-fuzzy")
    cfg = SimConfig()
    rows = []
    for seed in range(seeds):
        tr = simulate(spec, disturbance="uniform", seed=seed)
        xs = tr.states[:: cfg.steps_per_control][: cfg.n_control]
        rows.append(np.column_stack([tr.signals["e1"], tr.signals["x1d_dot"] - xs[:, 1],
                                     tr.signals["x3d"] - xs[:, 2], -xs[:, 3]]))
    base = np.vstack(rows)
    return np.ascontiguousarray(np.tile(base, (steps // base.shape[0] + 1, 1))[:steps])


def uniform_inputs(steps: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    lo = np.array([E_DOMAIN[0], DE_DOMAIN[0]] * 2)
    hi = np.array([E_DOMAIN[1], DE_DOMAIN[1]] * 2)
    return rng.uniform(lo, hi, size=(steps, 4))


class EpisodeBatch:
    """A serial fuzzy-fuzzy batch through ``simulate_batch`` (uniform disturbance)."""

    def __init__(self, batch: int, spec=None) -> None:
        self.spec = paper_preset("fuzzy-fuzzy") if spec is None else spec
        self.seeds = np.arange(batch)
        simulate_batch(self.spec, seeds=self.seeds[:2], disturbance="uniform", parallel=False)

    def __call__(self) -> None:
        simulate_batch(self.spec, seeds=self.seeds, disturbance="uniform", parallel=False)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 10^5 evaluations, fewer rounds")
    ap.add_argument("--blur", type=float, default=DEFAULT_BLUR, help="footprint blur of both inputs")
    ap.add_argument("--height", type=float, default=DEFAULT_HEIGHT, help="lower height of both inputs")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = ap.parse_args(argv)
    fp = Footprint.of(args.blur, args.height)
    evaluations = 10**5 if args.quick else 10**6
    rounds = 3 if args.quick else 7
    steps = evaluations // 2  # FLR1 and FLR2 per step

    numba.set_num_threads(1)
    spec = paper_preset("fuzzy-fuzzy")
    b = np.ascontiguousarray(spec.to_array()[4:12])  # flr1 kp_l, kp_u, kd_l, kd_u, then flr2
    dom = np.array([*E_DOMAIN, *DE_DOMAIN])
    f = np.array([fp.blur_e, fp.blur_de, fp.height_e, fp.height_de])
    t0 = time.perf_counter()
    inputs = {"episode inputs": episode_inputs(steps, 20), "uniform over the domains": uniform_inputs(steps)}
    loops = {
        "type-1": lambda x: loop_t1(x, b, dom),
        "IT2-KM": lambda x: loop_it2(x, b, dom, f, TR_KM),
        "IT2-NT": lambda x: loop_it2(x, b, dom, f, TR_NT),
    }
    for fn in loops.values():
        fn(inputs["episode inputs"][:10])  # compile
    warm = time.perf_counter() - t0

    # Every round times each loop on each input set and the type-1 episode batch, so that
    # all the best-of-rounds figures come from the same stretches of a shared machine.
    batch = 128 if args.quick else 512
    episodes = {
        "type-1": EpisodeBatch(batch),
        "IT2-KM": EpisodeBatch(batch, spec.with_footprint(Footprint(fp.blur_e, fp.blur_de, fp.height_e,
                                                                    fp.height_de, "km"))),
        "IT2-NT": EpisodeBatch(batch, spec.with_footprint(Footprint(fp.blur_e, fp.blur_de, fp.height_e,
                                                                    fp.height_de, "nt"))),
    }
    best = {(s, n): math.inf for s in inputs for n in loops}
    best_ep = dict.fromkeys(episodes, math.inf)
    for _ in range(rounds):
        for set_name, x in inputs.items():
            for name, fn in loops.items():
                t = time.thread_time()
                fn(x)
                best[set_name, name] = min(best[set_name, name], time.thread_time() - t)
        for name, run in episodes.items():  # whole episodes in the kernel, side by side
            t = time.thread_time()
            run()
            best_ep[name] = min(best_ep[name], time.thread_time() - t)
    per_call = {s: {n: best[s, n] / evaluations for n in loops} for s in inputs}
    per_episode = {n: v / batch for n, v in best_ep.items()}
    episode = per_episode["type-1"]
    measured = {n: per_episode[n] / episode for n in ("IT2-KM", "IT2-NT")}
    calls = 2 * SimConfig().n_control
    ep = per_call["episode inputs"]
    predicted = {name: (episode + calls * (ep[name] - ep["type-1"])) / episode for name in ("IT2-KM", "IT2-NT")}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    if args.json:
        print(json.dumps({
            "evaluations": evaluations, "footprint": fp.to_dict(),
            "ns_per_call": {s: {n: v * 1e9 for n, v in d.items()} for s, d in per_call.items()},
            "type1_episode_us": episode * 1e6, "regulator_calls_per_episode": calls,
            "episode_us": {n: v * 1e6 for n, v in per_episode.items()},
            "episode_ratio": measured,
            "predicted_episode_ratio": predicted, "load_average": load,
        }, indent=2))
        return 0
    print(f"flexjoint IT2 regulator benchmark{' (--quick)' if args.quick else ''}: {evaluations:.0e} "
          f"evaluations per loop, footprint β = {fp.blur_e:g}, h = {fp.height_e:g}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}, compile {warm:.1f} s")
    if load > 1.0:
        print("warning: the machine is busy; CPU times are measured side by side, but contention still "
              "inflates them")
    print()
    for set_name, d in per_call.items():
        print(f"  {set_name}")
        for name, v in d.items():
            print(f"    {name:<8} {v * 1e9:7.1f} ns/call   x{v / d['type-1']:.2f} type-1")
    print(f"\n  type-1 fuzzy-fuzzy episode (simulate_batch, serial): {episode * 1e6:.1f} µs, "
          f"{calls} regulator calls ({calls * ep['type-1'] * 1e6:.1f} µs of it in type-1 regulators)")
    print("\n  whole fuzzy-fuzzy episodes in the kernel (simulate_batch, serial, uniform disturbance):")
    for name, v in per_episode.items():
        print(f"    {name:<8} {v * 1e6:7.1f} µs/episode")
    for name, target in (("IT2-KM", TARGET_KM), ("IT2-NT", TARGET_NT)):
        ok = measured[name] <= target
        print(f"  {name} episode / type-1 episode: {measured[name]:.2f} measured "
              f"({predicted[name]:.2f} predicted from the per-call times)   target <= {target}  "
              f"{'ok' if ok else 'MISSED'}")
    print("\nrerun: PYTHONPATH=src python benchmarks/bench_it2.py" + (" --quick" if args.quick else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
