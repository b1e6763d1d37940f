"""Type-1 against interval type-2 (KM and NT) fuzzy-fuzzy, each tuned with the same tuner and budget.

Protocol (docs/type2.md, "Type-1 or interval type-2?"):

* **Tuning.** Stage 2 of the paper's protocol for each of the three regulator types: the
  cascaded PD gains fixed at the paper's published ``kp1, kd1, kp2, kd2``; free are the
  eight FLR bounds (type-1) or the eight bounds plus one blur and one lower height per
  regulator (IT2: 12 parameters, the box of ``flexjoint.tuning.space.with_footprint``, which
  contains the type-1 regulator). Tuner ``safe-bo`` (flexjoint's default), the same budget
  for every type, the paper's tuning conditions (nominal plant, uniform ±10 rad/s²
  disturbance, fresh seeds per episode), one study per tuning seed.
* **Evaluation.** Each tuned controller on the scenarios ``nominal`` (step, no disturbance),
  ``uniform`` (the paper's disturbance), ``noise`` (sensor noise and encoder quantization),
  ``mismatch`` (the controller's model off by 20 %) and ``randomized`` (plants drawn ±20 %),
  on common random numbers (the same episode seeds for every controller); a scenario
  without randomness runs one episode.
* **Statistics.** Per tuning seed the mean cost over the evaluation episodes; the table
  gives the mean and the standard deviation of that over the tuning seeds, and the best and
  worst seed.

Writes ``compare_it2.json``, ``compare_it2.csv`` and ``compare_it2.md`` into ``--output``
(default ``benchmarks/results``); the studies are kept in ``--output/compare_it2_studies``,
so a rerun resumes them. Run from the repository root::

    PYTHONPATH=src python benchmarks/compare_it2.py                 # 8 seeds × budget 150 (a few minutes)
    PYTHONPATH=src python benchmarks/compare_it2.py --seeds 3 --budget 60 --episodes 200   # ~1 min
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

TYPES = ("t1", "it2-km", "it2-nt")
SCENARIOS = ("nominal", "uniform", "noise", "mismatch", "randomized")


def space_of(kind: str):
    from flexjoint import paper_preset
    from flexjoint.tuning import flr_space
    from flexjoint.tuning.space import with_footprint

    base = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    return base if kind == "t1" else with_footprint(base, kind.split("-")[1])


def tune_one(job: tuple[str, int, int, str]) -> dict:
    """One study: regulator type, tuning seed, budget, study path -> the tuned gains and the study's figures."""
    from flexjoint.disturbances import Disturbance
    from flexjoint.tuning import run_study

    kind, seed, budget, path = job
    t0 = time.perf_counter()
    res = run_study(space_of(kind), path, tuner="safe-bo", seed=seed, budget=budget,
                    disturbance=Disturbance("uniform"))
    return {"type": kind, "seed": seed, "gains": res.best_spec.to_mapping(), "episodes": res.episodes,
            "best_cost_estimate": res.best_cost_estimate, "wall_time_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="tuning seeds per regulator type")
    ap.add_argument("--budget", type=int, default=150,
                    help="episodes per study (the same for every type; 150: the paper's stage budget)")
    ap.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per random scenario")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="study processes")
    ap.add_argument("--output", default="benchmarks/results", help="output directory")
    args = ap.parse_args(argv)

    from flexjoint import ControllerSpec
    from flexjoint.robustness import evaluation_seeds, monte_carlo
    from flexjoint.scenarios import Scenario

    out = Path(args.output)
    studies = out / "compare_it2_studies"
    studies.mkdir(parents=True, exist_ok=True)
    jobs = [(k, s, args.budget, str(studies / f"{k}.seed{s}.budget{args.budget}.sqlite"))
            for s in range(args.seeds) for k in TYPES]
    t0 = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            tuned = list(pool.map(tune_one, jobs))
    else:
        tuned = [tune_one(j) for j in jobs]
    t_tune = time.perf_counter() - t0
    print(f"tuned {len(jobs)} studies in {t_tune:.0f} s", file=sys.stderr)

    t0 = time.perf_counter()
    seeds = evaluation_seeds(0, args.episodes)
    specs = {f"{r['type']}#{r['seed']}": ControllerSpec.from_mapping("fuzzy-fuzzy", r["gains"]) for r in tuned}
    per: dict[tuple[str, str], list[dict]] = {}
    for name in SCENARIOS:
        scen = Scenario.preset(name)
        random = scen.randomize is not None or any(scen.sensor_noise) or (
            scen.disturbance is not None and scen.disturbance.is_random)
        mc = monte_carlo(specs, scen, seeds=seeds if random else seeds[:1])
        for label, res in mc.items():
            kind = label.split("#")[0]
            st = res.stats
            per.setdefault((kind, name), []).append({"mean": st.mean_cost, "failure_rate": st.failure_rate,
                                                     "divergence_rate": st.divergence_rate})
    t_eval = time.perf_counter() - t0

    rows = []
    for kind in TYPES:
        for name in SCENARIOS:
            vals = np.array([v["mean"] if v["mean"] is not None else math.inf for v in per[(kind, name)]])
            rows.append({
                "type": kind, "scenario": name, "mean_cost": float(vals.mean()),
                "std_over_seeds": float(vals.std(ddof=1)) if vals.size > 1 else 0.0,
                "best_seed": float(vals.min()), "worst_seed": float(vals.max()),
                "max_failure_rate": max(v["failure_rate"] for v in per[(kind, name)]),
                "max_divergence_rate": max(v["divergence_rate"] for v in per[(kind, name)]),
            })
    by = {(r["type"], r["scenario"]): r for r in rows}
    verdicts = []
    for name in SCENARIOS:
        t1 = by[("t1", name)]
        for kind in TYPES[1:]:
            r = by[(kind, name)]
            diff = (r["mean_cost"] - t1["mean_cost"]) / t1["mean_cost"] * 100.0
            spread = math.hypot(r["std_over_seeds"], t1["std_over_seeds"]) / math.sqrt(args.seeds)
            clear = abs(r["mean_cost"] - t1["mean_cost"]) > 2 * spread
            verdicts.append({"scenario": name, "type": kind, "change_pct": diff,
                             "outcome": ("lower" if diff < 0 else "higher") if clear else "no clear difference"})

    meta = {
        "command": "PYTHONPATH=src python benchmarks/compare_it2.py " + " ".join(argv or sys.argv[1:]),
        "seeds": args.seeds, "budget": args.budget, "episodes": args.episodes, "tuner": "safe-bo",
        "tuning": "stage 2 (FLR bounds, + footprint for IT2), paper pd-pd gains fixed, uniform disturbance",
        "tuning_wall_time_s": t_tune, "evaluation_wall_time_s": t_eval, "workers": args.workers,
        "machine": f"{platform.machine()} {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}",
    }
    (out / "compare_it2.json").write_text(json.dumps({"meta": meta, "rows": rows, "verdicts": verdicts,
                                                      "tuned": tuned}, indent=2) + "\n")
    with open(out / "compare_it2.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"Mean cost J (rad) over {args.episodes} evaluation episodes per random scenario, then mean ± standard "
             f"deviation over {args.seeds} tuning seeds (safe-bo, {args.budget} episodes per study); best / worst "
             "seed in brackets.", "",
             "| scenario | " + " | ".join(TYPES) + " |", "|---|" + "---|" * len(TYPES)]
    for name in SCENARIOS:
        cells = [f"{by[(k, name)]['mean_cost']:.4g} ± {by[(k, name)]['std_over_seeds']:.2g} "
                 f"[{by[(k, name)]['best_seed']:.4g}, {by[(k, name)]['worst_seed']:.4g}]" for k in TYPES]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| scenario | IT2 | change vs type-1 | outcome (difference > 2 standard errors over seeds) |",
              "|---|---|---|---|"]
    lines += [f"| {v['scenario']} | {v['type']} | {v['change_pct']:+.1f} % | {v['outcome']} |" for v in verdicts]
    lines += ["", f"Tuning {t_tune:.0f} s, evaluation {t_eval:.0f} s, {meta['machine']}; `{meta['command']}`."]
    (out / "compare_it2.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
