"""The paper's tuning protocol (docs/method.md §5) as one call.

===============  ===============  =====================================================
study            controller       search space
===============  ===============  =====================================================
``stage1``       ``pd-pd``        ``kp1, kp2 ∈ [0, 150]``, ``kd1, kd2 ∈ [0, 30]``
``single-pd``    ``single-pd``    ``kp ∈ [0, 150]``, ``kd ∈ [0, 30]``
``stage2``       ``fuzzy-fuzzy``  the 8 FLR bounds, stage 1's gains fixed
``fuzzy-pd``     ``fuzzy-pd``     FLR1's 4 bounds, stage 1's gains fixed
``pd-fuzzy``     ``pd-fuzzy``     FLR2's 4 bounds, stage 1's gains fixed
===============  ===============  =====================================================

Every study uses the same study seed, so ``stage1`` is exactly
``flexjoint tune --controller pd-pd --seed S``. ``stage1`` and ``single-pd`` are
independent and run in parallel worker processes; the other three start when stage 1
is done (``stage2`` first). :func:`tune_protocols` runs the protocols of several tuners
in one pool of workers (``reproduce`` does, for ``paper`` and ``safe-bo``). With a
``study_dir`` every study is a
resumable SQLite file there (``stage1_pd-pd.sqlite``, …); rerunning resumes them.

Worker processes are started with the ``spawn`` method, which imports the main script
again in every worker: a script calling :func:`tune_paper_protocol` (or
:func:`tune_protocols`) with ``parallel=True`` needs the usual
``if __name__ == "__main__":`` guard. A call without it is detected before any worker
starts and refused with a :class:`~flexjoint.errors.ConfigError` that says so.
"""

from __future__ import annotations

import ast
import math
import multiprocessing
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..controllers import ControllerSpec
from ..disturbances import Disturbance
from ..errors import ConfigError, StudyError
from .space import SearchSpace, default_space, flr_space, with_footprint
from .study import StudyResult, run_study
from .tuners import DEFAULT_TUNER

__all__ = [
    "PROTOCOL_STUDIES", "STUDY_CONTROLLERS", "ProtocolResult", "default_workers", "tune_paper_protocol",
    "tune_protocols",
]

#: Studies of the protocol, in the order they are started.
PROTOCOL_STUDIES: tuple[str, ...] = ("stage1", "single-pd", "stage2", "fuzzy-pd", "pd-fuzzy")

#: Controller tuned by each study.
STUDY_CONTROLLERS: dict[str, str] = {
    "stage1": "pd-pd",
    "single-pd": "single-pd",
    "stage2": "fuzzy-fuzzy",
    "fuzzy-pd": "fuzzy-pd",
    "pd-fuzzy": "pd-fuzzy",
}

_FILES: dict[str, str] = {
    "stage1": "stage1_pd-pd.sqlite",
    "single-pd": "ablation_single-pd.sqlite",
    "stage2": "stage2_fuzzy-fuzzy.sqlite",
    "fuzzy-pd": "ablation_fuzzy-pd.sqlite",
    "pd-fuzzy": "ablation_pd-fuzzy.sqlite",
}


