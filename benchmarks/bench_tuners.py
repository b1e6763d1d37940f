"""Tuner comparison: flexjoint's ``safe-bo`` against the paper's GP-UCB and others.

Problems (150 episodes per study, repeats included, study seeds 0 … N-1):

* ``pd-pd``  — stage 1, the 4 cascaded-PD gains in the paper's box;
* ``flr``    — stage 2, the 8 FLR bounds of ``fuzzy-fuzzy`` with the *published* stage-1
  gains fixed (so the regulators have something to improve);

each without disturbance (``none``), with the paper's uniform ±10 rad/s² disturbance and
fresh seeds per episode (``uniform``, the paper's setting and the default), and with the
same disturbance under common random numbers (``uniform-crn``: ``noise="common"``, every
episode sees the same realization).

Every study is scored by its **recommendation** (``StudyResult.best_params``: the best
estimated mean; for tuners without a noise model, the best episode): its cost without
disturbance, or, with disturbance, its mean cost over 20 fresh evaluation seeds (not used
by any study). The yardstick is the box optimum of that same score found by SciPy's
differential evolution with a large budget (vectorized over the batch kernel, several
restarts). Also reported: best single episode after 25 / 50 / 150 episodes (median and
range over seeds; with disturbance a selection-biased noisy number), episodes run with
gains the analysis finds unstable on either sampled-data map (or that diverged), and tuner
overhead per study: wall time (``StudyResult.tuner_time_s``) and CPU time (the study's
process CPU time minus its simulation time), which a loaded machine inflates far less.

Run::

    PYTHONPATH=src python benchmarks/bench_tuners.py                  # everything (long: the paper tuner)
    PYTHONPATH=src python benchmarks/bench_tuners.py --seeds 3 --tuners safe-bo,paper --problems pd-pd
    PYTHONPATH=src python benchmarks/bench_tuners.py --quick           # smoke run
    PYTHONPATH=src python benchmarks/bench_tuners.py --scheduler local:2   # studies as Dask tasks
    PYTHONPATH=src python benchmarks/bench_tuners.py --scheduler tcp://HOST:8786 --studies /shared/studies

Writes ``benchmarks/results/tuners.json`` and ``benchmarks/results/tuners_curves.png``.

With ``--scheduler`` (``flexjoint.execution``: ``in-process``, ``local:N`` or a Dask
scheduler address) every study and every DE reference is one task. Each study is written
to its own SQLite file under ``--studies DIR`` (default ``OUTPUT/studies``; on several
machines give a directory every worker can reach), so no two tasks write one file, and a
task rerun after its worker died resumes its study from that file (same result, see
docs/tuning.md). Only this process writes ``tuners.json``, as the results arrive.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution

from flexjoint import paper_preset, simulate_batch
from flexjoint.tuning import Study, default_space, flr_space

OUT = Path(__file__).resolve().parent / "results"
EVAL_SEEDS = np.arange(10_000, 10_020)
#: Disturbance settings: (disturbance kind, study noise mode).
SETTINGS = {"none": ("none", "fresh"), "uniform": ("uniform", "fresh"), "uniform-crn": ("uniform", "common")}


def space_for(problem: str):
    if problem == "pd-pd":
        return default_space("pd-pd")
    return flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))


def mean_cost(space, params_rows: np.ndarray, dist: str) -> np.ndarray:
    """Cost of each row (free parameters) — mean over EVAL_SEEDS with disturbance."""
    names = space.names
    gains = space.gains_array([dict(zip(names, r, strict=True)) for r in params_rows])
    if dist == "none":
        c = simulate_batch(space.controller, gains).cost
        return np.where(np.isfinite(c), c, 1e4)
    g = np.repeat(gains, EVAL_SEEDS.size, axis=0)
    seeds = np.tile(EVAL_SEEDS, gains.shape[0])
    c = simulate_batch(space.controller, g, seeds=seeds, disturbance="uniform").cost
    c = np.where(np.isfinite(c), c, 1e4).reshape(gains.shape[0], EVAL_SEEDS.size)
    return c.mean(axis=1)


def de_reference(space, dist: str, restarts: int, maxiter: int) -> dict:
    best = None
    t0 = time.perf_counter()
    for r in range(restarts):
        res = differential_evolution(
            lambda x: mean_cost(space, np.atleast_2d(x.T), dist), list(zip(space.lower, space.upper, strict=True)),
            vectorized=True, popsize=30 if dist == "none" else 12, maxiter=maxiter, tol=1e-12,
            seed=r, polish=False, updating="deferred",
        )
        if best is None or res.fun < best["cost"]:
            best = {"cost": float(res.fun), "params": dict(zip(space.names, map(float, res.x), strict=True))}
    best["wall_s"] = time.perf_counter() - t0
    return best


def tuner_spec(label: str) -> tuple[str, dict]:
    """``NAME`` or ``NAME:key=value+key=value`` (a registered tuner with options)."""
    name, _, opts = label.partition(":")
    options = {}
    for item in filter(None, opts.split("+")):
        key, _, raw = item.partition("=")
        options[key] = json.loads(raw)
    return name, options


def run_study(space, tuner: str, seed: int, setting: str, budget: int, path: str | None = None) -> dict:
    """One study; its recommendation scored on the evaluation seeds (``final``)."""
    dist, noise = SETTINGS[setting]
    name, options = tuner_spec(tuner)
    cpu0 = time.process_time()
    with Study(path, space, tuner=name, seed=seed, budget=budget, disturbance=dist, noise=noise,
               tuner_options=options) as st:
        res = st.run(progress=False)
    cpu = time.process_time() - cpu0
    bsf = np.asarray(res.best_so_far, dtype=float)
    rows = [res.best_params, res.best_episode_params]
    scores = [float(mean_cost(space, np.array([[p[n] for n in space.names]]), dist)[0]) if p else 1e4
              for p in rows]
    return {
        "seed": seed, "best_so_far": bsf.tolist(), "final": scores[0], "best_episode_final": scores[1],
        "estimate": res.best_cost_estimate if np.isfinite(res.best_cost_estimate) else None,
        "stderr": res.best_cost_stderr, "source": res.recommendation.source if res.recommendation else None,
        "unstable": int(res.unstable_episodes), "tuner_s": float(res.tuner_time_s),
        "tuner_cpu_s": max(cpu - float(res.sim_time_s), 0.0),
        "sim_s": float(res.sim_time_s), "best_params": res.best_params,
    }


def study_task(problem: str, tuner: str, seed: int, setting: str, budget: int, path: str) -> dict:
    """One study as a task (runs where the scheduler puts it; writes only ``path``)."""
    return run_study(space_for(problem), tuner, seed, setting, budget, path)


def de_task(problem: str, dist: str, restarts: int, maxiter: int) -> dict:
    """One DE reference as a task."""
    return de_reference(space_for(problem), dist, restarts, maxiter)


def run_on_scheduler(args, data: dict, path: Path) -> None:
    """Every missing DE reference and study as one task of ``args.scheduler``; results into ``data``."""
    from functools import partial

    import cloudpickle

    from flexjoint.execution import Executor

    # Workers need not import this script: its functions travel by value.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    studies = Path(args.studies) if args.studies else Path(args.output) / "studies"
    studies.mkdir(parents=True, exist_ok=True)
    calls, what = [], []
    for problem in args.problems.split(","):
        for setting in args.disturbances.split(","):
            if setting not in SETTINGS:
                raise SystemExit(f"unknown setting {setting!r}; choose among {', '.join(SETTINGS)}")
            dist = SETTINGS[setting][0]
            key = f"{problem}/{setting}"
            entry = data.setdefault(key, {"runs": {}})
            if "de" not in entry:
                restarts, maxiter = (1, 40) if args.quick else ((3, 400) if dist == "none" else (2, 150))
                calls.append(partial(de_task, problem, dist, restarts, maxiter))
                what.append((key, "de", None))
            for tuner in args.tuners.split(","):
                n = args.paper_seeds if (tuner == "paper" and args.paper_seeds) else args.seeds
                have = {r["seed"] for r in entry["runs"].setdefault(tuner, [])}
                wanted = range(n) if args.only_seeds is None else sorted(
                    {int(x) for x in args.only_seeds.split(",")} & set(range(n)))
                for seed in wanted:
                    if seed not in have:
                        db = studies / f"{problem}_{setting}_{tuner.replace(':', '_')}_seed{seed}.db"
                        calls.append(partial(study_task, problem, tuner, seed, setting, args.budget, str(db)))
                        what.append((key, tuner, seed))
    with Executor(args.scheduler) as ex:
        print(f"{len(calls)} tasks on {ex} ({ex.slots} slots); studies in {studies}", flush=True)
        for i, result in ex.iter_tasks(calls):
            key, tuner, seed = what[i]
            entry = data[key]
            if tuner == "de":
                entry["de"] = result
                print(f"{key}: DE reference {result['cost']:.5g} ({result['wall_s']:.0f} s)", flush=True)
            else:
                runs = entry["runs"][tuner]
                runs.append(result)
                runs.sort(key=lambda r: r["seed"])
                print(f"{key} {tuner:8s} seed {seed}: final {result['final']:.5g}, unstable "
                      f"{result['unstable']}, tuner {result['tuner_s']:.2f} s", flush=True)
            path.write_text(json.dumps(data, indent=1))
    for entry in data.values():
        if "de" in entry:
            entry["summary"] = {t: summarize(r, entry["de"]["cost"]) for t, r in entry["runs"].items() if r}
    path.write_text(json.dumps(data, indent=1))


def summarize(runs: list[dict], ref: float, checkpoints=(25, 50, 150)) -> dict:
    out: dict = {"n_seeds": len(runs)}
    for k in checkpoints:
        vals = [r["best_so_far"][min(k, len(r["best_so_far"])) - 1] for r in runs]
        out[f"best@{k}"] = [float(np.median(vals)), float(np.min(vals)), float(np.max(vals))]
    finals = np.array([r["final"] for r in runs])
    out["final_median"] = float(np.median(finals))
    out["final_worst"] = float(np.max(finals))
    out["gap_median_pct"] = float((np.median(finals) / ref - 1) * 100)
    out["gap_worst_pct"] = float((np.max(finals) / ref - 1) * 100)
    out["unstable_total"] = int(sum(r["unstable"] for r in runs))
    if all("best_episode_final" in r for r in runs):
        ep = np.array([r["best_episode_final"] for r in runs])
        out["best_episode_gap_median_pct"] = float((np.median(ep) / ref - 1) * 100)
    est = [(r["estimate"], r["final"]) for r in runs if r.get("estimate") is not None]
    if est:
        out["estimate_minus_score_median_pct"] = float(np.median([(e / f - 1) * 100 for e, f in est]))
    out["tuner_s_median"] = float(np.median([r["tuner_s"] for r in runs]))
    out["tuner_s_max"] = float(np.max([r["tuner_s"] for r in runs]))
    if all("tuner_cpu_s" in r for r in runs):
        out["tuner_cpu_s_median"] = float(np.median([r["tuner_cpu_s"] for r in runs]))
        out["tuner_cpu_s_max"] = float(np.max([r["tuner_cpu_s"] for r in runs]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--paper-seeds", type=int, default=None, help="seeds for the (slow) paper tuner")
    ap.add_argument("--tuners", default="safe-bo,paper,tpe,cmaes,random",
                    help="comma-separated tuners, each NAME or NAME:key=value+key=value (options)")
    ap.add_argument("--problems", default="pd-pd,flr")
    ap.add_argument("--disturbances", default="none,uniform",
                    help=f"comma-separated settings among {', '.join(SETTINGS)}")
    ap.add_argument("--budget", type=int, default=150)
    ap.add_argument("--only-seeds", default=None, metavar="LIST",
                    help="run just these study seeds (comma-separated), e.g. to split one "
                         "problem over two processes with separate --output and --merge")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--output", default=str(OUT))
    ap.add_argument("--scheduler", default=None, metavar="in-process|local:N|ADDRESS",
                    help="run every study and DE reference as a task there (flexjoint.execution)")
    ap.add_argument("--studies", default=None, metavar="DIR",
                    help="with --scheduler: one SQLite file per study here (default OUTPUT/studies)")
    ap.add_argument("--reference", default=None, metavar="JSON",
                    help="take the DE references from this tuners.json instead of computing them "
                         "(e.g. benchmarks/results/tuners.json, to rerun a few studies elsewhere)")
    ap.add_argument("--merge", action="append", default=[], metavar="JSON",
                    help="also take the studies of another run's tuners.json: the union per "
                         "problem, tuner and seed (then only report)")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.budget = 2, 30
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "tuners.json"
    data = json.loads(path.read_text()) if path.exists() and not args.quick else {}
    if args.reference:
        for key, entry in json.loads(Path(args.reference).read_text()).items():
            if "de" in entry:
                data.setdefault(key, {"runs": {}}).setdefault("de", entry["de"])
    if args.merge:
        for other in args.merge:
            for key, entry in json.loads(Path(other).read_text()).items():
                merge_entry(data, key, entry)
        for entry in data.values():
            entry["summary"] = {t: summarize(r, entry["de"]["cost"]) for t, r in entry["runs"].items() if r}
        path.write_text(json.dumps(data, indent=1))
        print_table(data)
        plot(data, out / "tuners_curves.png")
        return 0
    if args.scheduler is not None:
        run_on_scheduler(args, data, path)
        print_table(data)
        plot(data, out / "tuners_curves.png")
        return 0
    for problem in args.problems.split(","):
        for setting in args.disturbances.split(","):
            if setting not in SETTINGS:
                raise SystemExit(f"unknown setting {setting!r}; choose among {', '.join(SETTINGS)}")
            dist = SETTINGS[setting][0]
            key = f"{problem}/{setting}"
            space = space_for(problem)
            entry = data.setdefault(key, {"runs": {}})
            same = data.get(f"{problem}/{dist}", {}).get("de")  # CRN rows share the score, hence the yardstick
            if "de" not in entry and same is not None:
                entry["de"] = same
            if "de" not in entry:
                restarts, maxiter = (1, 40) if args.quick else ((3, 400) if dist == "none" else (2, 150))
                entry["de"] = de_reference(space, dist, restarts, maxiter)
                print(f"{key}: DE reference {entry['de']['cost']:.5g} ({entry['de']['wall_s']:.0f} s)", flush=True)
            ref = entry["de"]["cost"]
            for tuner in args.tuners.split(","):
                n = args.paper_seeds if (tuner == "paper" and args.paper_seeds) else args.seeds
                runs = entry["runs"].setdefault(tuner, [])
                have = {r["seed"] for r in runs}
                wanted = range(n) if args.only_seeds is None else sorted(
                    {int(x) for x in args.only_seeds.split(",")} & set(range(n)))
                for seed in wanted:
                    if seed in have:
                        continue
                    runs.append(run_study(space, tuner, seed, setting, args.budget))
                    r = runs[-1]
                    print(f"{key} {tuner:8s} seed {seed}: final {r['final']:.5g} "
                          f"({(r['final'] / ref - 1) * 100:+.2f} %), unstable {r['unstable']}, "
                          f"tuner {r['tuner_s']:.2f} s", flush=True)
                    path.write_text(json.dumps(data, indent=1))
                entry.setdefault("summary", {})[tuner] = summarize(runs, ref)
                path.write_text(json.dumps(data, indent=1))
    print_table(data)
    plot(data, out / "tuners_curves.png")
    return 0


def merge_entry(data: dict, key: str, entry: dict) -> None:
    """Add another run's studies of one problem: the union of (tuner, seed), ours kept."""
    mine = data.setdefault(key, entry)
    if mine is entry:
        return
    if "de" in entry and "de" in mine and entry["de"]["cost"] != mine["de"]["cost"]:
        raise SystemExit(f"{key}: the two runs have different DE references; cannot merge")
    mine.setdefault("de", entry.get("de"))
    for tuner, runs in entry.get("runs", {}).items():
        ours = mine.setdefault("runs", {}).setdefault(tuner, [])
        have = {r["seed"] for r in ours}
        ours.extend(r for r in runs if r["seed"] not in have)
        ours.sort(key=lambda r: r["seed"])


