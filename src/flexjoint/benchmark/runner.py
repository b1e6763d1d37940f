"""``flexjoint benchmark``: every controller × every real-machine scenario, on common random numbers.

The pipeline (docs/benchmark.md):

1. **tuning** — every row of :func:`~flexjoint.benchmark.benchmark_entries` is tuned in
   resumable studies under ``DIR/studies`` by flexjoint's default tuner (``safe-bo``) under
   the paper's tuning conditions (uniform disturbance, nominal plant); a row the default
   tuner refuses (the single PD: no gain set of its box passes the stability check) is
   tuned by the next tuner of its list (the paper's); a row no tuner finds gains for keeps
   its published (or default) gains. pd-pd and fuzzy-fuzzy are tuned a second time
   **robustly**: each parameter set scored by its mean cost over ``R`` plants drawn ±20 %
   with common random numbers across candidates;
2. **evaluation** — every gain set (tuned; published for the paper's controllers; robust)
   on every scenario of :data:`flexjoint.scenarios.SCENARIOS`, all on the same episode
   seeds (common random numbers: the same plants, disturbances and noise for every set),
   through :func:`flexjoint.robustness.run_batch`. A scenario without randomness runs one
   episode;
3. **local stability** — the fast sampled-data check on the randomized scenario's plants,
   beside the simulated failure rate on the same plants;
4. the report (``report.md``, figures, ``results.json``, ``results.csv``), written as one
   output set (:class:`flexjoint._output.OutputSet`, ``manifest.json`` last).

Rerunning with the same ``--output`` resumes the studies (finished episodes are read, not
rerun); the evaluation is recomputed (it is deterministic).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import check_count, path_arg
from ..errors import ConfigError, StudyError
from .entries import BenchmarkEntry, StudyTuning, benchmark_entries

__all__ = [
    "OUTPUT_FILES",
    "RESULT_KEYS",
    "ROBUST_ENTRIES",
    "BenchmarkOptions",
    "GainSet",
    "TuningContext",
    "add_benchmark_arguments",
    "evaluate",
    "run_benchmark",
    "run_benchmark_cli",
]

#: Files of the output set (``manifest.json`` is written last).
OUTPUT_FILES: tuple[str, ...] = ("report.md", "results.json", "results.csv", "heatmap.png", "heatmap.svg",
                                 "bars.png", "bars.svg")
#: Rows tuned a second time for robustness (their ``after`` rows are robust-tuned too).
ROBUST_ENTRIES: tuple[str, ...] = ("pd-pd", "fuzzy-fuzzy")
#: The scenario robust tuning draws its plants from (a name of ``scenario_table()``).
ROBUST_SCENARIO = "randomized"
#: Keys of each ``results`` item of ``results.json``, in order.
RESULT_KEYS: tuple[str, ...] = ("controller", "gains", "scenario", "mean_cost", "cvar95_cost", "worst_cost",
                                "failure_rate", "peak_torque", "episodes")
#: Study files live here, inside the output directory.
STUDY_DIR = "studies"


@dataclass(frozen=True)
class BenchmarkOptions:
    """Options of :func:`run_benchmark`.

    Parameters
    ----------
    output : Path
        Output directory (studies in ``output/studies``).
    quick : bool
        Small budgets and ensembles (a smoke test under a minute).
    seed : int
        Master seed: studies and evaluation seeds derive from it.
    budget : int, optional
        Episodes per tuning stage (default 150, 12 with ``quick``); see
        :class:`~flexjoint.benchmark.StudyTuning` for the rows' multiples.
    episodes : int, optional
        Episodes per gain set on a scenario with randomness (default 10 000, 300 with
        ``quick``).
    repeats : int, optional
        Plants per parameter set in robust tuning (default 8, 4 with ``quick``).
    stability_plants : int, optional
        Plants of the local stability check (default 1000, 64 with ``quick``).
    extra_scenario : Scenario, optional
        One more scenario column (the command line's real-machine options).
    workers : int, optional
        Worker processes for the tuning studies (default: one per CPU, or none with
        ``quick``: the studies then run in this process).
    scheduler : optional
        Where the evaluation batches run (:func:`flexjoint.robustness.run_batch`).
    progress : bool
        Progress bars and log lines on standard error.
    it2 : mapping, optional
        Interval type-2 rows (:func:`~flexjoint.benchmark.it2_entries`): ``{"type_reduction":
        ("km", …), "blur": β or None, "height": h or None}`` (``--flr-type it2``); ``None``: none.
    """

    output: Path = Path("flexjoint-benchmark")
    quick: bool = False
    seed: int = 0
    budget: int | None = None
    episodes: int | None = None
    repeats: int | None = None
    stability_plants: int | None = None
    extra_scenario: Any = None
    workers: int | None = None
    scheduler: Any = None
    progress: bool = True
    it2: Any = None

    def __post_init__(self) -> None:
        from ..simulate import MAX_SEED
        from ..tuning.objective import MAX_BUDGET, MAX_REPEATS

        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"--seed must be an integer in [0, 2**63 - 1], got {self.seed!r}")
        for name, top in (("budget", MAX_BUDGET), ("episodes", 10**7), ("repeats", MAX_REPEATS),
                          ("stability_plants", 10**6), ("workers", 1024)):
            v = getattr(self, name)
            if v is not None:
                check_count(f"--{name.replace('_', '-')}", v, top, ConfigError)
        object.__setattr__(self, "output", Path(self.output))

    @property
    def stage_budget(self) -> int:
        """Episodes per tuning stage."""
        return self.budget or (12 if self.quick else 150)

    @property
    def n_episodes(self) -> int:
        """Episodes per gain set on a scenario with randomness."""
        return self.episodes or (300 if self.quick else 10_000)

    @property
    def n_repeats(self) -> int:
        """Plants per parameter set in robust tuning."""
        return self.repeats or (4 if self.quick else 8)

    @property
    def n_stability_plants(self) -> int:
        """Plants of the local stability check."""
        return self.stability_plants or (64 if self.quick else 1000)

    @property
    def n_workers(self) -> int:
        """Worker processes for the studies (1: in this process)."""
        if self.workers is not None:
            return self.workers
        if self.quick:
            return 1
        from ..tuning.pipelines import default_workers

        return default_workers()


@dataclass(frozen=True)
class TuningContext:
    """What a custom tuning (an entry whose ``tuning`` has ``tune(context)``) is given.

    Attributes
    ----------
    entry : BenchmarkEntry
    seed : int
        The benchmark's seed.
    budget : int
        Episodes per tuning stage.
    directory : Path
        A directory of its own under ``DIR/studies`` for resumable state.
    progress : bool
    disturbance : Disturbance
        The tuning disturbance (the paper's uniform one).
    config : SimConfig
    """

    entry: BenchmarkEntry
    seed: int
    budget: int
    directory: Path
    progress: bool
    disturbance: Any
    config: Any


@dataclass(frozen=True)
class GainSet:
    """One evaluated gain set: a row, which of its gains, and the controller spec."""

    entry: str
    gains: str
    spec: Any

    @property
    def label(self) -> str:
        """``"<row> (<gains>)"``."""
        return f"{self.entry} ({self.gains})"


# ------------------------------------------------------------------------------ tuning

def _file_name(key: str, tuner: str, opts: BenchmarkOptions) -> str:
    """``<row>.<tuner>.seed<S>.budget<N>[.repeats<R>].sqlite``: other settings, other files."""
    robust = f".repeats{opts.n_repeats}" if key.startswith("robust/") else ""
    return f"{key.replace('/', '__')}.{tuner}.seed{opts.seed}.budget{opts.stage_budget}{robust}.sqlite"


@dataclass
class _Tuning:
    """Book-keeping of the tuning DAG."""

    entries: dict[str, BenchmarkEntry]
    opts: BenchmarkOptions
    study_dir: Path
    tuned: dict[str, Any] = field(default_factory=dict)  # key -> spec, or None when no tuner found one
    info: dict[str, dict[str, Any]] = field(default_factory=dict)
    waiting: list[str] = field(default_factory=list)

    def kwargs(self, robust: bool, budget: int, tuner: str) -> dict[str, Any]:
        from ..disturbances import Disturbance
        from ..scenarios import Scenario

        kw: dict[str, Any] = {
            "tuner": tuner, "seed": self.opts.seed, "budget": budget, "disturbance": Disturbance("uniform"),
            "elsewhere": "another --output directory",
        }
        if robust:
            kw.update(scenario=Scenario.preset(ROBUST_SCENARIO), repeats=self.opts.n_repeats, noise="common")
        return kw

    def job(self, key: str, tuner_index: int) -> dict[str, Any] | None:
        """The study job of ``key`` with its ``tuner_index``-th tuner (its inputs are ready)."""
        robust = key.startswith("robust/")
        entry = self.entries[key.split("/", 1)[1] if robust else key]
        tuning = entry.tuning
        if not isinstance(tuning, StudyTuning):  # pragma: no cover - custom tunings run in process
            return None
        deps = {d: self.tuned[("robust/" + d) if robust else d] for d in tuning.after}
        tuner = tuning.tuners[tuner_index]
        space = tuning.space(deps)
        budget = tuning.budget * self.opts.stage_budget
        return {
            "key": key, "tuner_index": tuner_index, "space": space.to_dict(),
            "path": str(self.study_dir / _file_name(key, tuner, self.opts)), "progress": self.opts.progress,
            "desc": f"{tuner} {key}", "kwargs": self.kwargs(robust, budget, tuner),
        }

    def ready(self) -> list[dict[str, Any]]:
        """Jobs whose inputs are all tuned now (removed from ``waiting``)."""
        out: list[dict[str, Any]] = []
        for key in list(self.waiting):
            robust = key.startswith("robust/")
            entry = self.entries[key.split("/", 1)[1] if robust else key]
            tuning = entry.tuning
            deps = [("robust/" + d) if robust else d for d in tuning.after]
            if not all(d in self.tuned for d in deps):
                continue
            self.waiting.remove(key)
            missing = [d for d in deps if self.tuned[d] is None]
            if missing:
                self._settle(key, None, f"not tuned: {', '.join(missing)} (needed first) has no tuned gains")
                out += self.ready()
                continue
            job = self.job(key, 0)
            if job is not None:
                out.append(job)
        return out

    def _settle(self, key: str, spec: Any, note: str) -> None:
        self.tuned[key] = spec
        self.info.setdefault(key, {"tuners": {}})["note"] = note

    def follow(self, job: dict[str, Any], res: Any, refusal: str | None) -> list[dict[str, Any]]:
        key = job["key"]
        robust = key.startswith("robust/")
        entry = self.entries[key.split("/", 1)[1] if robust else key]
        tuning: StudyTuning = entry.tuning
        tuner = tuning.tuners[job["tuner_index"]]
        rec = self.info.setdefault(key, {"tuners": {}})
        if res is None:
            rec["tuners"][tuner] = {"refused": " ".join(str(refusal).split())}
            if job["tuner_index"] + 1 < len(tuning.tuners):
                nxt = self.job(key, job["tuner_index"] + 1)
                return [nxt] if nxt is not None else []
            self._settle(key, None, "every tuner refused")
            return self.ready()
        rec["tuners"][tuner] = {
            "study": job["path"], "episodes": res.episodes, "budget": res.budget,
            "best_cost": res.best_cost, "unstable_episodes": res.unstable_episodes,
            "wall_time_s": res.wall_time_s,
        }
        if res.interrupted:
            return []
        spec = res.best_spec
        if spec is None:
            self._settle(key, None, f"{tuner}: no episode finished without diverging")
        else:
            self.tuned[key] = spec
            rec["tuner"] = tuner
            rec["budget"] = res.budget
            rec["note"] = f"tuned by {tuner}" + (
                f" ({', '.join(t for t in rec['tuners'] if t != tuner)} refused)" if len(rec["tuners"]) > 1 else "")
        return self.ready()


def _tuning_job(job: Mapping[str, Any]) -> tuple[dict[str, Any], Any, str | None]:
    """Worker entry point: one study; a tuner's refusal is returned, not raised."""
    from ..tuning.safe import NoCertifiedGainsError
    from ..tuning.space import SearchSpace
    from ..tuning.study import run_study

    space = SearchSpace.from_dict(job["space"])
    try:
        res = run_study(space, job["path"], progress=job["progress"], desc=job["desc"],
                        position=job.get("position"), **job["kwargs"])
    except NoCertifiedGainsError as exc:
        return dict(job), None, str(exc)
    return dict(job), res, None


def _run_jobs(initial: Sequence[dict[str, Any]], follow: Callable[..., list[dict[str, Any]]], workers: int) -> bool:
    """Run study jobs as their inputs become ready; return whether Ctrl-C stopped the run."""
    ready = list(initial)
    if workers <= 1:
        while ready:
            job, res, refusal = _tuning_job(ready.pop(0))
            ready += follow(job, res, refusal)
            if res is not None and res.interrupted:
                return True
        return False
    from ..tuning.pipelines import _check_spawn_safe

    _check_spawn_safe()
    interrupted = False
    free = list(range(workers))
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        running: dict[Future[Any], int] = {}
        while ready or running:
            while ready and free and not interrupted:
                pos = free.pop(0)
                running[ex.submit(_tuning_job, {**ready.pop(0), "position": pos})] = pos
            if not running:
                break
            try:
                done, _ = wait(set(running), return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:  # the workers got the Ctrl-C too and are saving
                interrupted = True
                ready = []
                continue
            for f in done:
                free.append(running.pop(f))
                free.sort()
                try:
                    job, res, refusal = f.result()
                except BrokenProcessPool:
                    if interrupted:
                        continue
                    raise StudyError("a tuning worker process died unexpectedly (killed, or out of memory); "
                                     "finished episodes are saved, rerun the same command to resume") from None
                interrupted = interrupted or (res is not None and res.interrupted)
                new = follow(job, res, refusal)
                if not interrupted:
                    ready += new
    return interrupted


def _tune(entries: Sequence[BenchmarkEntry], opts: BenchmarkOptions, study_dir: Path,
          log: Callable[[str], None]) -> _Tuning:
    """Run every study (and custom tuning); return the book-keeping with the tuned specs."""
    from ..disturbances import Disturbance
    from ..simulate import SimConfig

    by_name = {e.name: e for e in entries}
    state = _Tuning(entries=by_name, opts=opts, study_dir=study_dir)
    for e in entries:
        if isinstance(e.tuning, StudyTuning):
            unknown = [d for d in e.tuning.after if d not in by_name]
            if unknown:
                raise ConfigError(f"benchmark entry {e.name!r} is tuned after unknown entries {unknown}")
            state.waiting.append(e.name)
    for name in ROBUST_ENTRIES:
        if name in by_name and isinstance(by_name[name].tuning, StudyTuning):
            state.waiting.append("robust/" + name)
    custom = [e for e in entries if e.tuning is not None and not isinstance(e.tuning, StudyTuning)]
    for e in custom:
        ctx = TuningContext(entry=e, seed=opts.seed, budget=opts.stage_budget,
                            directory=study_dir / e.name.replace("/", "__"), progress=opts.progress,
                            disturbance=Disturbance("uniform"), config=SimConfig())
        ctx.directory.mkdir(parents=True, exist_ok=True)
        # a tuning object may say in words what it does (``description``); else its class name
        note = getattr(e.tuning, "description", None) or f"tuned by {type(e.tuning).__name__}"
        log(f"[benchmark] {e.name}: {note} …")
        spec = e.tuning.tune(ctx)
        state.tuned[e.name] = spec
        state.info[e.name] = {"tuners": {}, "note": note}
    initial = state.ready()
    n = len(state.waiting) + len(initial)
    log(f"[benchmark] tuning {n} studies ({opts.stage_budget} episodes per stage, "
        f"{'in this process' if opts.n_workers <= 1 else f'{opts.n_workers} worker processes'}) …")
    if _run_jobs(initial, state.follow, opts.n_workers):
        raise KeyboardInterrupt
    return state


# -------------------------------------------------------------------------- evaluation

def _is_random(scenario: Any) -> bool:
    dist = scenario.disturbance
    return bool(scenario.randomize is not None or any(scenario.sensor_noise)
                or (dist is not None and dist.is_random))


def evaluate(
    sets: Sequence[GainSet], scenarios: Mapping[str, Any], seeds: np.ndarray, *, config: Any = None,
    scheduler: Any = None, bar: Any = None,
) -> dict[tuple[str, str], Any]:
    """Every gain set on every scenario, on the same seeds; ``{(label, scenario): MonteCarloResult}``.

    A scenario without randomness (no disturbance draws, sensor noise or plant spread) runs
    the first seed only: every episode would be the same.
    """
    from ..robustness import monte_carlo

    out: dict[tuple[str, str], Any] = {}
    specs = {s.label: s.spec for s in sets}
    for name, scen in scenarios.items():
        sd = seeds if _is_random(scen) else seeds[:1]
        mc = monte_carlo(specs, scen, seeds=sd, config=config, scheduler=scheduler)
        for label, res in mc.items():
            out[(label, name)] = res
        if bar is not None:
            bar.update(1)
    return out


def _progress_bar(total: int, desc: str, enabled: bool) -> Any:
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="scenario", file=sys.stderr, dynamic_ncols=True)


def _gains_dict(spec: Any) -> Any:
    to_mapping = getattr(spec, "to_mapping", None)
    return to_mapping() if callable(to_mapping) else repr(spec)


def _result_row(s: GainSet, scenario: str, res: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    st = res.stats
    row = {"controller": s.entry, "gains": s.gains, "scenario": scenario, "mean_cost": st.mean_cost,
           "cvar95_cost": st.cvar95_cost, "worst_cost": st.worst_cost, "failure_rate": st.failure_rate,
           "peak_torque": st.peak_torque, "episodes": st.episodes}
    detail = {"controller": s.entry, "gains": s.gains, "scenario": scenario,
              "divergence_rate": st.divergence_rate, "max_peak_torque": st.max_peak_torque,
              "mean_effort": st.mean_effort, "mean_energy": st.mean_energy}
    return row, detail


# ------------------------------------------------------------------------------- main

def _scenarios(opts: BenchmarkOptions) -> dict[str, Any]:
    from ..scenarios import SCENARIOS, Scenario

    out = {name: Scenario.preset(name) for name in SCENARIOS}
    extra = opts.extra_scenario
    if extra is not None:
        if extra.name in out and extra == out[extra.name]:
            pass  # a named scenario alone: already a column
        else:
            out[extra.name] = extra
    return out


def _held_out_scenario() -> Any:
    from ..disturbances import Disturbance
    from ..scenarios import Scenario

    return Scenario.preset(ROBUST_SCENARIO).replace(name=f"{ROBUST_SCENARIO}+uniform",
                                                    disturbance=Disturbance("uniform"))


def _check_not_foreign(directory: Path) -> None:
    """Refuse a directory whose report files belong to another command (e.g. ``reproduce``'s)."""
    import json

    from .._output import MANIFEST

    present = [n for n in OUTPUT_FILES if (directory / n).exists()]
    if not present:
        return
    try:
        command = json.loads((directory / MANIFEST).read_text(encoding="utf-8")).get("command")
    except (OSError, ValueError, AttributeError):
        command = None
    if command != "benchmark":
        raise ConfigError(
            f"{str(directory)!r} holds {', '.join(present)} that no benchmark run wrote (no benchmark "
            f"{MANIFEST} lists them), which the benchmark would replace; choose another --output directory "
            "or remove them"
        )


def _prepare(opts: BenchmarkOptions) -> tuple[Any, Path]:
    """The output set (checked writable, nothing changed yet) and the study directory."""
    from .._output import OutputSet

    _check_not_foreign(opts.output)
    out = OutputSet(opts.output, OUTPUT_FILES, fix="choose another --output directory",
                    info={"command": "benchmark"}).prepare()
    study_dir = opts.output / STUDY_DIR
    try:
        if study_dir.exists() and not study_dir.is_dir():
            raise ConfigError(f"{str(study_dir)!r} exists and is not a directory; choose another --output directory")
        study_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create {str(study_dir)!r}: {exc.strerror or exc}; "
                          "choose another --output directory") from None
    return out, study_dir


def _select_entries(opts: BenchmarkOptions | None = None) -> tuple[list[BenchmarkEntry], dict[str, str]]:
    """The rows that run here, and the reason each other row is skipped."""
    from .entries import it2_entries

    entries: list[BenchmarkEntry] = []
    skipped: dict[str, str] = {}
    rows = list(benchmark_entries())
    if opts is not None and opts.it2 is not None:
        names = {e.name for e in rows}
        rows += [e for e in it2_entries(tuple(opts.it2.get("type_reduction") or ("km",)),
                                        blur=opts.it2.get("blur"), height=opts.it2.get("height"))
                 if e.name not in names]
    for e in rows:
        reason = e.available()
        if reason is None and isinstance(e.tuning, StudyTuning) and not e.tuning.after:
            try:
                e.tuning.space({})
            except ConfigError as exc:
                reason = f"no search space ({' '.join(str(exc).split())})"
        if reason is None:
            entries.append(e)
        else:
            skipped[e.name] = reason
    return entries, skipped


def _gain_sets(entries: Sequence[BenchmarkEntry], state: _Tuning) -> tuple[
        list[GainSet], dict[str, Any], list[GainSet], dict[str, Any]]:
    """Tuned and published sets with their tuning records; the robust sets with theirs."""
    sets: list[GainSet] = []
    tuning_info: dict[str, Any] = {}
    for e in entries:
        if e.tuning is not None:
            spec = state.tuned.get(e.name)
            info = dict(state.info.get(e.name, {"tuners": {}}))
            if spec is None:
                spec = e.fallback()
                info["source"] = "published" if e.default is None and e.published is not None else "default"
                info["note"] = info.get("note", "not tuned") + f"; keeps its {info['source']} gains"
            else:
                info["source"] = "tuned"
            if spec is not None:
                sets.append(GainSet(e.name, "tuned", spec))
                info["gains"] = _gains_dict(spec)
            tuning_info[e.name] = info
        if e.published is not None:
            sets.append(GainSet(e.name, "published", e.published()))
    robust_sets: list[GainSet] = []
    robust_info: dict[str, Any] = {}
    for name in ROBUST_ENTRIES:
        key = "robust/" + name
        if key in state.tuned or key in state.info:
            info = dict(state.info.get(key, {"tuners": {}}))
            spec = state.tuned.get(key)
            if spec is not None:
                robust_sets.append(GainSet(name, "robust", spec))
                info["gains"] = _gains_dict(spec)
            robust_info[name] = info
    return sets, tuning_info, robust_sets, robust_info


def _evaluate_grid(sets: Sequence[GainSet], scenarios: Mapping[str, Any], seeds: np.ndarray, cfg: Any,
                   opts: BenchmarkOptions) -> tuple[dict[tuple[str, str], Any], dict[str, float]]:
    """Every set on every scenario (a progress bar per scenario); the time of each scenario."""
    bar = _progress_bar(len(scenarios), "evaluation", opts.progress)
    timing: dict[str, float] = {}
    evals: dict[tuple[str, str], Any] = {}
    try:
        for name, scen in scenarios.items():
            t1 = time.perf_counter()
            evals.update(evaluate(sets, {name: scen}, seeds, config=cfg, scheduler=opts.scheduler, bar=bar))
            timing[name] = time.perf_counter() - t1
    finally:
        if bar is not None:
            bar.close()
    return evals, timing


def _stability_rows(sets: Sequence[GainSet], evals: Mapping[tuple[str, str], Any], seeds: np.ndarray, m: int,
                    cfg: Any) -> list[dict[str, Any]]:
    """P(locally stable) on the first ``m`` plants of the randomized scenario beside the simulated failures."""
    from ..plant import PlantParams
    from ..robustness import local_stability
    from ..scenarios import Scenario

    rand = Scenario.preset(ROBUST_SCENARIO)
    if rand.randomize is None:  # pragma: no cover - the scenario table randomizes it
        raise ConfigError(f"scenario {ROBUST_SCENARIO!r} draws no plants")
    plants = rand.randomize.draw(PlantParams().to_array(), seeds[:m])
    checks = local_stability({s.label: s.spec for s in sets}, plants, set_point=1.0, config=cfg)
    rows: list[dict[str, Any]] = []
    for s in sets:
        est = checks[s.label]
        fail = evals[(s.label, ROBUST_SCENARIO)].failed
        row: dict[str, Any] = {
            "controller": s.entry, "gains": s.gains, "plants": m,
            "p_stable": est.probability, "p_stable_interval": est.interval,
            "failure_rate_same_plants": float(fail[:m].mean()),
            "failure_rate": float(fail.mean()), "episodes": int(fail.size),
        }
        if est.stable is not None:
            row["stable_but_failed"] = int(np.sum(est.stable & fail[:m]))
            row["unstable_but_ok"] = int(np.sum(~est.stable & ~fail[:m]))
        rows.append(row)
    return rows


def _robust_comparison(sets: Sequence[GainSet], robust_sets: Sequence[GainSet], robust_info: dict[str, Any],
                       scenarios: Mapping[str, Any], evals: Mapping[tuple[str, str], Any], seeds: np.ndarray,
                       cfg: Any, opts: BenchmarkOptions, say: Callable[[str], None]) -> dict[str, Any]:
    """Robust- against nominal-tuned gains on held-out plants and on the nominal plant."""
    from ..scenarios import Scenario

    out: dict[str, Any] = {"entries": robust_info, "rows": []}
    if not robust_sets:
        return out
    held = _held_out_scenario()
    comp = {n: scenarios[n] for n in ("nominal", "uniform", ROBUST_SCENARIO, "easy", "medium", "hard")
            if n in scenarios}
    comp[held.name] = held
    nominal_sets = [s for s in sets if s.gains == "tuned" and s.entry in ROBUST_ENTRIES]
    say(f"[benchmark] robust against nominal tuning on {len(comp)} scenarios …")
    found = dict(evals)
    found.update(evaluate(robust_sets, comp, seeds, config=cfg, scheduler=opts.scheduler))
    found.update(evaluate(nominal_sets, {held.name: held}, seeds, config=cfg, scheduler=opts.scheduler))
    for s in [*nominal_sets, *robust_sets]:
        for name in comp:
            out["rows"].append(_result_row(s, name, found[(s.label, name)])[0])
    out["held_out"] = held.name
    out["tuning_scenario"] = Scenario.preset(ROBUST_SCENARIO).to_dict()
    out["repeats"] = opts.n_repeats
    return out


def run_benchmark(opts: BenchmarkOptions, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the benchmark; write the report into ``opts.output``; return the ``results.json`` content.

    Parameters
    ----------
    opts : BenchmarkOptions
    log : callable, optional
        Receives the progress lines (default: standard error when ``opts.progress``).

    Raises
    ------
    KeyboardInterrupt
        When Ctrl-C stopped the tuning (every finished episode is saved; rerun to resume).
    """
    from .. import __version__
    from ..robustness import CVAR_LEVEL, FAIL_BAND, evaluation_seeds, uncontrolled_cost
    from ..simulate import SimConfig
    from .report import write_outputs

    say = log or ((lambda s: print(s, file=sys.stderr)) if opts.progress else (lambda s: None))
    t_start = time.perf_counter()
    out, study_dir = _prepare(opts)
    cfg = SimConfig()
    scenarios = _scenarios(opts)
    entries, skipped = _select_entries(opts)

    t0 = time.perf_counter()
    state = _tune(entries, opts, study_dir, say)
    t_tune = time.perf_counter() - t0
    sets, tuning_info, robust_sets, robust_info = _gain_sets(entries, state)

    seeds = evaluation_seeds(opts.seed, opts.n_episodes)
    say(f"[benchmark] evaluating {len(sets)} gain sets on {len(scenarios)} scenarios "
        f"({opts.n_episodes} episodes where the scenario is random) …")
    t0 = time.perf_counter()
    evals, timing_mc = _evaluate_grid(sets, scenarios, seeds, cfg, opts)
    t_eval = time.perf_counter() - t0
    results: list[dict[str, Any]] = []
    details: list[dict[str, Any]] = []
    for s in sets:
        for name in scenarios:
            row, detail = _result_row(s, name, evals[(s.label, name)])
            results.append(row)
            details.append(detail)

    m = min(opts.n_stability_plants, opts.n_episodes)
    say(f"[benchmark] local stability on {m} drawn plants …")
    t0 = time.perf_counter()
    stability = _stability_rows(sets, evals, seeds, m, cfg)
    t_stab = time.perf_counter() - t0
    robust = _robust_comparison(sets, robust_sets, robust_info, scenarios, evals, seeds, cfg, opts, say)

    results_obj: dict[str, Any] = {
        "flexjoint_version": __version__,
        "options": {
            "quick": opts.quick, "seed": opts.seed, "budget": opts.stage_budget, "episodes": opts.n_episodes,
            "repeats": opts.n_repeats, "stability_plants": m, "cvar_level": CVAR_LEVEL,
            "failure_threshold": uncontrolled_cost("step", cfg), "failure_band": FAIL_BAND,
            "tuning_disturbance": "uniform",
            "workers": opts.n_workers,
            **({} if opts.it2 is None else {"it2": {
                "type_reduction": list(opts.it2.get("type_reduction") or ("km",)),
                "blur": opts.it2.get("blur"), "height": opts.it2.get("height")}}),
        },
        "scenarios": {n: sc.to_dict() for n, sc in scenarios.items()},
        "controllers": {e.name: {"controller": e.controller, "paper": e.paper,
                                 "published": None if e.published is None else _gains_dict(e.published())}
                        for e in entries},
        "skipped": skipped,
        "tuning": tuning_info,
        "results": results,
        "details": details,
        "stability": stability,
        "robust_tuning": robust,
        "timing_s": {"tuning": t_tune, "evaluation": t_eval, "evaluation_per_scenario": timing_mc,
                     "stability": t_stab},
    }
    say("[benchmark] report and figures …")
    write_outputs(out, results_obj, t_start)
    return results_obj


# ------------------------------------------------------------------------------- CLI

def add_benchmark_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``flexjoint benchmark``."""
    from .._cliargs import add_scenario_arguments

    p.add_argument("--quick", action="store_true",
                   help="small budgets and ensembles (12 episodes per tuning stage, 300 episodes per random "
                        "scenario): a smoke test, under a minute")
    p.add_argument("--output", type=path_arg, default="flexjoint-benchmark", metavar="DIR",
                   help="output directory: report.md, results.json, results.csv, the figures (PNG and SVG), "
                        "manifest.json (written last) and the resumable tuning studies in DIR/studies")
    p.add_argument("--json", action="store_true", help="print the results.json object (and nothing else)")
    p.add_argument("--seed", type=int, default=0, help="master seed of the studies and the evaluation episodes, "
                                                       "0 … 2**63-1")
    p.add_argument("--budget", type=int, default=None,
                   help="episodes per tuning stage (default: 150, 12 with --quick)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per gain set on each random scenario (default: 10000, 300 with --quick)")
    p.add_argument("--repeats", type=int, default=None, metavar="R",
                   help="plants per parameter set in robust tuning (default: 8, 4 with --quick)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars or log lines")
    p.add_argument("--scheduler", default=None, metavar="local:N|tcp://HOST:PORT",
                   help="run the evaluation batches on Dask: local:N worker processes started for the run, or "
                        "a running scheduler (docs/distributed.md); results are identical to in-process "
                        "(default: this process)")
    from .._cliargs import add_flr_type_arguments

    add_flr_type_arguments(p, command="benchmark")
    add_scenario_arguments(p, what=" In benchmark they describe one more scenario column.")


def _run_cli(args: argparse.Namespace, extra: Any, scheduler: Any, it2: Any = None,
             ) -> tuple[dict[str, Any], BenchmarkOptions]:
    opts = BenchmarkOptions(
        output=Path(args.output), quick=args.quick, seed=args.seed, budget=args.budget, episodes=args.episodes,
        repeats=args.repeats, extra_scenario=extra, progress=not args.no_progress, scheduler=scheduler, it2=it2,
    )
    return run_benchmark(opts), opts


def run_benchmark_cli(args: argparse.Namespace) -> int:
    """Entry point of ``flexjoint benchmark``."""
    from .._cliargs import SCENARIO_OPTIONS, flr_type_from_args, scenario_from_args
    from ..cli import strict_json
    from ..simulate import SimConfig

    kind, fou = flr_type_from_args(args)
    it2 = fou if kind == "it2" else None
    given = any(getattr(args, o.lstrip("-").replace("-", "_")) is not None for o in SCENARIO_OPTIONS)
    extra = scenario_from_args(args, SimConfig()) if given else None
    if args.scheduler is None:
        results, opts = _run_cli(args, extra, None, it2)
    else:
        from ..execution import Executor, parse_scheduler

        with Executor(parse_scheduler(args.scheduler)) as executor:  # one cluster for every batch
            results, opts = _run_cli(args, extra, executor, it2)
    if args.json:
        print(strict_json(results))
    else:
        print(f"report: {opts.output / 'report.md'}")
    return 0

