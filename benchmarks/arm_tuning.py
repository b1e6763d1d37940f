"""The default tuner on the two-link arm's 8-D pd-pd box against a large-budget DE reference.

Runs :func:`flexjoint.arm.tuning.run_arm_study` on ``arm_default_space("pd-pd", 2)`` (the
two-link preset, the documented step to (1.0, 0.5) rad, no disturbance, Euler):

* ``safe-bo`` (default options; its ``horizon`` is the 8-D space's
  ``safe_bo_horizon``, 500) for seeds 0 … 4, 500 episodes each, reporting the best cost
  after 150, 300 and 500 episodes (a study's history is a prefix of a longer one's: the
  horizon does not follow the budget) and the unstable episodes;
* ``de`` with 60 000 episodes (seed 0), the reference of what the box holds.

Results go to ``benchmarks/results/arm_tuning.json``; ``docs/arm.md`` ("Tuning") quotes them.

    PYTHONPATH=src python benchmarks/arm_tuning.py            # about 5 min on a shared 2-core machine
    PYTHONPATH=src python benchmarks/arm_tuning.py --quick    # seeds 0, 1; 160 and 2400 episodes
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from flexjoint.arm.tuning import arm_default_space, run_arm_study

RESULTS = Path(__file__).resolve().parent / "results" / "arm_tuning.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two seeds, small budgets (does not write the results)")
    args = ap.parse_args(argv)
    seeds, budget, checkpoints, de_budget = ((0, 1), 160, (80, 160), 2400) if args.quick else \
        ((0, 1, 2, 3, 4), 500, (150, 300, 500), 60_000)
    space = arm_default_space("pd-pd", 2)
    t0 = time.perf_counter()
    de = run_arm_study(space, tuner="de", budget=de_budget, seed=0, batch=512)
    ref = de.best_cost
    print(f"DE reference ({de_budget} episodes, seed 0): J = {ref:.6g} rad "
          f"({de.unstable_episodes} unstable episodes) [{time.perf_counter() - t0:.0f} s]")
    rows = []
    for s in seeds:
        t1 = time.perf_counter()
        r = run_arm_study(space, tuner="safe-bo", budget=budget, seed=s)
        best = {c: float(r.best_so_far[c - 1]) for c in checkpoints}
        unstable = {c: int((r.diverged[:c] | ~r.stable[:c]).sum()) for c in checkpoints}
        rows.append({"seed": s, "best_cost": best, "unstable_episodes": unstable,
                     "gap_pct": {c: 100.0 * (v / ref - 1.0) for c, v in best.items()}})
        cells = "  ".join(f"{c}: {best[c]:.4f} ({100.0 * (best[c] / ref - 1.0):+.1f} %, {unstable[c]} unstable)"
                          for c in checkpoints)
        print(f"safe-bo seed {s}: {cells} [{time.perf_counter() - t1:.0f} s]", flush=True)
    if not args.quick:
        RESULTS.write_text(json.dumps({
            "space": space.to_dict(), "de": {"budget": de_budget, "seed": 0, "best_cost": ref,
                                             "best_params": de.best_params,
                                             "unstable_episodes": de.unstable_episodes},
            "safe_bo_horizon": space.safe_bo_horizon, "safe_bo": rows, "elapsed_s": time.perf_counter() - t0,
        }, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
