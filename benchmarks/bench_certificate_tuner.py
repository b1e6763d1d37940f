"""What requiring the stability certificate costs the safe tuner (docs/certificate.md §8).

The FLR stage of the paper's protocol (``fuzzy-fuzzy``, the 8 bounds in the paper's box,
the published cascaded-PD gains fixed) is tuned with ``safe-bo`` three ways: as it is (the
frozen-gain check only), and with ``certificate=euler`` (the whole bound box certified for
the simulator's map) and ``certificate=["euler", "zoh"]``. Each runs for several seeds
without disturbance (``J`` deterministic) and under the paper's uniform disturbance. For
every run it records the best cost, a certificate of the best bounds, and the time. The
same studies from the command line::

    flexjoint tune --controller fuzzy-fuzzy --fix-gains paper --tuner safe-bo --seed S --budget 150 \\
        [--disturbance uniform] [--tuner-option certificate=euler] --study PATH --json

Run from the repository root (the committed results used the defaults)::

    PYTHONPATH=src python benchmarks/bench_certificate_tuner.py            # 3 seeds, 150 episodes
    PYTHONPATH=src python benchmarks/bench_certificate_tuner.py --quick    # 1 seed, 30 episodes

and writes ``benchmarks/results/certificate_tuner.json`` (``--output``).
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

from flexjoint import paper_preset
from flexjoint.analysis import certify
from flexjoint.controllers import ControllerSpec
from flexjoint.tuning import flr_space, run_study

ROOT = Path(__file__).resolve().parent
VARIANTS: dict[str, Any] = {"frozen-gain check": None, "certificate euler": "euler",
                            "certificate euler+zoh": ["euler", "zoh"]}


def one(seed: int, budget: int, disturbance: str, option: Any) -> dict[str, Any]:
    pd = paper_preset("pd-pd")
    space = flr_space("fuzzy-fuzzy", {g: getattr(pd, g) for g in ("kp1", "kd1", "kp2", "kd2")})
    opts = {} if option is None else {"certificate": option}
    t0 = time.perf_counter()
    res = run_study(space, None, tuner="safe-bo", seed=seed, budget=budget, disturbance=disturbance,
                    tuner_options=opts)
    wall = time.perf_counter() - t0
    best = int(np.argmin(res.cost))
    spec = ControllerSpec.from_flat("fuzzy-fuzzy", {**space.fixed, **res.params[best]})
    cert = certify(spec, discretization=("euler", "zoh"), parameter_dependent=False, region=False, grid=False)
    return {
        "seed": seed, "best_cost": float(res.cost[best]), "best_params": res.params[best],
        "best_certified_euler": cert["euler"].certified, "best_certified_zoh": cert["zoh"].certified,
        "diverged": int(res.diverged.sum()), "wall_time_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--budget", type=int, default=150)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--output", type=Path, default=ROOT / "results" / "certificate_tuner.json")
    args = ap.parse_args()
    seeds, budget = (1, 30) if args.quick else (args.seeds, args.budget)
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for dist in ("none", "uniform"):
        runs[dist] = {}
        for label, option in VARIANTS.items():
            runs[dist][label] = [one(s, budget, dist, option) for s in range(seeds)]
            costs = [r["best_cost"] for r in runs[dist][label]]
            print(f"{dist:8s} {label:24s} best J per seed {', '.join(f'{c:.4f}' for c in costs)}  "
                  f"mean {np.mean(costs):.4f}  certified (euler) "
                  f"{sum(r['best_certified_euler'] for r in runs[dist][label])}/{seeds}  "
                  f"time {np.mean([r['wall_time_s'] for r in runs[dist][label]]):.1f} s")
    summary = {
        dist: {label: {"mean_best_cost": float(np.mean([r["best_cost"] for r in rs])),
                       "best_costs": [r["best_cost"] for r in rs],
                       "mean_wall_time_s": float(np.mean([r["wall_time_s"] for r in rs]))}
               for label, rs in v.items()}
        for dist, v in runs.items()
    }
    out = {
        "command": "PYTHONPATH=src python benchmarks/bench_certificate_tuner.py" + (" --quick" if args.quick else ""),
        "settings": {"seeds": seeds, "budget": budget, "controller": "fuzzy-fuzzy", "fixed_gains": "paper"},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "note": "shared machine: timings are indicative only"},
        "summary": summary,
        "runs": runs,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