@dataclass(frozen=True)
class ProtocolResult:
    """Outcome of :func:`tune_paper_protocol`.

    Attributes
    ----------
    studies : dict of str to StudyResult
        Keyed by :data:`PROTOCOL_STUDIES` names (those that ran).
    specs : dict of str to ControllerSpec
        Tuned controller per controller name (``pd-pd``, ``fuzzy-fuzzy``, ``fuzzy-pd``,
        ``pd-fuzzy``, ``single-pd``); the fuzzy variants carry stage 1's gains.
    wall_time_s : float
        Elapsed time of the whole protocol, s (parallel studies overlap).
    interrupted : bool
        Ctrl-C stopped it; rerun with the same ``study_dir`` to resume.
    settings : dict
        Tuner, seed, budget, disturbance and the other arguments used.
    skipped : dict of str to str
        Studies a safe tuner refused to run (no certified-stable gains in the box), with
        the reason; they have no entry in ``studies`` or ``specs``.
    """

    studies: dict[str, StudyResult]
    specs: dict[str, ControllerSpec]
    wall_time_s: float
    interrupted: bool = False
    settings: dict[str, Any] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def sim_time_s(self) -> float:
        """Simulation time summed over the studies, s."""
        return sum(s.sim_time_s for s in self.studies.values())

    @property
    def tuner_time_s(self) -> float:
        """Tuner time summed over the studies, s."""
        return sum(s.tuner_time_s for s in self.studies.values())

    def gains_toml(self, controller: str) -> str:
        """Tuned gains of ``controller`` in the ``flexjoint simulate --gains`` format."""
        try:
            return self.specs[controller].to_toml()
        except KeyError:
            raise ConfigError(f"no tuned gains for {controller!r} (the protocol did not finish it)") from None

    def write_gains(self, directory: str | Path) -> dict[str, Path]:
        """Write ``<controller>.toml`` for every tuned controller; return the paths."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        out = {}
        for name, spec in self.specs.items():
            p = d / f"{name}.toml"
            p.write_text(spec.to_toml(), encoding="utf-8")
            out[name] = p
        return out

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-safe summary."""
        return {
            "studies": {k: v.to_dict() for k, v in self.studies.items()},
            "gains": {k: v.to_mapping() for k, v in self.specs.items()},
            "wall_time_s": self.wall_time_s,
            "sim_time_s": self.sim_time_s,
            "tuner_time_s": self.tuner_time_s,
            "interrupted": self.interrupted,
            "settings": self.settings,
            "skipped": dict(self.skipped),
        }

    def summary(self) -> str:
        """One line per study."""
        lines = [f"paper protocol ({self.settings.get('tuner')}, seed {self.settings.get('seed')}): "
                 f"{self.wall_time_s:.3g} s wall, simulation {self.sim_time_s:.3g} s, "
                 f"tuner {self.tuner_time_s:.3g} s" + (" — INTERRUPTED" if self.interrupted else "")]
        for name, res in self.studies.items():
            best = "n/a" if not math.isfinite(res.best_cost) else f"{res.best_cost:.5g} rad"
            est = res.best_cost_estimate
            se = res.best_cost_stderr
            rec = ("n/a" if not math.isfinite(est) else f"{est:.5g}" + ("" if se is None else f" ± {se:.2g}")
                   + " rad")
            lines.append(f"  {name:<10} {res.controller:<12} {res.episodes:>4} episodes, recommended: estimated "
                         f"mean J {rec}; best single episode J {best}")
        return "\n".join(lines)


def _run_job(job: Mapping[str, Any]) -> StudyResult:
    """Worker entry point: one study from a picklable description."""
    space = SearchSpace.from_dict(job["space"])
    return run_study(space, job["path"], progress=job["progress"], desc=job["name"],
                     position=job.get("position"), **job["kwargs"])


#: Order in which ready studies of one protocol start (stage 1 first: three studies wait on it).
_PRIORITY = {"stage1": 0, "stage2": 1, "fuzzy-pd": 2, "pd-fuzzy": 3, "single-pd": 4}


def _is_main_guard(node: ast.stmt) -> bool:
    """Whether ``node`` is ``if __name__ == "__main__":`` (either operand order)."""
    if not isinstance(node, ast.If) or not isinstance(node.test, ast.Compare):
        return False
    test = node.test
    if len(test.ops) != 1 or not isinstance(test.ops[0], ast.Eq):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s for s in sides if isinstance(s, ast.Name) and s.id == "__name__"]
    consts = [s for s in sides if isinstance(s, ast.Constant) and s.value == "__main__"]
    return len(names) == 1 and len(consts) == 1


