"""Studies: the tuning loop with seeds, durable storage, resume and progress.

A :class:`Study` runs ``budget`` episodes: it asks the tuner for parameters, derives
each episode's disturbance seeds (:func:`~flexjoint.tuning.objective.episode_seeds`),
evaluates the :class:`~flexjoint.tuning.objective.Objective`, tells the tuner, and
commits the finished episode to an SQLite file **at once** (one transaction per
episode, or per generation for tuners that ask in batches).

Reopening the same path resumes: the stored episodes are replayed into a fresh tuner
(:meth:`~flexjoint.tuning.tuners.Tuner.restore`; never re-simulated), and the study
continues to its budget. A study killed at any point (even SIGKILL) loses at most the
episode in flight, which is re-run identically on resume, so a resumed study equals an
uninterrupted one bit for bit. Ctrl-C stops cleanly: everything finished is saved and
the result says ``interrupted``.

Storage (schema version 1)
--------------------------
``study`` (one row): ``controller, space (JSON), tuner, tuner_options (JSON), seed,
budget, config (JSON: disturbance, reference, sim, plant, penalty, repeats, noise),
flexjoint_version, schema_version, created``.

``trials`` (one row per finished episode): ``idx`` (episode index, 0-based, primary
key), ``params`` (JSON of the free parameters, full float precision), ``cost`` (raw
``J`` in rad, NULL if diverged), ``objective`` (the finite value told to the tuner),
``diverged`` (0/1), ``seed`` (first repeat's disturbance seed), ``seeds`` and ``costs``
(JSON lists, one per repeat, ``null`` for a diverged repeat), ``wall_time_s``,
``sim_time_s``, ``tuner_time_s``, ``tuner_state`` (JSON snapshot for a fast resume, or
NULL), ``created`` (UTC ISO 8601). When the tuner recommends a parameter set
(:meth:`~flexjoint.tuning.tuners.Tuner.recommend`), ``tuner_state`` is
``{"recommended": {...}, "estimate": [mean, stderr] or null, "tuner_state": <snapshot or
null>}`` for the last episode of each step, so a study read back (:func:`load_study`) knows
the recommendation without the tuner.

The recommendation
------------------
:attr:`StudyResult.best_params` is the **recommended** parameter set, the one with the
best *estimated mean* cost: the tuner's recommendation if it makes one (``safe-bo``:
the evaluated parameter set with the lowest posterior-mean cost), else the best
episode. :attr:`StudyResult.best_cost` stays the lowest single episode.
:attr:`StudyResult.best_cost_estimate` is its estimated mean cost and
:attr:`StudyResult.best_cost_stderr` the standard error: the tuner's own model estimate
when it gives one (``safe-bo``'s noise-aware search: the Gaussian process's posterior
mean of the cost at the recommendation, pooling every episode near it), otherwise the
average of every episode (all repeats) run with exactly the recommended parameters, with
standard error ``0`` when the objective is deterministic (no random disturbance), the
sample standard deviation over ``sqrt(n)`` for ``n >= 2`` distinct disturbance
realizations, and ``None`` (JSON ``null``) with a single realization.

The file uses SQLite's WAL journal with ``synchronous=NORMAL``: a committed episode
survives the process being killed; after a power failure the last few episodes may be
lost (they are simply run again on resume).

Locking: a study holds an exclusive advisory lock (``flock``) on ``PATH.lock`` while
open. The operating system drops it when the process ends, however it ends, so a
stale lock cannot block a later run; a second process opening the same study gets a
:class:`~flexjoint.errors.StudyError` naming the holder's pid. Readers
(:func:`load_study`, :func:`export_csv`) need no lock. The lock file is never followed
through a symbolic link (``O_NOFOLLOW``); a study path that is a link to an existing file
is followed (the lock then sits next to the real file), a link to nothing is refused, and
an existing empty file is refused rather than adopted. A new study file is written
complete in one step (temporary file, then linked into place), so it is never empty.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import errno
import functools
import json
import math
import os
import sqlite3
import stat
import sys
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .._validate import check_count
from ..controllers import ControllerSpec
from ..disturbances import Disturbance
from ..errors import ConfigError, StudyError
from ..plant import PlantParams
from ..references import Reference
from ..simulate import SimConfig
from .objective import (
    MAX_BUDGET,
    MAX_REPEATS,
    NOISE_MODES,
    Objective,
    check_study_seed,
    episode_seeds,
    tuner_seed,
)
from .space import SearchSpace
from .tuners import DEFAULT_TUNER, Tuner, make_tuner

__all__ = [
    "SCHEMA_VERSION",
    "Recommendation",
    "Study",
    "StudyResult",
    "StudyVersionWarning",
    "export_csv",
    "load_study",
    "run_study",
]

#: Version of the SQLite layout.
SCHEMA_VERSION = 1
#: How error messages tell the user to pick another study file (``flexjoint tune``'s option).
DEFAULT_ELSEWHERE = "another --study path"


class StudyVersionWarning(UserWarning):
    """A study written by another flexjoint version (same schema) is being resumed."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS study (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    controller TEXT NOT NULL,
    space TEXT NOT NULL,
    tuner TEXT NOT NULL,
    tuner_options TEXT NOT NULL,
    seed INTEGER NOT NULL,
    budget INTEGER NOT NULL,
    config TEXT NOT NULL,
    flexjoint_version TEXT NOT NULL,
    schema_version INTEGER NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    idx INTEGER PRIMARY KEY,
    params TEXT NOT NULL,
    cost REAL,
    objective REAL NOT NULL,
    diverged INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    seeds TEXT NOT NULL,
    costs TEXT NOT NULL,
    wall_time_s REAL NOT NULL,
    sim_time_s REAL NOT NULL,
    tuner_time_s REAL NOT NULL,
    tuner_state TEXT,
    created TEXT NOT NULL
);
"""


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _version() -> str:
    from .. import __version__

    return __version__


def _dumps(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, allow_nan=False, separators=(",", ":"))


def _finite_or_none(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _same_params(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    return a.keys() == b.keys() and all(float(a[k]) == float(b[k]) for k in a)


def _random_costs(config: Mapping[str, Any]) -> bool:
    """Whether episode costs depend on the disturbance seed (a random disturbance)."""
    dist = config.get("disturbance")
    if not isinstance(dist, Mapping):
        return True  # unknown: do not claim the estimate is exact
    return Disturbance(**dist).is_random


def _estimate(costs: list[float], seeds: list[int], random: bool) -> tuple[float, float | None]:
    """Mean cost and its standard error from per-repeat samples (see the module notes)."""
    if not costs:
        return math.inf, None
    if not all(math.isfinite(c) for c in costs):
        return math.inf, None
    if not random:
        return float(np.mean(costs)), 0.0
    distinct: dict[int, float] = {}
    for c, sd in zip(costs, seeds, strict=True):
        distinct.setdefault(sd, c)  # the same seed is the same realization
    vals = np.array(list(distinct.values()))
    est = float(np.mean(vals))
    if vals.size < 2:
        return est, None
    return est, float(np.std(vals, ddof=1) / math.sqrt(vals.size))


@dataclass(frozen=True)
class Recommendation:
    """The parameter set a study recommends: the one with the best estimated mean cost.

    Attributes
    ----------
    params : dict
        Free parameters.
    full : dict
        Free and fixed parameters (gain names).
    episodes : tuple of int
        Episodes run with exactly these parameters.
    cost_estimate : float
        Estimated mean cost, rad: the tuner's model estimate if it gives one, else
        :attr:`episodes_mean`. Chosen for being low, the estimate is slightly optimistic;
        an evaluation on fresh disturbance seeds is unbiased.
    cost_stderr : float or None
        Its standard error, rad (``None`` when not estimable).
    estimate_source : {"model", "episodes"}
        Where the estimate comes from.
    episodes_mean : float
        Average raw cost of the recommendation's own episodes over all repeats, rad
        (``inf`` if one diverged).
    episodes_stderr : float or None
        Its standard error: 0 for a deterministic objective, ``None`` with fewer than two
        distinct disturbance realizations.
    n_samples : int
        Episodes × repeats run with the recommendation.
    source : {"tuner", "best episode"}
        Whether the tuner recommended it or it is the best single episode.
    """

    params: dict[str, float]
    full: dict[str, float]
    episodes: tuple[int, ...]
    cost_estimate: float
    cost_stderr: float | None
    estimate_source: str
    episodes_mean: float
    episodes_stderr: float | None
    n_samples: int
    source: str


# ------------------------------------------------------------------------ lock
#: Never follow a symbolic link when opening a lock file (0 where the flag does not exist).
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class _Lock:
    """Exclusive advisory lock on ``PATH.lock`` (flock), released when the process ends.

    ``db_path`` is the study file with symbolic links resolved (SQLite keeps its ``-wal``
    and ``-shm`` files next to the real file, so the lock lives there too); ``shown`` is
    the path as the user gave it, for messages. The lock file is opened without following
    a symbolic link (``O_NOFOLLOW``): a link, a directory, a special file or a file with
    other hard links at ``PATH.lock`` is refused, so taking the lock never truncates a
    file elsewhere.
    """

    def __init__(self, db_path: Path, elsewhere: str = DEFAULT_ELSEWHERE, shown: str | None = None) -> None:
        self.path = db_path.with_name(db_path.name + ".lock")
        self.elsewhere = elsewhere
        self.shown = str(db_path) if shown is None else shown
        # Messages name the lock file as the user would: next to the path they gave,
        # unless that path is a link (the lock then lives next to the real file).
        self.shown_lock = str(self.path) if Path(self.shown).is_symlink() else f"{self.shown}.lock"
        self._fd: int | None = None

    def _refuse(self, problem: str) -> StudyError:
        return StudyError(
            f"cannot create lock file {self.shown_lock!r}: {problem}; remove it or choose {self.elsewhere}"
        )

    def _cannot_write(self, exc: OSError) -> StudyError:
        """The lock could not be created for a reason that removing nothing would fix."""
        where = repr(str(Path(self.shown_lock).parent))
        need = "a study writes its episodes and a lock file next to it, so it needs a writable directory"
        if exc.errno == errno.EROFS:
            problem = f"the directory {where} is on a read-only file system; {need}"
        elif exc.errno in (errno.EACCES, errno.EPERM):
            problem = f"no permission to create files in the directory {where}; {need}"
        elif exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
            problem = f"the disk holding {where} is full; free some space"
        else:
            return self._refuse(str(exc.strerror or exc))
        return StudyError(
            f"cannot create lock file {self.shown_lock!r}: {problem}; copy the study to a writable "
            f"directory or choose {self.elsewhere} (reading a study needs no lock: "
            "flexjoint.tuning.load_study)"
        )

    def _open(self, flags: int) -> int:
        if self.path.is_symlink():
            raise self._refuse("it is a symbolic link (flexjoint does not follow it)")
        try:
            fd = os.open(self.path, flags | _O_NOFOLLOW, 0o644)
        except OSError as exc:
            if isinstance(exc, FileExistsError):
                raise
            if exc.errno == errno.ELOOP:  # became a link after the check above
                raise self._refuse("it is a symbolic link (flexjoint does not follow it)") from None
            raise self._cannot_write(exc) from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink > 1:
            os.close(fd)
            what = "not a regular file" if not stat.S_ISREG(st.st_mode) else "it has other hard links"
            raise self._refuse(what)
        return fd

    def acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - non-POSIX: O_EXCL lock file
            self._acquire_excl()
            return
        while True:
            fd = self._open(os.O_RDWR | os.O_CREAT)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = ""
                with contextlib.suppress(OSError, ValueError):
                    holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
                os.close(fd)
                who = f" (pid {holder})" if holder else ""
                raise StudyError(
                    f"study {self.shown!r} is open in another process{who}; "
                    f"wait for it to finish or use {self.elsewhere}"
                ) from None
            # The holder may have removed the file between our open and flock; retry then.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._fd = fd

    def _acquire_excl(self) -> None:  # pragma: no cover - non-POSIX fallback
        try:
            fd = self._open(os.O_RDWR | os.O_CREAT | os.O_EXCL)
        except FileExistsError:
            raise StudyError(
                f"study lock {str(self.path)!r} exists: another process has the study open "
                "(delete the .lock file if no process does)"
            ) from None
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            os.close(self._fd)
        self._fd = None


# ---------------------------------------------------------------------- result
@dataclass(frozen=True)
class StudyResult:
    """The record of a study (finished, interrupted or partially run).

    Attributes
    ----------
    controller, tuner : str
        Controller and tuner names.
    seed, budget : int
        Study seed and budget.
    space : SearchSpace
        Search space.
    params : tuple of dict
        Free parameters of every episode, in order.
    cost : ndarray, shape (N,)
        Raw cost ``J`` per episode (rad), ``inf`` where diverged.
    objective : ndarray, shape (N,)
        Finite, penalized value the tuner was told.
    diverged : ndarray of bool, shape (N,)
    stable : ndarray of bool, shape (N,) or None
        Whether the analysis finds the linearized sampled-data loop stable both in the
        simulator (its own one-period map) and under the exact zero-order hold (the
        machine's loop): the larger spectral radius is below 1
        (:func:`flexjoint.analysis.is_stable_batch`); ``None`` if the analysis was not
        available.
    seeds : ndarray of int64, shape (N,)
        First disturbance seed of every episode.
    wall_time, sim_time, tuner_time : ndarray, shape (N,)
        Per-episode wall time, simulation time and tuner (ask + tell) time, s.
    interrupted : bool
        The run stopped before the budget (Ctrl-C).
    path : str or None
        Study file.
    config : dict
        Disturbance, reference, simulation settings, penalty, repeats and noise mode.
    recommended : dict or None
        The free parameters the tuner recommends (``None``: the tuner makes no
        recommendation; the best episode is recommended).
    recommended_estimate : (float, float or None) or None
        The tuner's model estimate of the recommendation's mean cost and its standard
        error, rad, if it gives one.
    repeat_costs, repeat_seeds : tuple of tuple
        Per episode, the raw cost (rad, ``inf`` if diverged) and disturbance seed of every
        repeat.
    """

    controller: str
    tuner: str
    seed: int
    budget: int
    space: SearchSpace
    params: tuple[dict[str, float], ...]
    cost: NDArray[np.float64]
    objective: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    stable: NDArray[np.bool_] | None
    seeds: NDArray[np.int64]
    wall_time: NDArray[np.float64]
    sim_time: NDArray[np.float64]
    tuner_time: NDArray[np.float64]
    interrupted: bool = False
    path: str | None = None
    config: dict[str, Any] = field(default_factory=dict)
    recommended: dict[str, float] | None = None
    recommended_estimate: tuple[float, float | None] | None = None
    repeat_costs: tuple[tuple[float, ...], ...] = ()
    repeat_seeds: tuple[tuple[int, ...], ...] = ()

    @property
    def episodes(self) -> int:
        """Number of finished episodes."""
        return len(self.params)

    @property
    def best_index(self) -> int | None:
        """Episode with the lowest raw cost among those that did not diverge."""
        if not self.episodes:
            return None
        ok = np.flatnonzero(~self.diverged & np.isfinite(self.cost))
        if ok.size == 0:
            return None
        return int(ok[np.argmin(self.cost[ok])])

    @property
    def best_cost(self) -> float:
        """Lowest raw cost ``J`` of a single episode (rad); ``inf`` if every episode diverged."""
        i = self.best_index
        return math.inf if i is None else float(self.cost[i])

    @functools.cached_property
    def recommendation(self) -> Recommendation | None:
        """The recommended parameter set (best estimated mean cost), or ``None``.

        The tuner's recommendation when it makes one, else the best episode's parameters;
        ``None`` when no episode finished without diverging.
        """
        free: dict[str, float] | None = None
        source = "best episode"
        model = None
        if self.recommended is not None and any(_same_params(p, self.recommended) for p in self.params):
            free, source, model = dict(self.recommended), "tuner", self.recommended_estimate
        elif self.best_index is not None:
            free = dict(self.params[self.best_index])
        if free is None:
            return None
        episodes = tuple(i for i, p in enumerate(self.params) if _same_params(p, free))
        costs: list[float] = []
        seeds: list[int] = []
        for i in episodes:
            c = self.repeat_costs[i] if i < len(self.repeat_costs) else (float(self.cost[i]),)
            sd = self.repeat_seeds[i] if i < len(self.repeat_seeds) else (int(self.seeds[i]),) * len(c)
            costs.extend(float(v) for v in c)
            seeds.extend(int(v) for v in sd)
        mean, stderr = _estimate(costs, seeds, _random_costs(self.config))
        est, se, where = (mean, stderr, "episodes") if model is None else (model[0], model[1], "model")
        return Recommendation(params=free, full=self.space.full(free), episodes=episodes,
                              cost_estimate=est, cost_stderr=se, estimate_source=where, episodes_mean=mean,
                              episodes_stderr=stderr, n_samples=len(costs), source=source)

    @property
    def best_params(self) -> dict[str, float] | None:
        """The recommended free and fixed parameters (gain names), or ``None``."""
        rec = self.recommendation
        return None if rec is None else dict(rec.full)

    @property
    def best_spec(self) -> ControllerSpec | None:
        """The recommended parameters as a :class:`ControllerSpec`, or ``None``."""
        rec = self.recommendation
        return None if rec is None else self.space.spec(rec.params)

    @property
    def best_cost_estimate(self) -> float:
        """Estimated mean cost of the recommendation (rad): the average of its episodes."""
        rec = self.recommendation
        return math.inf if rec is None else rec.cost_estimate

    @property
    def best_cost_stderr(self) -> float | None:
        """Standard error of :attr:`best_cost_estimate` (rad), ``None`` if not estimable."""
        rec = self.recommendation
        return None if rec is None else rec.cost_stderr

    @property
    def best_episode_params(self) -> dict[str, float] | None:
        """Free and fixed parameters of the best single episode, or ``None``."""
        i = self.best_index
        return None if i is None else self.space.full(self.params[i])

    @property
    def best_so_far(self) -> NDArray[np.float64]:
        """Running minimum of the raw cost (``inf`` until an episode does not diverge)."""
        c = np.where(self.diverged, np.inf, self.cost)
        return np.minimum.accumulate(c) if c.size else c

    @property
    def unstable(self) -> NDArray[np.bool_]:
        """Episodes that diverged or whose loop the analysis finds unstable."""
        if self.stable is None:
            return self.diverged.copy()
        return self.diverged | ~self.stable

    @property
    def unstable_episodes(self) -> int:
        """Count of :attr:`unstable` episodes."""
        return int(self.unstable.sum())

    @property
    def wall_time_s(self) -> float:
        """Total per-episode wall time over all sessions, s."""
        return float(self.wall_time.sum())

    @property
    def sim_time_s(self) -> float:
        """Total simulation time, s."""
        return float(self.sim_time.sum())

    @property
    def tuner_time_s(self) -> float:
        """Total tuner time (asks and tells), s."""
        return float(self.tuner_time.sum())

    def gains(self) -> NDArray[np.float64]:
        """Packed gains of every episode, shape ``(N, P)`` (14 for the paper's controllers, 12 n for an arm)."""
        return self.space.gains_array(list(self.params))

    def to_dict(self, history: bool = False) -> dict[str, Any]:
        """Strict-JSON-safe summary (``null`` for non-finite numbers); ``history`` adds per-episode lists."""
        rec = self.recommendation
        out: dict[str, Any] = {
            "best_cost": _finite_or_none(self.best_cost),
            "best_params": self.best_params,
            "best_cost_estimate": None if rec is None else _finite_or_none(rec.cost_estimate),
            "best_cost_stderr": None if rec is None else rec.cost_stderr,
            "episodes": self.episodes,
            "unstable_episodes": self.unstable_episodes,
            "wall_time_s": self.wall_time_s,
            "sim_time_s": self.sim_time_s,
            "tuner_time_s": self.tuner_time_s,
            "diverged_episodes": int(self.diverged.sum()),
            "stability_checked": self.stable is not None,
            "best_episode": self.best_index,
            "best_episode_params": self.best_episode_params,
            "best_cost_estimate_source": None if rec is None else rec.estimate_source,
            "recommendation_source": None if rec is None else rec.source,
            "recommended_episodes": None if rec is None else list(rec.episodes),
            "recommended_episodes_cost_mean": None if rec is None else _finite_or_none(rec.episodes_mean),
            "controller": self.controller,
            "tuner": self.tuner,
            "seed": self.seed,
            "budget": self.budget,
            "interrupted": self.interrupted,
            "study": self.path,
            "space": self.space.to_dict(),
            "config": self.config,
        }
        if history:
            out["history"] = {
                "params": [dict(p) for p in self.params],
                "cost": [_finite_or_none(float(c)) for c in self.cost],
                "objective": [float(v) for v in self.objective],
                "diverged": [bool(v) for v in self.diverged],
                "stable": None if self.stable is None else [bool(v) for v in self.stable],
                "seed": [int(s) for s in self.seeds],
                "best_so_far": [_finite_or_none(float(c)) for c in self.best_so_far],
            }
        return out

    def to_json(self, path: str | Path, history: bool = True) -> Path:
        """Write :meth:`to_dict` as JSON."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(history), indent=2, allow_nan=False) + "\n", "utf-8")
        return p

    def to_toml(self) -> str:
        """The recommended gains in the ``flexjoint simulate --gains`` TOML format."""
        spec = self.best_spec
        if spec is None:
            raise StudyError("the study has no episode that did not diverge; no gains to write")
        return spec.to_toml()

    def to_csv(self, path: str | Path, timing: bool = False) -> Path:
        """One row per episode: index, free parameters, costs, flags, seed, best so far.

        The file is the same bytes for the same study (the measured durations differ from
        run to run, so they are left out); ``timing=True`` adds the per-episode columns
        ``wall_time_s, sim_time_s, tuner_time_s`` before ``best_so_far``.
        """
        p = Path(path)
        names = self.space.names
        best = self.best_so_far
        unstable = self.unstable
        times = ["wall_time_s", "sim_time_s", "tuner_time_s"] if timing else []
        with p.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["episode", *names, "cost", "objective", "diverged", "stable", "unstable",
                        "seed", *times, "best_so_far"])
            for i, prm in enumerate(self.params):
                measured = ([repr(float(self.wall_time[i])), repr(float(self.sim_time[i])),
                             repr(float(self.tuner_time[i]))] if timing else [])
                w.writerow([
                    i, *(repr(prm[n]) for n in names),
                    repr(float(self.cost[i])) if math.isfinite(self.cost[i]) else "",
                    repr(float(self.objective[i])), int(self.diverged[i]),
                    "" if self.stable is None else int(self.stable[i]), int(unstable[i]),
                    int(self.seeds[i]), *measured,
                    repr(float(best[i])) if math.isfinite(best[i]) else "",
                ])
        return p

    def summary(self) -> str:
        """A few readable lines."""
        state = "interrupted" if self.interrupted else "done"
        joints = getattr(self.space, "n", None)  # an n-link arm's space
        what = self.controller if joints is None else f"{self.controller} on a {joints}-link arm ({self.space.dim}-D)"
        lines = [
            f"study {self.path or '(in memory)'}: {what}, tuner {self.tuner}, seed {self.seed}"
            f" — {self.episodes}/{self.budget} episodes ({state})",
        ]
        rec = self.recommendation
        if self.best_index is None or rec is None:
            lines.append("  no episode finished without diverging")
        else:
            se = "" if rec.cost_stderr is None else f" ± {rec.cost_stderr:.3g}"
            how = ("the tuner's model" if rec.estimate_source == "model"
                   else f"its {rec.n_samples} episode(s)")
            lines.append(f"  recommended ({rec.source}): estimated mean J = {rec.cost_estimate:.6g}{se} rad "
                         f"from {how}; {rec.n_samples} episode(s) run with it")
            lines.append("  recommended params: " + ", ".join(f"{k} = {v:.6g}" for k, v in rec.full.items()))
            lines.append(f"  best single episode J = {self.best_cost:.6g} rad (episode {self.best_index})")
        checked = "" if self.stable is not None else " (stability analysis unavailable)"
        lines.append(
            f"  unstable episodes {self.unstable_episodes} (diverged {int(self.diverged.sum())}){checked}"
        )
        lines.append(
            f"  wall time {self.wall_time_s:.3g} s: simulation {self.sim_time_s:.3g} s, "
            f"tuner {self.tuner_time_s:.3g} s"
        )
        return "\n".join(lines)


def _stability(
    space: SearchSpace, gains: NDArray[np.float64], cfg: SimConfig, plant: PlantParams, ref: Reference
) -> NDArray[np.bool_] | None:
    """``is_stable_batch`` of the analysis module (both maps), or ``None`` where there is none.

    ``None`` for a controller family the analysis has no linearization of (a user law).
    """
    if gains.shape[0] == 0:
        return np.zeros(0, dtype=np.bool_)
    from ..baselines import BASELINES
    from ..controllers import CASCADE
    from ..families import controller_family

    family = controller_family(space.controller)
    if family is not CASCADE and family.name not in BASELINES:
        return None
    try:
        from ..analysis import is_stable_batch
    except ImportError:  # pragma: no cover - analysis is part of the package
        return None
    set_point = ref.amplitude if ref.kind == "step" else 1.0
    return np.asarray(
        is_stable_batch(
            space.controller, gains, plant=plant, set_point=set_point, method=cfg.discretization,
            maps="both", control_period=cfg.control_period, dt=cfg.dt, e_domain=cfg.e_domain,
            de_domain=cfg.de_domain,
        ),
        dtype=np.bool_,
    )


# --------------------------------------------------------------------- storage
def _connect(path: Path | None, readonly: bool = False, elsewhere: str = DEFAULT_ELSEWHERE) -> sqlite3.Connection:
    try:
        if path is None:
            conn = sqlite3.connect(":memory:", isolation_level=None)
        elif readonly:
            conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, isolation_level=None)
        else:
            conn = sqlite3.connect(str(path), isolation_level=None, timeout=10.0)
        if path is not None and path.exists() and path.stat().st_size > 0:
            _check_file(path, elsewhere)
        conn.execute("SELECT name FROM sqlite_master LIMIT 1").fetchall()
        if not readonly:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
    except sqlite3.DatabaseError as exc:
        raise StudyError(
            f"{str(path)!r} is not a flexjoint study (SQLite: {exc}); choose {elsewhere}"
        ) from None
    return conn


def _check_file(path: Path, elsewhere: str = DEFAULT_ELSEWHERE) -> None:
    """Refuse a foreign or damaged SQLite file before changing anything in it.

    The check connection is ``immutable`` (no lock, no journal or ``-shm`` file), so a
    refused file is left byte-identical.
    """
    check = sqlite3.connect(f"{path.resolve().as_uri()}?immutable=1", uri=True)
    try:
        tables = {r[0] for r in check.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and not {"study", "trials"} <= tables:
            raise StudyError(
                f"{str(path)!r} is an SQLite file but not a flexjoint study; choose {elsewhere}"
            )
        if tables:
            row = check.execute("PRAGMA quick_check").fetchone()
            if row is None or row[0] != "ok":
                raise StudyError(
                    f"{str(path)!r} is a damaged study (SQLite quick_check: {row[0] if row else '?'}); "
                    f"restore it or choose {elsewhere}"
                )
    finally:
        check.close()


def _read_definition(
    conn: sqlite3.Connection, where: str, elsewhere: str = DEFAULT_ELSEWHERE
) -> dict[str, Any] | None:
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as exc:
        raise StudyError(f"{where} is not a flexjoint study (SQLite: {exc})") from None
    if not tables:
        return None
    if not {"study", "trials"} <= tables:
        raise StudyError(f"{where} is an SQLite file but not a flexjoint study; choose {elsewhere}")
    try:
        row = conn.execute(
            "SELECT controller, space, tuner, tuner_options, seed, budget, config, "
            "flexjoint_version, schema_version, created FROM study WHERE id = 1"
        ).fetchone()
    except sqlite3.DatabaseError as exc:
        raise StudyError(f"{where} has a damaged study table (SQLite: {exc})") from None
    if row is None:
        return None
    keys = ("controller", "space", "tuner", "tuner_options", "seed", "budget", "config",
            "flexjoint_version", "schema_version", "created")
    d = dict(zip(keys, row, strict=True))
    if d["schema_version"] != SCHEMA_VERSION:
        raise StudyError(
            f"{where} uses study schema {d['schema_version']} (written by flexjoint {d['flexjoint_version']}), "
            f"but this flexjoint {_version()} reads schema {SCHEMA_VERSION}; open it with flexjoint "
            f"{d['flexjoint_version']} (pip install 'flexjoint=={d['flexjoint_version']}'), or start a new "
            f"study with {elsewhere}"
        )
    try:
        d["space"] = json.loads(d["space"])
        d["tuner_options"] = json.loads(d["tuner_options"])
        d["config"] = json.loads(d["config"])
    except json.JSONDecodeError:
        raise StudyError(f"{where} has a damaged study definition") from None
    return d


def _has_trials(conn: sqlite3.Connection) -> bool:
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "trials" not in tables:
            return False
        return conn.execute("SELECT 1 FROM trials LIMIT 1").fetchone() is not None
    except sqlite3.DatabaseError:
        return False


@dataclass
class _Trials:
    params: list[dict[str, float]] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    objective: list[float] = field(default_factory=list)
    diverged: list[bool] = field(default_factory=list)
    seed: list[int] = field(default_factory=list)
    wall: list[float] = field(default_factory=list)
    sim: list[float] = field(default_factory=list)
    tuner: list[float] = field(default_factory=list)
    costs: list[tuple[float, ...]] = field(default_factory=list)
    seeds: list[tuple[int, ...]] = field(default_factory=list)
    #: The tuner's recommendation after episode ``idx`` (only where one was stored).
    recommended: dict[int, tuple[dict[str, float], tuple[float, float | None] | None]] = field(
        default_factory=dict)
    last_state: dict[str, Any] | None = None

    def __len__(self) -> int:
        return len(self.params)

    def truncate(self, n: int) -> None:
        """Forget the episodes from index ``n`` on."""
        for lst in (self.params, self.cost, self.objective, self.diverged, self.seed, self.wall, self.sim,
                    self.tuner, self.costs, self.seeds):
            del lst[n:]
        for i in [i for i in self.recommended if i >= n]:
            del self.recommended[i]

    def recommended_at(self, n: int) -> tuple[dict[str, float], tuple[float, float | None] | None] | None:
        """The latest recommendation (and the tuner's estimate) stored for one of the first ``n`` episodes."""
        idx = [i for i in self.recommended if i < n]
        return self.recommended[max(idx)] if idx else None


#: Keys of the stored ``tuner_state`` when the tuner made a recommendation.
_STATE_KEYS = frozenset({"recommended", "estimate", "tuner_state"})

#: A recommendation as kept in memory: free parameters and the tuner's (estimate, stderr).
_Rec = tuple[dict[str, float], tuple[float, float | None] | None]


def _pack_state(snapshot: dict[str, Any] | None, recommended: _Rec | None) -> dict[str, Any] | None:
    if recommended is None:
        return snapshot
    params, est = recommended
    return {"recommended": {k: float(v) for k, v in params.items()},
            "estimate": None if est is None else [est[0], est[1]], "tuner_state": snapshot}


def _unpack_state(stored: Any) -> tuple[dict[str, Any] | None, _Rec | None]:
    """``(tuner snapshot, recommendation)`` of a stored ``tuner_state``."""
    if isinstance(stored, dict) and set(stored) == _STATE_KEYS:
        rec, est = stored["recommended"], stored["estimate"]
        if not isinstance(rec, dict) or not (est is None or (isinstance(est, list) and len(est) == 2)):
            raise ValueError("damaged recommendation")
        estimate = None if est is None else (float(est[0]), None if est[1] is None else float(est[1]))
        return stored["tuner_state"], ({str(k): float(v) for k, v in rec.items()}, estimate)
    return stored, None


def _read_trials(conn: sqlite3.Connection, where: str) -> _Trials:
    t = _Trials()
    try:
        rows = conn.execute(
            "SELECT idx, params, cost, objective, diverged, seed, wall_time_s, sim_time_s, "
            "tuner_time_s, seeds, costs FROM trials ORDER BY idx"
        ).fetchall()
        for k, (idx, params, cost, objective, diverged, seed, wall, sim, tun, seeds, costs) in enumerate(rows):
            if idx != k:
                raise StudyError(f"{where} is missing episode {k}; the file was edited or damaged")
            loaded = json.loads(params)
            if not isinstance(loaded, dict):
                raise StudyError(f"{where} has damaged trials (episode {k}: parameters are not a table)")
            t.params.append({str(n): float(v) for n, v in loaded.items()})
            t.cost.append(math.inf if cost is None else float(cost))
            t.objective.append(float(objective))
            t.diverged.append(bool(diverged))
            t.seed.append(int(seed))
            t.wall.append(float(wall))
            t.sim.append(float(sim))
            t.tuner.append(float(tun))
            t.seeds.append(tuple(int(v) for v in json.loads(seeds)))
            t.costs.append(tuple(math.inf if v is None else float(v) for v in json.loads(costs)))
        if rows:
            for idx, state in conn.execute(
                "SELECT idx, tuner_state FROM trials WHERE tuner_state LIKE '%\"recommended\":%' ORDER BY idx"
            ):
                _, rec = _unpack_state(json.loads(state))
                if rec is not None:
                    t.recommended[int(idx)] = rec
            st = conn.execute("SELECT tuner_state FROM trials WHERE idx = ?", (len(rows) - 1,)).fetchone()
            t.last_state = _unpack_state(None if st is None or st[0] is None else json.loads(st[0]))[0]
    except (sqlite3.DatabaseError, json.JSONDecodeError, TypeError, ValueError, AttributeError) as exc:
        raise StudyError(f"{where} has damaged trials ({exc})") from None
    return t


def _space_from_dict(data: Mapping[str, Any]) -> SearchSpace:
    """The stored search space: an n-link arm's (it records ``n``) or the single link's."""
    if isinstance(data, Mapping) and "n" in data:
        from ..arm.tuning import ArmSearchSpace

        return ArmSearchSpace.from_dict(data)
    return SearchSpace.from_dict(data)


def _plant_label(config: Mapping[str, Any]) -> str:
    """How messages name a stored objective's plant: the single link or an n-link arm."""
    plant = config.get("plant")
    if isinstance(plant, Mapping) and isinstance(plant.get("arm"), Mapping):
        m = plant["arm"].get("m")
        return f"a {len(m)}-link arm" if isinstance(m, list) else "an arm"
    return "the single link"


def _build_result(
    d: Mapping[str, Any], trials: _Trials, n: int, *, path: str | None, interrupted: bool,
    stability: bool = True,
) -> StudyResult:
    space = _space_from_dict(d["space"])
    cfg = d["config"]
    params = tuple(trials.params[:n])
    stable: NDArray[np.bool_] | None = None
    own_check = getattr(space, "study_stability", None)  # plant-family hook (the arm's space)
    if stability and callable(own_check):
        stable = np.asarray(own_check(space.gains_array(list(params)), cfg), dtype=np.bool_)
    elif stability:
        sim_kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg["sim"].items()}
        sim = SimConfig(**sim_kw)
        stable = _stability(
            space, space.gains_array(list(params)), sim, PlantParams(**cfg["plant"]),
            Reference.from_mapping(cfg["reference"]),
        )
    rec = trials.recommended_at(n)
    return StudyResult(
        controller=str(d["controller"]), tuner=str(d["tuner"]), seed=int(d["seed"]),
        budget=int(d["budget"]), space=space, params=params,
        cost=np.array(trials.cost[:n], dtype=np.float64),
        objective=np.array(trials.objective[:n], dtype=np.float64),
        diverged=np.array(trials.diverged[:n], dtype=np.bool_),
        stable=stable,
        seeds=np.array(trials.seed[:n], dtype=np.int64),
        wall_time=np.array(trials.wall[:n], dtype=np.float64),
        sim_time=np.array(trials.sim[:n], dtype=np.float64),
        tuner_time=np.array(trials.tuner[:n], dtype=np.float64),
        interrupted=interrupted, path=path, config=dict(cfg),
        recommended=None if rec is None else rec[0],
        recommended_estimate=None if rec is None else rec[1],
        repeat_costs=tuple(trials.costs[:n]), repeat_seeds=tuple(trials.seeds[:n]),
    )


def load_study(path: str | Path, *, stability: bool = True) -> StudyResult:
    """Read a study file without running or locking it.

    Raises
    ------
    StudyError
        If the file does not exist or is not a flexjoint study.
    """
    p = Path(path)
    if not p.is_file():
        raise StudyError(f"study file {str(p)!r} not found")
    conn = _connect(p, readonly=True)
    try:
        d = _read_definition(conn, repr(str(p)))
        if d is None:
            raise StudyError(f"{str(p)!r} holds no flexjoint study")
        trials = _read_trials(conn, repr(str(p)))
    finally:
        conn.close()
    n = min(len(trials), int(d["budget"]))
    return _build_result(d, trials, n, path=str(p), interrupted=False, stability=stability)


def export_csv(study: str | Path | StudyResult, csv_path: str | Path, *, timing: bool = False) -> Path:
    """Write a study's episodes as CSV (see :meth:`StudyResult.to_csv`)."""
    res = study if isinstance(study, StudyResult) else load_study(study)
    return res.to_csv(csv_path, timing=timing)


# ----------------------------------------------------------------------- study
class Study:
    """A persistent, resumable tuning study.

    Parameters
    ----------
    path : str, Path or None
        SQLite file; ``None`` keeps the study in memory (nothing to resume).
    space : SearchSpace
        What to tune.
    tuner : str
        Registered tuner name (:func:`~flexjoint.tuning.tuners.available_tuners`).
    seed : int
        Study seed, ``0 … 2**63 - 1``; every random number of the study derives from it.
    budget : int
        Episodes to run in total (a resumed study continues to it; a larger budget
        extends a finished study).
    disturbance, reference, config, plant, penalty, scenario, statistic, cvar_level
        Passed to :class:`~flexjoint.tuning.objective.Objective` (``disturbance=None``:
        the scenario's, else none). A scenario (real-machine effects, plant
        randomization) and a statistic other than the mean are stored with the study.
        A search space that brings its own objective (``space.make_objective``: the n-link
        arm's :class:`~flexjoint.arm.tuning.ArmSearchSpace`, with an
        :class:`~flexjoint.arm.ArmParams` ``plant`` and per-joint references) is studied on
        its plant; the study file records the plant (a study of another plant is refused),
        and the stored episodes' stability is the space's own check (``space.study_stability``).
    repeats : int
        Episodes averaged per parameter set (``R``).
    noise : {"fresh", "common"}
        Disturbance seeds per episode (``fresh``) or the same for every episode
        (``common``, common random numbers).
    tuner_options : mapping, optional
        Tuner options (see the tuner classes).
    elsewhere : str
        How error messages name the fix "use another study file", default
        ``"another --study path"``; front ends that choose the file themselves say
        what the user should change instead (``reproduce``: its ``--output`` directory).

    Raises
    ------
    StudyError
        If ``path`` holds a different study (controller, space, tuner, options, seed
        or objective configuration), is not a study, or is open in another process.

    Examples
    --------
    >>> from flexjoint.tuning import Study, default_space
    >>> with Study(None, default_space("pd-pd"), tuner="random", budget=3) as st:
    ...     res = st.run(progress=False)
    >>> res.episodes
    3
    """

    def __init__(
        self,
        path: str | Path | None,
        space: SearchSpace,
        *,
        tuner: str = DEFAULT_TUNER,
        seed: int = 0,
        budget: int = 150,
        disturbance: str | Disturbance | None = None,
        reference: str | Reference = "step",
        config: SimConfig | None = None,
        plant: Any = None,
        penalty: float | None = None,
        repeats: int = 1,
        noise: str = "fresh",
        tuner_options: Mapping[str, Any] | None = None,
        elsewhere: str = DEFAULT_ELSEWHERE,
        scenario: Any = None,
        statistic: str = "mean",
        cvar_level: float = 0.95,
    ) -> None:
        if not isinstance(space, SearchSpace):
            raise ConfigError(f"a study needs a SearchSpace, got {type(space).__name__}")
        if path is not None and not (isinstance(path, str) or (
                isinstance(path, os.PathLike) and isinstance(os.fspath(path), str))):
            raise ConfigError(
                f"study path must be a file path (str or pathlib.Path) or None for an in-memory study, "
                f"got {type(path).__name__} {path!r}"
            )
        if path is not None and "\x00" in os.fspath(path):
            raise ConfigError(f"study path {os.fspath(path)!r} contains a NUL byte; give a file path")
        if tuner_options is not None and not (
                isinstance(tuner_options, Mapping) and all(isinstance(k, str) for k in tuner_options)):
            raise ConfigError(
                "tuner_options must be a mapping of option names (str) to values, e.g. {'kappa': 2.0}; "
                f"got {type(tuner_options).__name__} {tuner_options!r}"
            )
        self.seed = check_study_seed(seed)
        budget = check_count("budget", budget, MAX_BUDGET)
        repeats = check_count("repeats", repeats, MAX_REPEATS)
        if noise not in NOISE_MODES:
            raise ConfigError(f"unknown noise mode {noise!r}; choose one of {', '.join(NOISE_MODES)}")
        self.space = space
        self.budget = int(budget)
        self.repeats = int(repeats)
        self.noise = noise
        self.tuner_name = tuner
        # Plant-family hook: a space that brings its own objective (the arm's) simulates its plant.
        make_objective = getattr(space, "make_objective", None)
        if plant is not None and not isinstance(plant, PlantParams) and not callable(make_objective):
            raise ConfigError(
                f"the search space of {space.controller} is the single link's; a {type(plant).__name__} plant "
                "needs its own space (an n-link arm: flexjoint.arm.tuning.arm_default_space)"
            )
        settings: dict[str, Any] = dict(
            disturbance=disturbance, reference=reference, config=config, plant=plant,
            penalty=penalty, scenario=scenario, statistic=statistic, cvar_level=cvar_level,
        )
        self.objective = make_objective(**settings) if callable(make_objective) else Objective(space, **settings)
        # Validate the tuner name and options now (cheap), normalizing the options.
        probe = make_tuner(tuner, space, tuner_seed(self.seed), self.budget, tuner_options)
        self.tuner_options: dict[str, Any] = json.loads(_dumps(probe.options))
        probe.close()
        self.path = None if path is None else Path(path)
        self._where = "in-memory study" if self.path is None else repr(str(self.path))
        self.elsewhere = str(elsewhere)
        self._lock: _Lock | None = None
        self._conn: sqlite3.Connection | None = None
        self._trials = _Trials()
        self._definition: dict[str, Any] = {}
        self._created: Path | None = None  # the study file, when this object created it
        self._pending_adopt: dict[str, Any] | None = None  # new definition of a 0-episode study
        #: Set when the study was written by another flexjoint version (also warned).
        self.version_note: str | None = None
        self._open()

    # ------------------------------------------------------------- opening
    def _config_dict(self) -> dict[str, Any]:
        cfg = {**self.objective.to_dict(), "repeats": self.repeats, "noise": self.noise}
        def strict(ref: Mapping[str, Any]) -> dict[str, Any]:
            out = dict(ref)
            if out["switch_time"] is not None and not math.isfinite(out["switch_time"]):
                out["switch_time"] = None  # strict JSON: a step that never switches is null
            return out

        refs = cfg["reference"]  # one reference, or one per joint (an arm)
        cfg["reference"] = [strict(r) for r in refs] if isinstance(refs, list) else strict(refs)
        return cfg

    def _real_path(self, path: Path) -> Path:
        """The study file with symbolic links resolved, after checking what is there.

        A study path that is a symbolic link to an existing file is followed (the user
        named it); the file behind it is then checked like any other, so a foreign or
        empty target is refused unchanged. A link to nothing is refused.
        """
        shown = repr(str(path))
        if path.is_symlink() and not path.exists():
            raise StudyError(
                f"study path {shown} is a symbolic link to a missing file ({os.readlink(path)!r}); "
                f"remove the link or choose {self.elsewhere}"
            )
        real = Path(os.path.realpath(path))
        if real.is_dir():
            raise StudyError(f"study path {shown} is a directory; give a file path")
        if not path.parent.is_dir():
            raise StudyError(f"directory of study path {shown} does not exist")
        if real.exists():
            if not real.is_file():
                raise StudyError(f"study path {shown} is not a regular file; choose {self.elsewhere}")
            if real.stat().st_size == 0:
                raise StudyError(
                    f"study file {shown} exists but is empty, not a flexjoint study; "
                    f"delete it or choose {self.elsewhere}"
                )
        return real

    def _open(self) -> None:
        real: Path | None = None
        if self.path is not None:
            real = self._real_path(self.path)
            self._lock = _Lock(real, self.elsewhere, shown=str(self.path))
            self._lock.acquire()
        try:
            mine = {
                "controller": self.space.controller,
                "space": json.loads(self.space.to_json()),
                "tuner": self.tuner_name,
                "tuner_options": self.tuner_options,
                "seed": self.seed,
                "config": json.loads(_dumps(self._config_dict())),
            }
            if real is not None and not os.path.lexists(real):
                self._create_file(real, mine)
            self._conn = _connect(self.path, elsewhere=self.elsewhere)
            stored = _read_definition(self._conn, self._where, self.elsewhere)
            if stored is None and _has_trials(self._conn):
                raise StudyError(
                    f"{self._where} holds trials but no study definition (damaged or edited); "
                    f"choose {self.elsewhere}"
                )
            if stored is None:
                self._create(mine)
                stored = _read_definition(self._conn, self._where)
                if stored is None:  # pragma: no cover - just written
                    raise StudyError(f"cannot create study in {self._where}")
            else:
                try:
                    self._compare(stored, mine)
                except StudyError:
                    if _has_trials(self._conn):
                        raise
                    # No episode has run under the stored definition: nothing to resume
                    # and nothing to lose, so the study is taken over with these settings.
                    # The file changes only with the first episode committed (_step).
                    self._pending_adopt = dict(mine)
                    stored = {**stored, **mine, "budget": self.budget, "flexjoint_version": _version(),
                              "schema_version": SCHEMA_VERSION, "created": _now()}
                # A different budget is written only once run() is about to spend
                # episodes under it (see _store_budget): opening, reading or a refused
                # resume leave the file as it was.
                self._note_version(stored)
            self._definition = stored
            self._trials = _read_trials(self._conn, self._where)
        except BaseException:
            self.close()
            raise

    def _create_file(self, real: Path, mine: Mapping[str, Any]) -> None:
        """Create a new study file with its definition in one step.

        The study is written to a hidden temporary file next to ``real`` and linked into
        place only when complete, so a process killed at any moment never leaves an empty
        or half-made file at the study path (an empty file there is refused as foreign).
        """
        tmp = real.with_name(f".{real.name}.{os.getpid()}.new")
        try:
            os.close(os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW, 0o644))
        except OSError as exc:  # the temporary name is taken: leave it alone
            raise StudyError(
                f"cannot create study {self._where}: {exc.strerror or exc}; choose {self.elsewhere}"
            ) from None
        try:
            conn = sqlite3.connect(str(tmp), isolation_level=None)
            try:
                conn.execute("PRAGMA journal_mode=OFF")  # a temporary file: no journal beside it
                self._create(mine, conn)
            finally:
                conn.close()
            try:
                os.link(tmp, real)  # never replaces a file that appeared meanwhile
                self._created = real
            except FileExistsError:
                pass  # created by someone else since the check: opened and checked as usual
            except OSError:  # no hard links on this file system
                if not os.path.lexists(real):
                    os.rename(tmp, real)
                    self._created = real
        except OSError as exc:
            raise StudyError(
                f"cannot create study {self._where}: {exc.strerror or exc}; choose {self.elsewhere}"
            ) from None
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)

    def _adopt(self, conn: sqlite3.Connection) -> None:
        """Write the pending new definition of a study that holds no episode.

        Runs inside the transaction of the first committed episode, so a run refused
        before it leaves the file as it was.
        """
        mine = self._pending_adopt
        if mine is None:
            return
        if conn.execute("SELECT 1 FROM trials LIMIT 1").fetchone() is not None:  # pragma: no cover - locked
            raise StudyError(f"{self._where} gained episodes while it was open")
        d = self._definition
        conn.execute(
            "UPDATE study SET controller = ?, space = ?, tuner = ?, tuner_options = ?, seed = ?, "
            "budget = ?, config = ?, flexjoint_version = ?, schema_version = ?, created = ? WHERE id = 1",
            (mine["controller"], _dumps(mine["space"]), mine["tuner"], _dumps(mine["tuner_options"]),
             mine["seed"], self.budget, _dumps(mine["config"]), d["flexjoint_version"], SCHEMA_VERSION,
             d["created"]),
        )

    def _note_version(self, stored: Mapping[str, Any]) -> None:
        """Say so (:class:`StudyVersionWarning`) when another flexjoint version wrote the study."""
        theirs = str(stored.get("flexjoint_version"))
        if theirs == _version():
            return
        self.version_note = (
            f"study {self._where} was written by flexjoint {theirs}, this is flexjoint {_version()}; "
            f"the study schema ({SCHEMA_VERSION}) is the same, so it is resumed, but its stored episodes "
            f"were run by flexjoint {theirs}: start a new study with {self.elsewhere} to have every "
            f"episode from this version"
        )
        warnings.warn(self.version_note, StudyVersionWarning, stacklevel=4)

    def _discard(self) -> None:
        """Remove the study file this object created, when no episode was run (then close)."""
        created = self._created
        if created is None or self.n_done:
            self.close()
            return
        if self._conn is not None:
            with contextlib.suppress(sqlite3.DatabaseError):
                self._conn.close()
            self._conn = None
        for sfx in ("", "-wal", "-shm", "-journal"):
            with contextlib.suppress(OSError):
                os.unlink(f"{created}{sfx}")
        self._created = None
        self.close()

    def _create(self, mine: Mapping[str, Any], conn: sqlite3.Connection | None = None) -> None:
        conn = self._conn if conn is None else conn
        if conn is None:  # pragma: no cover
            raise StudyError("study is closed")
        try:
            conn.execute("BEGIN IMMEDIATE")
            for stmt in _SCHEMA.split(";"):
                if stmt.strip():
                    conn.execute(stmt)
            conn.execute(
                "INSERT INTO study (id, controller, space, tuner, tuner_options, seed, budget, config, "
                "flexjoint_version, schema_version, created) VALUES (1, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (mine["controller"], _dumps(mine["space"]), mine["tuner"], _dumps(mine["tuner_options"]),
                 mine["seed"], self.budget, _dumps(mine["config"]), _version(), SCHEMA_VERSION, _now()),
            )
            conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            with contextlib.suppress(sqlite3.DatabaseError):
                conn.execute("ROLLBACK")
            raise StudyError(f"cannot create study in {self._where} (SQLite: {exc})") from None

    def _compare(self, stored: Mapping[str, Any], mine: Mapping[str, Any]) -> None:
        theirs, ours = _plant_label(stored["config"]), _plant_label(mine["config"])
        if theirs != ours:
            raise StudyError(
                f"study {self._where} was made for {theirs}, not {ours}; rerun with its --plant to resume, "
                f"or use {self.elsewhere}"
            )
        labels = {
            "controller": "controller", "tuner": "tuner", "seed": "seed",
            "space": "search space", "tuner_options": "tuner options",
            "config": "objective settings (disturbance, reference, simulation, repeats, noise)",
        }
        for key, label in labels.items():
            if stored[key] != mine[key]:
                if key in ("controller", "tuner", "seed"):
                    detail = f"{stored[key]!r}, not {mine[key]!r}"
                else:
                    diff = sorted(
                        k for k in set(stored[key]) | set(mine[key])
                        if stored[key].get(k) != mine[key].get(k)
                    )
                    detail = f"different {', '.join(diff)}"
                raise StudyError(
                    f"study {self._where} was made with another {label} ({detail}); "
                    f"rerun with the original settings to resume, or use {self.elsewhere}"
                )

    # ------------------------------------------------------------- context
    def __enter__(self) -> Study:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the database and release the lock (idempotent)."""
        if self._conn is not None:
            with contextlib.suppress(sqlite3.DatabaseError):
                self._conn.close()
            self._conn = None
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    @property
    def n_done(self) -> int:
        """Finished episodes stored."""
        return len(self._trials)

    def result(self, *, interrupted: bool = False, stability: bool = True) -> StudyResult:
        """The record of the first ``budget`` stored episodes."""
        n = min(len(self._trials), self.budget)
        d = {**self._definition, "budget": self.budget}
        return _build_result(
            d, self._trials, n, path=None if self.path is None else str(self.path),
            interrupted=interrupted, stability=stability,
        )

    # ---------------------------------------------------------------- loop
    def _commit(
        self, idx: int, params: dict[str, float], out: Any, wall: float, sim: float, tun: float,
        state: dict[str, Any] | None, recommended: _Rec | None = None,
    ) -> None:
        conn = self._conn
        if conn is None:  # pragma: no cover
            raise StudyError("study is closed")
        conn.execute(
            "INSERT INTO trials (idx, params, cost, objective, diverged, seed, seeds, costs, "
            "wall_time_s, sim_time_s, tuner_time_s, tuner_state, created) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (idx, _dumps(params), _finite_or_none(out.cost), out.objective, int(out.diverged),
             out.seeds[0], _dumps(list(out.seeds)), _dumps([_finite_or_none(c) for c in out.costs]),
             wall, sim, tun, None if state is None and recommended is None
             else _dumps(_pack_state(state, recommended)), _now()),
        )
        t = self._trials
        t.params.append(params)
        t.cost.append(out.cost)
        t.objective.append(out.objective)
        t.diverged.append(out.diverged)
        t.seed.append(out.seeds[0])
        t.wall.append(wall)
        t.sim.append(sim)
        t.tuner.append(tun)
        t.costs.append(tuple(float(c) for c in out.costs))
        t.seeds.append(tuple(int(v) for v in out.seeds))
        if recommended is not None:
            t.recommended[idx] = (dict(recommended[0]), recommended[1])

    def run(self, *, progress: bool = True, desc: str | None = None, position: int | None = None,
            batch: int = 256) -> StudyResult:
        """Run until the budget is reached (or Ctrl-C) and return the record.

        Parameters
        ----------
        progress : bool
            Show a tqdm bar on standard error (only when it is a terminal).
        desc : str, optional
            Bar label; default ``"<tuner> <controller>"``.
        position : int, optional
            tqdm bar position (for several studies at once).
        batch : int
            Largest batch of episodes evaluated in one kernel call for tuners that ask
            in batches (``de``, ``random``).

        Returns
        -------
        StudyResult
            With ``interrupted=True`` if Ctrl-C stopped the run; everything finished is
            committed and rerunning resumes.

        Raises
        ------
        StudyError
            If the tuner refuses to run (e.g. ``safe-bo`` finds no certified gain). A study
            file this object created is then removed, since no episode was run, so the
            same path can be used at once with other settings.
        """
        try:
            return self._run(progress=progress, desc=desc, position=position, batch=batch)
        except Exception:
            if self._created is not None and self.n_done == 0:
                self._discard()
            raise

    def _run(self, *, progress: bool, desc: str | None, position: int | None, batch: int) -> StudyResult:

        if self._conn is None:
            raise StudyError("study is closed")
        if self.n_done >= self.budget:
            return self.result()
        tuner = make_tuner(self.tuner_name, self.space, tuner_seed(self.seed), self.budget,
                           self.tuner_options)
        bind = getattr(tuner, "bind", None)
        if callable(bind):  # tuners that certify stability check the study's own plant
            bind(plant=self.objective.plant, config=self.objective.config,
                 set_point=self.objective.set_point,
                 noisy=self.objective.disturbance.is_random and self.noise == "fresh")
        interrupted = False
        bar = None
        try:
            try:
                t = self._trials
                # Tuners do small dense linear algebra: more BLAS threads only add overhead
                # (and slow down badly on a loaded machine). The kernel's threads are Numba's.
                with threadpool_limits(1):
                    tuner.restore(list(zip(t.params, t.objective, strict=True)), t.last_state)
                    self._store_budget()
                    bar = self._progress(progress, desc, position)
                    best = min((c for c in t.cost if math.isfinite(c)), default=math.inf)
                    while self.n_done < self.budget:
                        best = self._step(tuner, batch, best, bar)
            except KeyboardInterrupt:
                interrupted = True
        finally:
            tuner.close()
            if bar is not None:
                bar.close()
        return self.result(interrupted=interrupted)

    def _store_budget(self) -> None:
        """Record this run's budget in the file (the budget the study was last run to)."""
        conn = self._conn
        if conn is None or int(self._definition.get("budget", self.budget)) == self.budget:
            return
        try:
            conn.execute("UPDATE study SET budget = ? WHERE id = 1", (self.budget,))
        except sqlite3.DatabaseError as exc:
            raise StudyError(f"cannot update the budget of {self._where} (SQLite: {exc})") from None
        self._definition["budget"] = self.budget

    def _step(self, tuner: Tuner, batch: int, best: float, bar: Any) -> float:
        conn = self._conn
        if conn is None:  # pragma: no cover
            raise StudyError("study is closed")
        start = self.n_done
        t0 = time.perf_counter()
        asked = tuner.ask_batch(min(batch, self.budget - start))
        t1 = time.perf_counter()
        seeds = [episode_seeds(self.seed, start + k, self.repeats, self.noise) for k in range(len(asked))]
        outs = self.objective.evaluate_many(asked, seeds)
        t2 = time.perf_counter()
        states: list[dict[str, Any] | None] = []
        tell_times: list[float] = []
        for p, out in zip(asked, outs, strict=True):
            a = time.perf_counter()
            tuner.tell(p, out.objective)
            states.append(tuner.snapshot())
            tell_times.append(time.perf_counter() - a)
        a = time.perf_counter()
        rec_params = tuner.recommend()
        recommended = None if rec_params is None else (rec_params, tuner.recommendation_estimate())
        tell_times[-1] += time.perf_counter() - a
        k = len(asked)
        ask_each = (t1 - t0) / k
        sim_each = (t2 - t1) / k
        conn.execute("BEGIN IMMEDIATE")
        try:
            self._adopt(conn)
            for j, (p, out) in enumerate(zip(asked, outs, strict=True)):
                tun = ask_each + tell_times[j]
                wall = tun + sim_each
                last = j == k - 1
                self._commit(start + j, p, out, wall, sim_each, tun, states[j] if last else None,
                             recommended if last else None)
                if not out.diverged:
                    best = min(best, out.cost)
            conn.execute("COMMIT")
        except BaseException:
            with contextlib.suppress(sqlite3.DatabaseError):
                conn.execute("ROLLBACK")
            self._trials.truncate(start)
            raise
        self._trials.last_state = states[-1]
        self._pending_adopt = None
        if bar is not None:
            bar.update(k)
            bar.set_postfix_str(f"best J {best:.5g} rad" if math.isfinite(best) else "best J -")
        return best

    def _progress(self, progress: bool, desc: str | None, position: int | None) -> Any:
        if not progress or not sys.stderr.isatty():
            return None
        from tqdm import tqdm

        return tqdm(
            total=self.budget, initial=self.n_done, desc=desc or f"{self.tuner_name} {self.space.controller}",
            unit="ep", file=sys.stderr, position=position, leave=position is None, dynamic_ncols=True,
        )


def run_study(
    space: SearchSpace,
    path: str | Path | None = None,
    *,
    progress: bool = False,
    desc: str | None = None,
    position: int | None = None,
    **kwargs: Any,
) -> StudyResult:
    """Open (or resume) a study, run it to its budget and close it.

    ``kwargs`` are those of :class:`Study` (``tuner``, ``seed``, ``budget``, …).

    Examples
    --------
    >>> from flexjoint.tuning import default_space, run_study
    >>> r = run_study(default_space("pd-pd"), tuner="random", seed=1, budget=4)
    >>> r.episodes, r.best_cost > 0
    (4, True)
    """
    with Study(path, space, **kwargs) as st:
        return st.run(progress=progress, desc=desc, position=position)

