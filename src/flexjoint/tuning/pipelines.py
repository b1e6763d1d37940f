"""The paper's tuning protocol (SPEC.md §5) as one call.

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
is done (two workers, ``stage2`` first). With a ``study_dir`` every study is a
resumable SQLite file there (``stage1_pd-pd.sqlite``, …); rerunning resumes them.

Worker processes are started with the ``spawn`` method: a script calling
:func:`tune_paper_protocol` with ``parallel=True`` needs the usual
``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import math
import multiprocessing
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
from .space import SearchSpace, default_space, flr_space
from .study import StudyResult, run_study
from .tuners import DEFAULT_TUNER

__all__ = ["PROTOCOL_STUDIES", "STUDY_CONTROLLERS", "ProtocolResult", "tune_paper_protocol"]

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
            lines.append(f"  {name:<10} {res.controller:<12} {res.episodes:>4} episodes, best J {best}")
        return "\n".join(lines)


def _run_job(job: Mapping[str, Any]) -> StudyResult:
    """Worker entry point: one study from a picklable description."""
    space = SearchSpace.from_dict(job["space"])
    return run_study(space, job["path"], progress=job["progress"], desc=job["name"],
                     position=job.get("position"), **job["kwargs"])


def _run_jobs(
    jobs: Sequence[dict[str, Any]], parallel: bool, skipped: dict[str, str]
) -> tuple[dict[str, StudyResult], bool]:
    """Run studies; a study a safe tuner refuses (no certified gains) goes to ``skipped``."""
    from .safe import NoCertifiedGainsError

    results: dict[str, StudyResult] = {}
    interrupted = False
    if not parallel or len(jobs) == 1:
        for job in jobs:
            try:
                res = _run_job({**job, "position": None})
            except NoCertifiedGainsError as exc:
                skipped[job["name"]] = str(exc)
                continue
            results[job["name"]] = res
            if res.interrupted:
                return results, True
        return results, False
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        futs: dict[Future[StudyResult], str] = {}
        for i, job in enumerate(jobs):
            futs[ex.submit(_run_job, {**job, "position": i % 2})] = job["name"]
        pending = set(futs)
        while pending:
            try:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
            except KeyboardInterrupt:
                interrupted = True
                continue
            for f in done:
                try:
                    res = f.result()
                except BrokenProcessPool:
                    if interrupted:  # Ctrl-C reached the workers too
                        continue
                    raise StudyError(
                        f"the worker process running study {futs[f]!r} died unexpectedly "
                        "(killed, or out of memory); finished episodes are saved, rerun to resume"
                    ) from None
                except NoCertifiedGainsError as exc:
                    skipped[futs[f]] = str(exc)
                    continue
                results[futs[f]] = res
                interrupted = interrupted or res.interrupted
    return results, interrupted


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
        Two worker processes (``False``: one study after another, in this process).
    repeats, noise, tuner_options
        Passed to every :class:`~flexjoint.tuning.study.Study`.
    stage2_budget : int, optional
        Budget of the FLR studies if different from ``budget``.
    elsewhere : str
        How error messages about a study file name the fix (see
        :class:`~flexjoint.tuning.study.Study`); ``reproduce`` says ``--output``.

    Returns
    -------
    ProtocolResult

    Raises
    ------
    StudyError
        If stage 1 finds no gains that do not diverge.
    """
    t0 = time.perf_counter()
    dist = Disturbance.from_name(disturbance)
    directory = None if study_dir is None else Path(study_dir)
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
        "tuner_options": dict(tuner_options or {}), "study_dir": None if directory is None else str(directory),
    }

    def job(name: str, space: SearchSpace, n: int) -> dict[str, Any]:
        return {
            "name": name, "space": space.to_dict(),
            "path": None if directory is None else str(directory / _FILES[name]),
            "progress": progress, "kwargs": {**kwargs, "budget": n},
        }

    phase_a = [job("stage1", default_space("pd-pd"), budget),
               job("single-pd", default_space("single-pd"), budget)]
    skipped: dict[str, str] = {}
    studies, interrupted = _run_jobs(phase_a, parallel, skipped)
    specs: dict[str, ControllerSpec] = {}
    for name in ("stage1", "single-pd"):
        res = studies.get(name)
        if res is not None and res.best_spec is not None and not res.interrupted:
            specs[res.controller] = res.best_spec
    if not interrupted:
        if "stage1" not in studies:
            raise StudyError(f"stage 1 could not run: {skipped.get('stage1', 'unknown reason')}")
        stage1 = studies["stage1"]
        gains = stage1.best_spec
        if gains is None:
            raise StudyError("stage 1 found no gains that do not diverge; raise the budget or change the seed")
        n2 = stage2_budget or budget
        phase_b = [job(name, flr_space(STUDY_CONTROLLERS[name], gains), n2)
                   for name in ("stage2", "fuzzy-pd", "pd-fuzzy")]
        more, interrupted = _run_jobs(phase_b, parallel, skipped)
        studies.update(more)
        for name in ("stage2", "fuzzy-pd", "pd-fuzzy"):
            res = more.get(name)
            if res is not None and res.best_spec is not None and not res.interrupted:
                specs[res.controller] = res.best_spec
    order = {n: i for i, n in enumerate(PROTOCOL_STUDIES)}
    studies = dict(sorted(studies.items(), key=lambda kv: order[kv[0]]))
    order_c = {c: i for i, c in enumerate(("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy", "single-pd"))}
    specs = dict(sorted(specs.items(), key=lambda kv: order_c[kv[0]]))
    return ProtocolResult(
        studies=studies, specs=specs, wall_time_s=time.perf_counter() - t0,
        interrupted=interrupted, settings=settings, skipped=skipped,
    )
