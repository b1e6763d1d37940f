"""Tuning benchmarks: study wall time per tuner, paper-tuner convergence, DE reference.

Run::

    PYTHONPATH=src python benchmarks/bench_tuning.py [--quick] [--output results.json]

1. One 150-episode ``pd-pd`` study per tuner (no disturbance, seed 0): wall time split
   into simulation and tuner overhead, and the best cost.
2. The paper tuner (GP-UCB) over 10 seeds: best cost after 25 / 50 / 150 episodes
   (median and range), next to random search.
3. The ``de`` global reference: differential evolution with a large budget, the best
   cost the docs/method.md §5 box holds for ``pd-pd``, and its gains.
4. The whole paper protocol (5 studies × 150 episodes, ``default_workers()`` processes)
   with the paper tuner, then the paper and default tuners' protocols in one pool (what
   ``flexjoint reproduce`` runs).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import numpy as np

from flexjoint.tuning import DEFAULT_TUNER, default_space, run_study, tune_protocols
from flexjoint.tuning.pipelines import default_workers


def _study(args: tuple[str, str, int, int, str]) -> dict[str, Any]:
    tuner, controller, seed, budget, disturbance = args
    t = time.perf_counter()
    r = run_study(default_space(controller), tuner=tuner, seed=seed, budget=budget,
                  disturbance=disturbance)
    wall = time.perf_counter() - t
    bsf = r.best_so_far
    return {
        "tuner": tuner, "controller": controller, "seed": seed, "budget": budget,
        "disturbance": disturbance, "elapsed_s": wall, "wall_time_s": r.wall_time_s,
        "sim_time_s": r.sim_time_s, "tuner_time_s": r.tuner_time_s,
        "best_cost": r.best_cost, "best_params": r.best_params,
        "best_so_far": [float(v) for v in bsf], "diverged": int(r.diverged.sum()),
        "unstable": r.unstable_episodes,
    }


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds, shorter DE reference, no protocol")
    ap.add_argument("--output", default=None,
                    help="write the figures as JSON here (merged into the file if it exists)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-protocol", action="store_true")
    ap.add_argument("--parts", default="1234", help="which parts to run, e.g. 34")
    ap.add_argument("--disturbances", default="none,uniform",
                    help="disturbances of part 2, comma-separated")
    ns = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    seeds = list(range(3 if ns.quick else 10))
    de_budget = 6000 if ns.quick else 30000
    out: dict[str, Any] = {}
    ctx = get_context("spawn")

    # 0. warm the numba cache
    run_study(default_space("pd-pd"), tuner="random", budget=2)

    # 1. per-tuner study time (serial, one process: clean timings)
    per_tuner = []
    for tuner in [] if "1" not in ns.parts else ("paper", "random", "tpe", "cmaes", "de"):
        r = _study((tuner, "pd-pd", 0, 150, "none"))
        per_tuner.append(r)
        print(f"[1] {tuner:7s} 150 ep: wall {r['wall_time_s']:.2f} s  sim {r['sim_time_s']:.3f} s  "
              f"tuner {r['tuner_time_s']:.2f} s  best J {r['best_cost']:.4f}", flush=True)
    out["per_tuner"] = [{k: v for k, v in r.items() if k != "best_so_far"} for r in per_tuner]

    # 2. convergence over seeds (paper, random, each 150)
    conv: dict[str, Any] = {}
    with ProcessPoolExecutor(ns.workers, mp_context=ctx) as ex:
        for tuner in ("paper", "random") if "2" in ns.parts else ():
            for dist in ns.disturbances.split(","):
                jobs = [(tuner, "pd-pd", s, 150, dist) for s in seeds]
                res = list(ex.map(_study, jobs))
                key = f"{tuner}/{dist}"
                conv[key] = {
                    f"after_{n}": _stats([r["best_so_far"][n - 1] for r in res]) for n in (25, 50, 150)
                }
                conv[key]["tuner_time_s"] = _stats([r["tuner_time_s"] for r in res])
                conv[key]["sim_time_s"] = _stats([r["sim_time_s"] for r in res])
                conv[key]["best_params"] = [r["best_params"] for r in res]
                print(f"[2] {key}: " + ", ".join(
                    f"{n}: {conv[key][f'after_{n}']['median']:.4f} "
                    f"[{conv[key][f'after_{n}']['min']:.4f}, {conv[key][f'after_{n}']['max']:.4f}]"
                    for n in (25, 50, 150)), flush=True)
    out["convergence"] = conv

    # 3. DE global reference, no disturbance, a few seeds
    ref = []
    with ProcessPoolExecutor(ns.workers, mp_context=ctx) as ex:
        for ctrl in ("pd-pd", "single-pd") if "3" in ns.parts else ():
            res = list(ex.map(_study, [("de", ctrl, s, de_budget, "none") for s in (0, 1, 2)]))
            for r in res:
                print(f"[3] de {ctrl} seed {r['seed']} {de_budget} ep: best J {r['best_cost']:.6f} "
                      f"{r['best_params']}  ({r['elapsed_s']:.1f} s)", flush=True)
            ref += [{k: v for k, v in r.items() if k != "best_so_far"} for r in res]
    out["de_reference"] = ref

    # 4. the whole protocol: the paper's tuner alone, then paper + default tuner in one pool
    #    (what `flexjoint reproduce` runs), both without disturbance, seed 0
    if "4" in ns.parts and not (ns.quick or ns.skip_protocol):
        runs = {"paper": tune_protocols(["paper"], budget=150)}
        runs["paper+" + DEFAULT_TUNER] = tune_protocols(["paper", DEFAULT_TUNER], budget=150)
        for label, protocols in runs.items():
            wall = max(p.wall_time_s for p in protocols.values())
            entry = {"wall_time_s": wall, "workers": default_workers(), "tuners": {}}
            for tuner, p in protocols.items():
                entry["tuners"][tuner] = {
                    "wall_time_s": p.wall_time_s, "sim_time_s": p.sim_time_s,
                    "tuner_time_s": p.tuner_time_s,
                    "best_cost": {k: v.best_cost for k, v in p.studies.items()},
                    "tuner_time_by_study": {k: v.tuner_time_s for k, v in p.studies.items()},
                }
                print(f"[4] protocol {label}: {tuner} done after {p.wall_time_s:.1f} s, sim "
                      f"{p.sim_time_s:.2f} s, tuner {p.tuner_time_s:.1f} s (summed); "
                      + ", ".join(f"{k} {v.tuner_time_s:.0f} s" for k, v in p.studies.items()), flush=True)
            out[f"protocol {label}"] = entry
    if ns.output:
        merged: dict[str, Any] = {}
        if os.path.exists(ns.output):  # keep the parts not rerun this time
            with open(ns.output, encoding="utf-8") as fh:
                merged = json.load(fh)
            merged.pop("protocol_parallel=True", None)  # the old layout of part 4
        merged.update({k: v for k, v in out.items() if v or k not in merged})
        with open(ns.output, "w", encoding="utf-8") as fh:
            json.dump(merged, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