def _unguarded_main_call() -> str | None:
    """The main script's path if this call runs at its top level outside a ``__main__`` guard.

    The ``spawn`` start method imports the main script again in every worker process;
    code at its top level that is not under ``if __name__ == "__main__":`` then runs
    again in each worker. The caller's line in the ``__main__`` module is located on the
    call stack and looked up in the script's syntax tree. Returns ``None`` when the call
    is guarded, comes from an interactive session, ``python -c``, a notebook or a module
    run with ``-m`` whose source cannot be read (spawn does not re-run those), or is not
    made from the main module's top level at all.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path:
        return None
    spec = getattr(main, "__spec__", None)
    if spec is not None and (spec.name == "__main__" or spec.name.endswith(".__main__")):
        return None  # ``python -m package``: spawn does not import a package's __main__ again
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__main__":
            break
        frame = frame.f_back  # type: ignore[assignment]
    if frame is None:
        return None
    line = frame.f_lineno
    try:
        with open(frame.f_code.co_filename, "rb") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError, ValueError):
        return None
    for node in tree.body:
        end = getattr(node, "end_lineno", None) or node.lineno
        if node.lineno <= line <= end:
            guarded = _is_main_guard(node) and any(
                b.lineno <= line <= (getattr(b, "end_lineno", None) or b.lineno) for b in node.body)  # type: ignore[attr-defined]
            return None if guarded else str(path)
    return None


def _in_spawned_import() -> bool:
    """Whether this runs while a spawned worker imports the main script (``__mp_main__``)."""
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == "__mp_main__":
            return True
        frame = frame.f_back  # type: ignore[assignment]
    return False


def _check_spawn_safe() -> None:
    """Refuse a parallel protocol whose worker processes would re-run the calling script."""
    fix = ('put the call under `if __name__ == "__main__":` (see docs/tuning.md), or pass parallel=False')
    if _in_spawned_import():
        raise ConfigError(
            "tune_paper_protocol/tune_protocols was called while a worker process imported the main "
            f"script: the script calls it at its top level without a __main__ guard; {fix}"
        )
    script = _unguarded_main_call()
    if script is not None:
        raise ConfigError(
            f"tune_paper_protocol/tune_protocols with parallel=True is called at the top level of "
            f"{script!r} without an `if __name__ == \"__main__\":` guard: its worker processes are "
            "started with the 'spawn' method, which imports the script again in each of them and would "
            f"run the call again there; {fix}"
        )


def default_workers() -> int:
    """Worker processes for parallel protocols: one per CPU, at least 2.

    The studies are single-threaded (BLAS pinned to one thread). One more process than
    cores (so that the three stage-2 studies could share the cores) was measured slower
    on this 2-core machine: paper + safe-bo protocols, 150 episodes, uniform disturbance,
    172.6 s with 2 workers against 183.9 s with 3 (the extra process slows stage 1, which
    everything waits for).
    """
    import os

    return max(2, os.cpu_count() or 1)


def _run_dag(
    initial: Sequence[dict[str, Any]],
    follow: Any,
    parallel: bool,
    workers: int,
) -> bool:
    """Run studies as their inputs become ready; return whether Ctrl-C stopped the run.

    ``initial`` jobs are ready at once. ``follow(job, result, refusal)`` is called as each
    study ends — ``result`` a :class:`StudyResult`, or ``None`` with ``refusal`` the
    reason when a safe tuner refused to run it (no certified gains) — and returns the
    jobs that become ready. Ready jobs start in ``job["rank"]`` order; at most
    ``workers`` run at once (one at a time, in this process, without ``parallel``).
    """
    from .safe import NoCertifiedGainsError

    ready = sorted(initial, key=lambda j: j["rank"])
    if not parallel:
        while ready:
            job = ready.pop(0)
            try:
                res = _run_job({**job, "position": None})
            except NoCertifiedGainsError as exc:
                ready = sorted(ready + list(follow(job, None, str(exc))), key=lambda j: j["rank"])
                continue
            ready = sorted(ready + list(follow(job, res, None)), key=lambda j: j["rank"])
            if res.interrupted:
                return True
        return False
    interrupted = False
    ctx = multiprocessing.get_context("spawn")
    free_positions = list(range(workers))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        running: dict[Future[StudyResult], tuple[dict[str, Any], int]] = {}
        while ready or running:
            while ready and free_positions and not interrupted:
                job = ready.pop(0)
                pos = free_positions.pop(0)
                running[ex.submit(_run_job, {**job, "position": pos})] = (job, pos)
            if not running:
                break
            try:
                done, _ = wait(set(running), return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:  # the workers got the Ctrl-C too and are saving
                interrupted = True
                ready = []
                continue
            for f in done:
                job, pos = running.pop(f)
                free_positions.append(pos)
                free_positions.sort()
                try:
                    res = f.result()
                except BrokenProcessPool:
                    if interrupted:  # Ctrl-C reached the workers too
                        continue
                    raise StudyError(
                        f"the worker process running study {job['name']!r} died unexpectedly "
                        "(killed, or out of memory); finished episodes are saved, rerun to resume"
                    ) from None
                except NoCertifiedGainsError as exc:
                    new = list(follow(job, None, str(exc)))
                else:
                    interrupted = interrupted or res.interrupted
                    new = list(follow(job, res, None))
                if not interrupted:
                    ready = sorted(ready + new, key=lambda j: j["rank"])
    return interrupted


@dataclass
class _Protocol:
    """Book-keeping of one tuner's protocol while :func:`tune_protocols` runs it."""

    tuner: str
    index: int
    directory: Path | None
    kwargs: dict[str, Any]
    settings: dict[str, Any]
    progress: bool
    studies: dict[str, StudyResult] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    error: str | None = None
    t_end: float = 0.0

    def job(self, name: str, space: SearchSpace, n: int) -> dict[str, Any]:
        return {
            "name": name, "protocol": self.index, "space": space.to_dict(),
            "rank": (self.index, _PRIORITY[name]),
            "path": None if self.directory is None else str(self.directory / _FILES[name]),
            "progress": self.progress, "kwargs": {**self.kwargs, "budget": n},
        }

    def result(self, t0: float, interrupted: bool) -> ProtocolResult:
        order = {n: i for i, n in enumerate(PROTOCOL_STUDIES)}
        studies = dict(sorted(self.studies.items(), key=lambda kv: order[kv[0]]))
        specs: dict[str, ControllerSpec] = {}
        for res in studies.values():
            if res.best_spec is not None and not res.interrupted:
                specs[res.controller] = res.best_spec
        order_c = {c: i for i, c in enumerate(("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy", "single-pd"))}
        specs = dict(sorted(specs.items(), key=lambda kv: order_c[kv[0]]))
        return ProtocolResult(
            studies=studies, specs=specs, wall_time_s=max(self.t_end, t0) - t0,
            interrupted=interrupted, settings=self.settings, skipped=dict(self.skipped),
        )