def print_table(data: dict) -> None:
    print("\n| problem | tuner | seeds | median best episode @25 | @50 | @150 | score: median | worst "
          "| gap to DE: median | worst | unstable episodes run (sum over seeds) | tuner s/study (median, max) "
          "| tuner CPU s/study (median, max) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key, entry in data.items():
        ref = entry["de"]["cost"]
        print(f"| {key} | de (reference, {entry['de']['wall_s']:.0f} s) | — | — | — | — | {ref:.4g} | — | 0 | 0 "
              "| — | — | — |")
        for tuner, s in entry.get("summary", {}).items():
            print(f"| {key} | {tuner} | {s['n_seeds']} | {s['best@25'][0]:.4g} | {s['best@50'][0]:.4g} | "
                  f"{s['best@150'][0]:.4g} | {s['final_median']:.4g} | {s['final_worst']:.4g} | "
                  f"{s['gap_median_pct']:+.2f} % | {s['gap_worst_pct']:+.2f} % | "
                  f"{s['unstable_total']} | {s['tuner_s_median']:.2f}, {s['tuner_s_max']:.2f} | "
                  + (f"{s['tuner_cpu_s_median']:.2f}, {s['tuner_cpu_s_max']:.2f} |" if "tuner_cpu_s_median" in s
                     else "— |"))


def plot(data: dict, path: Path) -> None:
    """Best single episode so far (median and range over seeds) per problem and setting.

    Rows are problems, columns disturbance settings; with disturbance the dots at the right
    are the scores (the recommendation's mean over the evaluation seeds: median, range).
    One colour per tuner throughout.
    """
    from flexjoint.plots import pyplot

    plt = pyplot()
    keys = [k for k in data if data[k].get("runs")]
    problems = list(dict.fromkeys(k.split("/")[0] for k in keys))
    settings = list(dict.fromkeys(k.split("/")[1] for k in keys))
    tuners = list(dict.fromkeys(t for k in keys for t in data[k]["runs"]))
    colour = {t: f"C{i}" for i, t in enumerate(tuners)}
    fig, axes = plt.subplots(len(problems), len(settings), figsize=(4.6 * len(settings), 3.5 * len(problems)),
                             squeeze=False)
    for r, problem in enumerate(problems):
        for c, setting in enumerate(settings):
            ax = axes[r][c]
            entry = data.get(f"{problem}/{setting}")
            if not entry or not entry.get("runs"):
                ax.set_visible(False)
                continue
            ref = entry["de"]["cost"]
            lows, tops = [ref], [1.25 * ref]
            for k, (tuner, runs) in enumerate(entry["runs"].items()):
                a = np.array([run["best_so_far"] for run in runs], dtype=float)
                ep = np.arange(1, a.shape[1] + 1)
                ax.plot(ep, np.median(a, axis=0), color=colour[tuner], label=f"{tuner} ({a.shape[0]})")
                ax.fill_between(ep, a.min(axis=0), a.max(axis=0), color=colour[tuner], alpha=0.12)
                lows.append(float(np.min(a[np.isfinite(a)])))
                tops.append(float(np.median(a[:, min(10, a.shape[1] - 1)])))
                if setting != "none":  # the score of the recommendation
                    f = np.array([run["final"] for run in runs])
                    med = float(np.median(f))
                    ax.errorbar([ep[-1] * (1.03 + 0.025 * k)], [med], yerr=[[med - f.min()], [f.max() - med]],
                                color=colour[tuner], marker="o", ms=4, capsize=2, lw=1)
            ax.axhline(ref, color="k", ls=":", label="DE optimum of the score")
            ax.set_yscale("log")
            ax.set_ylim(0.97 * min(lows), min(2.5 * ref, max(tops)))
            ax.set_title(f"{problem}, {setting}" + ("" if setting == "none" else
                         " (curves: best noisy episode; dots: score)"), fontsize="small")
            ax.set_xlabel("episode")
            ax.set_ylabel("J (rad)")
            ax.grid(alpha=0.3, which="both")
    handles = {}
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab.split(" (")[0], h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=len(handles), fontsize="small")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
