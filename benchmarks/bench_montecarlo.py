"""Speed of the Monte Carlo over randomized plants (``flexjoint.robustness.monte_carlo``).

Target: 10 000 randomized episodes per controller in at most 1 s on the 2 cores.

What is timed, for every controller of ``flexjoint benchmark``'s registry — the paper's five
with their published gains, the classical baselines (lqr, feedback-linearization, composite)
with their default parameters, the shipped learned policy — (10 s episodes = 2000 Euler
steps, step reference; ``single-pd``'s published gains diverge, so its episodes stop early and
its time says little):

1. ``randomized`` — ``monte_carlo({name: spec}, "randomized", episodes=N)``: N episodes, each
   on its own plant drawn ±20 % on ``m, l, I_l, I_m, k, mu`` from its seed (the draws, the
   batch route :func:`flexjoint.robustness.run_batch` and the statistics included), on
   Numba's threads;
2. ``ideal`` — the same N episodes on the nominal plant (``scenario="nominal"``), side by
   side, so the cost of the randomization shows as a ratio;
3. ``tier medium`` — the same N episodes on the ``medium`` tier (spread, noise, encoder,
   torque limit, uniform disturbance).

Each is the best of ``--repeat`` runs (wall time), with the process CPU time of that run: on a
shared machine the wall time grows with the load, while CPU time / cores estimates the wall
time on an idle machine with that many cores.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_montecarlo.py            # N = 10 000 (~1 min)
    PYTHONPATH=src python benchmarks/bench_montecarlo.py --quick    # N = 1000
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numba

from flexjoint.benchmark import benchmark_entries
from flexjoint.robustness import monte_carlo

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.0


def _specs() -> dict[str, object]:
    """Every benchmark row's untuned controller: the published gains, else the defaults."""
    out: dict[str, object] = {}
    for entry in benchmark_entries():
        if entry.available() is not None or entry.name != entry.controller:
            continue  # a row that cannot run here (missing extra), or a variant of another row
        make = entry.published or entry.default
        if make is not None:
            out[entry.name] = make()
    return out


def _time(name: str, spec: object, scenario: str, n: int, repeat: int) -> dict[str, float]:
    monte_carlo({name: spec}, scenario, episodes=16, seed=1)  # compile / load this family's kernel first
    best: dict[str, float] = {}
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        res = monte_carlo({name: spec}, scenario, episodes=n, seed=1)[name]
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if not best or wall < best["wall_s"]:
            best = {"wall_s": wall, "cpu_s": cpu, "failure_rate": res.stats.failure_rate}
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1000 episodes per controller")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per controller (default 10000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement; the best is kept")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "montecarlo.json")
    args = ap.parse_args()
    n = args.episodes or (1000 if args.quick else 10_000)
    cores = numba.get_num_threads()
    rows = []
    print(f"{n} episodes per controller, {cores} threads, load average {os.getloadavg()[0]:.1f} "
          f"(the machine is shared: wall time grows with the load; CPU time / {cores} is the idle estimate)")
    print(f"{'controller':<12} {'scenario':<11} {'wall s':>8} {'CPU s':>8} {'CPU/cores s':>12} {'failures':>9}")
    for name, spec in _specs().items():
        for scenario in ("randomized", "nominal", "medium"):
            m = _time(name, spec, scenario, n, args.repeat)
            idle = m["cpu_s"] / cores
            rows.append({"controller": name, "scenario": scenario, "episodes": n, **m, "idle_estimate_s": idle})
            print(f"{name:<12} {scenario:<11} {m['wall_s']:8.3f} {m['cpu_s']:8.3f} {idle:12.3f} "
                  f"{100 * m['failure_rate']:8.1f}%")
    rand = [r for r in rows if r["scenario"] == "randomized" and r["controller"] != "single-pd"]
    worst_idle = max(r["idle_estimate_s"] for r in rand)
    worst_wall = max(r["wall_s"] for r in rand)
    ratio = max(r["wall_s"] / next(q["wall_s"] for q in rows if q["controller"] == r["controller"]
                                   and q["scenario"] == "nominal") for r in rand)
    print(f"randomized, slowest controller: wall {worst_wall:.3f} s, idle estimate {worst_idle:.3f} s "
          f"(target {TARGET_S} s for 10 000 episodes: {'met' if worst_idle * 10_000 / n <= TARGET_S else 'missed'} "
          f"on the idle estimate); randomized / ideal wall time at most {ratio:.2f}x")
    if not args.quick and args.episodes is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({
            "machine": {"platform": platform.platform(), "threads": cores, "load_average": os.getloadavg()},
            "episodes": n, "rows": rows, "target_s": TARGET_S,
        }, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