def tune_protocols(
    tuners: Sequence[str],
    seed: int = 0,
    budget: int = 150,
    disturbance: str | Disturbance = "none",
    study_dirs: Mapping[str, str | Path] | None = None,
    *,
    progress: bool = False,
    parallel: bool = True,
    workers: int | None = None,
    repeats: int = 1,
    noise: str = "fresh",
    tuner_options: Mapping[str, Any] | None = None,
    stage2_budget: int | None = None,
    elsewhere: str = "another study_dir",
    type_reduction: str | None = None,
) -> dict[str, ProtocolResult]:
    """:func:`tune_paper_protocol` for several tuners at once, in one pool of workers.

    The studies of all protocols form one dependency graph (each protocol's stage 2 and
    ablations wait for its stage 1) and share the worker processes: a study starts as
    soon as its inputs exist and a worker is free, stage-1 studies and the first tuner's
    studies first. The results are those of separate :func:`tune_paper_protocol` calls.

    Parameters
    ----------
    tuners : sequence of str
        Distinct tuner names, one protocol each.
    study_dirs : mapping of str to path, optional
        Study directory per tuner (in memory for a tuner not in it).
    workers : int, optional
        Worker processes (default :func:`default_workers`).
    seed, budget, disturbance, progress, parallel, repeats, noise, tuner_options, stage2_budget, elsewhere
    type_reduction
        As for :func:`tune_paper_protocol`, shared by every protocol.

    Returns
    -------
    dict of str to ProtocolResult
        Keyed by tuner, in the order given. A protocol's ``wall_time_s`` runs from the
        common start to the end of its last study.

    Raises
    ------
    StudyError
        If a protocol's stage 1 finds no gains that do not diverge (the other protocols
        are finished first, so their studies are saved).
    """
    t0 = time.perf_counter()
    if parallel:
        _check_spawn_safe()  # before any study directory is made
    names = list(tuners)
    if not names or len(set(names)) != len(names) or not all(isinstance(t, str) for t in names):
        raise ConfigError(f"tuners must be distinct tuner names, got {tuners!r}")
    n_workers = default_workers() if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    dist = Disturbance.from_name(disturbance)
    dirs = dict(study_dirs or {})
    unknown = sorted(set(dirs) - set(names))
    if unknown:
        raise ConfigError(f"study_dirs names tuner(s) not run: {', '.join(map(repr, unknown))}")
    protocols: list[_Protocol] = []
    for i, tuner in enumerate(names):
        directory = None if dirs.get(tuner) is None else Path(dirs[tuner])
        if directory is not None:
            if directory.exists() and not directory.is_dir():
                raise ConfigError(f"study directory {str(directory)!r} is not a directory")
            directory.mkdir(parents=True, exist_ok=True)
        kwargs: dict[str, Any] = {
            "tuner": tuner, "seed": seed, "disturbance": dist, "repeats": repeats, "noise": noise,
            "tuner_options": dict(tuner_options or {}), "elsewhere": elsewhere,
        }
        settings = {
            "tuner": tuner, "seed": seed, "budget": budget, "stage2_budget": stage2_budget or budget,
            "disturbance": dist.to_dict(), "repeats": repeats, "noise": noise,
            "tuner_options": dict(tuner_options or {}),
            "study_dir": None if directory is None else str(directory),
            **({} if type_reduction is None else {"type_reduction": type_reduction}),
        }
        protocols.append(_Protocol(tuner, i, directory, kwargs, settings, progress))

    def follow(job: dict[str, Any], res: StudyResult | None, refusal: str | None) -> list[dict[str, Any]]:
        proto = protocols[job["protocol"]]
        proto.t_end = time.perf_counter()
        name = job["name"]
        if res is None:
            proto.skipped[name] = refusal or "refused"
            if name == "stage1":
                proto.error = f"stage 1 could not run: {proto.skipped[name]}"
            return []
        proto.studies[name] = res
        if name != "stage1" or res.interrupted:
            return []
        gains = res.best_spec
        if gains is None:
            proto.error = "stage 1 found no gains that do not diverge; raise the budget or change the seed"
            return []
        return [proto.job(n, fuzzy_space(STUDY_CONTROLLERS[n], gains), stage2_budget or budget)
                for n in ("stage2", "fuzzy-pd", "pd-fuzzy")]

    def fuzzy_space(controller: str, gains: Any) -> SearchSpace:
        space = flr_space(controller, gains)
        return space if type_reduction is None else with_footprint(space, type_reduction)

    if type_reduction is not None:
        from ..fuzzy_it2 import check_type_reduction

        check_type_reduction("type_reduction", type_reduction)

    initial = [job for proto in protocols
               for job in (proto.job("stage1", default_space("pd-pd"), budget),
                           proto.job("single-pd", default_space("single-pd"), budget))]
    interrupted = _run_dag(initial, follow, parallel, n_workers)
    if not interrupted:
        for proto in protocols:
            if proto.error is not None:
                raise StudyError(proto.error if len(protocols) == 1 else f"tuner {proto.tuner!r}: {proto.error}")
    return {proto.tuner: proto.result(t0, interrupted) for proto in protocols}


