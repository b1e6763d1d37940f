"""Speed of the paper tuner (GP-UCB on bayes_opt): before and after, side by side in one run.

Run::

    PYTHONPATH=src python benchmarks/bench_paper_tuner.py [--budget 150] [--output FILE.json]

The paper tuner's stage 1 (4-D pd-pd box) and stage 2 (8-D FLR bounds on the published
stage-1 gains) are the critical path of ``flexjoint reproduce``. Each study runs with
three versions of the same optimizer, interleaved (A B C A B C …) so that a busy
machine slows all of them alike:

* ``stock`` — bayes_opt as shipped: scikit-learn's ``GaussianProcessRegressor`` and
  bayes_opt's ``UpperConfidenceBound``;
* ``lean-gp`` — flexjoint's previous version: ``LeanGPR`` (``predict`` without
  scikit-learn's input validation), stock acquisition;
* ``lean-gp+acq`` — today's ``--tuner paper``: ``LeanGPR`` and ``LeanUCB`` (the one-point
  acquisition evaluations of the L-BFGS-B search without bayes_opt's and scikit-learn's
  per-call layers).

For every run the script checks that the suggestions and costs are identical to the
stock run (bit for bit) and splits the tuner's time into the GP fit, the 10 000 random
candidates and the L-BFGS-B search (wall clock of each part of bayes_opt's ``suggest``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from bayes_opt import acquisition
from sklearn.gaussian_process import GaussianProcessRegressor

from flexjoint import paper_preset
from flexjoint.tuning import default_space, flr_space, run_study
from flexjoint.tuning.tuners import PaperTuner, register_tuner

PARTS = {"fit": "_fit_gp", "random": "_random_sample_minimize", "lbfgsb": "_smart_minimize"}
_SPLIT: dict[str, float] = dict.fromkeys(PARTS, 0.0)


def _timed(name: str, part: str) -> None:
    original = getattr(acquisition.AcquisitionFunction, name)

    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            _SPLIT[part] += time.perf_counter() - t

    setattr(acquisition.AcquisitionFunction, name, wrapper)


for _part, _name in PARTS.items():
    _timed(_name, _part)


class _StockTuner(PaperTuner):
    """bayes_opt as shipped."""

    name = "bench-stock"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        gp = self._opt._gp
        self._opt._gp = GaussianProcessRegressor(**gp.get_params(deep=False))
        self._opt._acquisition_function = acquisition.UpperConfidenceBound(kappa=self.options["kappa"])


class _LeanGPTuner(PaperTuner):
    """flexjoint's previous paper tuner: lean GP, stock acquisition."""

    name = "bench-lean-gp"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._opt._acquisition_function = acquisition.UpperConfidenceBound(kappa=self.options["kappa"])


VERSIONS = {"stock": "bench-stock", "lean-gp": "bench-lean-gp", "lean-gp+acq": "paper"}
register_tuner(_StockTuner)
register_tuner(_LeanGPTuner)


def _study(tuner: str, stage: str, budget: int) -> dict[str, Any]:
    space = default_space("pd-pd") if stage == "stage1" else flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    for k in _SPLIT:
        _SPLIT[k] = 0.0
    t = time.perf_counter()
    res = run_study(space, tuner=tuner, seed=0, budget=budget, disturbance="uniform")
    wall = time.perf_counter() - t
    return {
        "wall_s": wall, "tuner_s": res.tuner_time_s, "sim_s": res.sim_time_s,
        **{f"{k}_s": v for k, v in _SPLIT.items()},
        "history": [sorted((k, float(v)) for k, v in p.items()) for p in res.params] + [[float(c) for c in res.cost]],
        "best_cost": res.best_cost,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=150, help="episodes per study (default 150)")
    ap.add_argument("--rounds", type=int, default=1, help="interleaved rounds (default 1)")
    ap.add_argument("--stages", default="stage1,stage2")
    ap.add_argument("--output", type=Path, default=None, help="write the measurements as JSON here")
    ns = ap.parse_args()
    run_study(default_space("pd-pd"), tuner="random", budget=2)  # compile the kernel once
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average {load:.2f} "
          f"at start; budget {ns.budget}, seed 0, uniform disturbance")
    out: dict[str, Any] = {"budget": ns.budget, "load_average_start": load, "stages": {}}
    for stage in ns.stages.split(","):
        runs: dict[str, list[dict[str, Any]]] = {v: [] for v in VERSIONS}
        for _ in range(ns.rounds):
            for version, tuner in VERSIONS.items():
                runs[version].append(_study(tuner, stage, ns.budget))
        ref = runs["stock"][0]["history"]
        identical = all(r["history"] == ref for rs in runs.values() for r in rs)
        rows = {}
        for version, rs in runs.items():
            best = min(rs, key=lambda r: r["wall_s"])
            rows[version] = {k: v for k, v in best.items() if k != "history"}
        base = rows["stock"]["tuner_s"]
        prev = rows["lean-gp"]["tuner_s"]
        print(f"\n{stage} ({'4-D pd-pd box' if stage == 'stage1' else '8-D FLR bounds'}), "
              f"{ns.budget} episodes — suggestions and costs identical to stock bayes_opt: {identical}")
        print(f"{'version':<14}{'wall s':>9}{'tuner s':>9}{'GP fit s':>10}{'random s':>10}{'L-BFGS-B s':>12}"
              f"{'vs stock':>10}{'vs lean-gp':>12}")
        for version, r in rows.items():
            print(f"{version:<14}{r['wall_s']:>9.2f}{r['tuner_s']:>9.2f}{r['fit_s']:>10.2f}{r['random_s']:>10.2f}"
                  f"{r['lbfgsb_s']:>12.2f}{base / r['tuner_s']:>9.2f}×{prev / r['tuner_s']:>11.2f}×")
        out["stages"][stage] = {"identical": identical, "versions": rows}
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    out["load_average_end"] = load_end
    print(f"\nload average at the end {load_end:.2f}")
    if ns.output is not None:
        ns.output.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