def tune_paper_protocol(
    tuner: str = DEFAULT_TUNER,
    seed: int = 0,
    budget: int = 150,
    disturbance: str | Disturbance = "none",
    study_dir: str | Path | None = None,
    *,
    progress: bool = False,
    parallel: bool = True,
    repeats: int = 1,
    noise: str = "fresh",
    tuner_options: Mapping[str, Any] | None = None,
    stage2_budget: int | None = None,
    elsewhere: str = "another study_dir",
    workers: int | None = None,
    type_reduction: str | None = None,
) -> ProtocolResult:
    """Run stage 1 → stage 2 and the ablations (see the module table).

    Parameters
    ----------
    tuner : str
        Tuner of every study (default :data:`DEFAULT_TUNER`, ``safe-bo``; ``paper`` is the paper's GP-UCB).
    seed : int
        Study seed shared by every study.
    budget : int
        Episodes per study (the paper's 150).
    disturbance : str or Disturbance
        Disturbance during tuning (the paper's episodes carry ``"uniform"`` noise).
    study_dir : str or Path, optional
        Directory for the resumable study files; in memory if ``None``.
    progress : bool
        Progress bars on standard error.
    parallel : bool
        Worker processes (``False``: one study after another, in this process).
    repeats, noise, tuner_options
        Passed to every :class:`~flexjoint.tuning.study.Study`.
    stage2_budget : int, optional
        Budget of the FLR studies if different from ``budget``.
    elsewhere : str
        How error messages about a study file name the fix (see
        :class:`~flexjoint.tuning.study.Study`); ``reproduce`` says ``--output``.
    workers : int, optional
        Worker processes with ``parallel`` (default :func:`default_workers`);
        :func:`tune_protocols` runs several protocols in one pool.
    type_reduction : {"km", "nt"}, optional
        Interval type-2 regulators (docs/type2.md): stage 2 and the ablations tune the FLR
        bounds together with the footprint (:func:`~flexjoint.tuning.space.with_footprint`);
        ``None`` (default): type-1.

    Returns
    -------
    ProtocolResult

    Raises
    ------
    StudyError
        If stage 1 finds no gains that do not diverge.
    """
    results = tune_protocols(
        [tuner], seed, budget, disturbance,
        None if study_dir is None else {tuner: study_dir},
        progress=progress, parallel=parallel, workers=workers, repeats=repeats, noise=noise,
        tuner_options=tuner_options, stage2_budget=stage2_budget, elsewhere=elsewhere,
        type_reduction=type_reduction,
    )
    return results[tuner]
