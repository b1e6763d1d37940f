"""Tuners: ask/tell optimizers behind one interface, and their registry.

A tuner proposes free-parameter dicts (:meth:`Tuner.ask`) and is told the finite,
penalized cost of each (:meth:`Tuner.tell`); it **minimizes**. The study loop
(:mod:`flexjoint.tuning.study`) owns seeds, storage and progress.

Built-in tuners (``--tuner NAME``):

``paper``
    The paper's optimizer: ``bayes_opt.BayesianOptimization`` (bayesian-optimization
    package) with a Gaussian-process surrogate and UCB acquisition, κ = 2.576, and 5
    random initial points, exactly as ``maximize(init_points=5, n_iter=budget - 5)``
    would run it. It maximizes, so :class:`PaperTuner` — the one adapter that does
    so — registers ``-cost``. The first 5 asks are
    ``optimizer.random_sample(1)``: for each parameter in order, one draw
    ``RandomState.uniform(lower, upper)`` from the optimizer's own
    ``numpy.random.RandomState(tuner_seed)``; every later ask is ``optimizer.suggest()``.
    Inherited bayes_opt 3.x defaults (read from the installed package): GP
    ``sklearn GaussianProcessRegressor(kernel=Matern(nu=2.5, length_scale=1.0,
    length_scale_bounds=(1e-5, 1e5)), alpha=1e-6, normalize_y=True,
    n_restarts_optimizer=5)``, refitted from scratch (hyperparameters by maximum
    marginal likelihood with L-BFGS-B) before every suggestion; acquisition maximized by
    10 000 uniform random candidates then L-BFGS-B from the 10 best (``n_random=10_000,
    n_smart=10``), result clipped to the box; no exploration decay; one RandomState
    shared by random points, GP restarts and the acquisition search. The GP runs on one
    BLAS thread (``threadpoolctl``): 3–5× faster for these small matrices on a multi-core
    machine and independent of the core count, so studies repeat bit for bit. The GP
    object is :class:`flexjoint.tuning._leangp.LeanGPR`, scikit-learn's regressor with
    the per-call input validation of ``predict`` skipped, and the acquisition
    :class:`flexjoint.tuning._leangp.LeanUCB`, bayes_opt's UCB evaluating one point
    without bayes_opt's and scikit-learn's per-call layers: the acquisition search calls
    it thousands of times per suggestion on one point each. Same operations, bit-identical
    suggestions; studies 2.6–4.9× faster than with stock bayes_opt
    (``benchmarks/bench_paper_tuner.py``).
``random``
    Uniform random search: each ask draws every parameter in order from
    ``Generator(PCG64(tuner_seed)).uniform(lower, upper)``.
``tpe``, ``cmaes`` (optional extra ``flexjoint[optuna]``)
    Optuna's ``TPESampler(seed=tuner_seed)`` (defaults: 10 random start-up trials,
    24 EI candidates, univariate) and ``CmaEsSampler(seed=tuner_seed)`` (defaults: one
    random start-up trial, σ₀ = box range / 6, the cmaes package's population size).
``de``
    SciPy's :func:`scipy.optimize.differential_evolution`, the budget-hungry global
    reference (not a data-efficient tuner: the yardstick of what the box holds).
    ``strategy="best1bin", popsize=15`` (15 × dim members), ``mutation=(0.5, 1),
    recombination=0.7, init="latinhypercube", tol=0.01``, ``polish=False``,
    ``updating="deferred", vectorized=True``; when it converges before the budget it
    restarts with the next seed ``SeedSequence(tuner_seed, spawn_key=(restart,))``. It
    runs in a helper thread that hands each generation to :meth:`DETuner.ask_batch`, so
    the study can evaluate a whole generation in one kernel call.

Resume
------
A tuner's state is rebuilt from the told history in order (:meth:`Tuner.restore`).
The default replays every ask and tell with the same seed and checks that each ask
reproduces the stored parameters (deterministic replay). :class:`PaperTuner` instead
registers the stored points and restores its RandomState from the snapshot saved
after the last tell (:meth:`Tuner.snapshot`), which skips re-fitting 150 GPs and gives
the same next suggestion.

Registry
--------
:func:`register_tuner` adds a tuner class by name; :data:`DEFAULT_TUNER` is the
``--tuner`` default.
"""

from __future__ import annotations

import abc
import contextlib
import io
import queue
import sys
import threading
import warnings
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from .._validate import as_real
from ..errors import ConfigError, StudyError
from .space import SearchSpace

__all__ = [
    "DEFAULT_TUNER",
    "TUNERS",
    "DETuner",
    "OptunaTuner",
    "PaperTuner",
    "RandomTuner",
    "Tuner",
    "available_tuners",
    "make_tuner",
    "register_tuner",
]

#: The ``--tuner`` default.
DEFAULT_TUNER = "safe-bo"


def _params_equal(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    return a.keys() == b.keys() and all(float(a[k]) == float(b[k]) for k in a)


class Tuner(abc.ABC):
    """Ask/tell minimizer over a :class:`SearchSpace`.

    Parameters
    ----------
    space : SearchSpace
        The free parameters and their bounds.
    seed : int
        The tuner's own seed (:func:`flexjoint.tuning.objective.tuner_seed`).
    budget : int
        Episodes the study intends to run (a hint some tuners use).
    **options
        Tuner-specific options (see each class); unknown names are a :class:`ConfigError`.
    """

    #: Registry name.
    name: ClassVar[str] = ""
    #: Option names and defaults.
    defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        if not isinstance(space, SearchSpace):
            raise ConfigError(f"a tuner needs a SearchSpace, got {type(space).__name__}")
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            allowed = ", ".join(sorted(self.defaults)) or "none"
            raise ConfigError(
                f"unknown option(s) {', '.join(unknown)} for tuner {self.name!r}; allowed: {allowed}"
            )
        self.space = space
        self.seed = int(seed)
        self.budget = int(budget)
        self.options: dict[str, Any] = {**self.defaults, **options}
        self.n_told = 0

    @abc.abstractmethod
    def ask(self) -> dict[str, float]:
        """Propose the next free-parameter dict."""

    @abc.abstractmethod
    def _tell(self, params: dict[str, float], cost: float) -> None:
        """Tuner-specific part of :meth:`tell`."""

    def tell(self, params: Mapping[str, float], cost: float) -> None:
        """Report the finite cost (to be minimized) of an asked parameter dict."""
        p = self.space.check_params(params)
        c = as_real("tuner cost", cost)
        self._tell(p, c)
        self.n_told += 1

    def ask_batch(self, n: int) -> list[dict[str, float]]:
        """Up to ``n`` proposals to evaluate before telling (default: one, sequential)."""
        return [self.ask()]

    def snapshot(self) -> dict[str, Any] | None:
        """JSON-safe state after the last tell for a fast :meth:`restore` (``None``: replay)."""
        return None

    def recommend(self) -> dict[str, float] | None:
        """The free parameters this tuner recommends after what it was told, or ``None``.

        A recommendation must be one of the parameter sets told (exactly the same
        floats): the study estimates its mean cost from the episodes run with it. The
        default ``None`` leaves the choice to the study, which recommends the best single
        episode — under a noisy objective that is the luckiest episode, not the best
        estimated mean, so noise-aware tuners override this.
        """
        return None

    def recommendation_estimate(self) -> tuple[float, float | None] | None:
        """The tuner's model estimate of the recommendation's mean cost and its standard error, rad.

        ``None`` (the default): the study estimates it from the recommendation's own
        episodes.
        """
        return None

    def restore(
        self, history: Sequence[tuple[Mapping[str, float], float]], snapshot: dict[str, Any] | None
    ) -> None:
        """Rebuild the state reached after telling ``history`` (a fresh tuner, same seed).

        The default replays every ask and tell in order and raises :class:`StudyError`
        if an ask does not reproduce the stored parameters.
        """
        for i, (params, cost) in enumerate(history):
            asked = self.ask()
            if not _params_equal(asked, params):
                raise StudyError(
                    f"tuner {self.name!r} replay differs from the stored study at episode {i}; "
                    "the study was made with another version of the tuner or its libraries; "
                    "start a new study path"
                )
            self.tell(params, cost)

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (threads); the tuner is unusable afterwards."""

    def describe(self) -> dict[str, Any]:
        """Name, seed and effective options (JSON-safe)."""
        return {"name": self.name, "seed": self.seed, "options": dict(self.options)}


#: Tuner classes by name.
TUNERS: dict[str, type[Tuner]] = {}


def register_tuner(cls: type[Tuner], *, name: str | None = None, replace: bool = False) -> type[Tuner]:
    """Add a tuner class to :data:`TUNERS` (usable as a decorator).

    Parameters
    ----------
    cls : type
        A :class:`Tuner` subclass.
    name : str, optional
        Registry name; default ``cls.name``.
    replace : bool
        Allow replacing an existing entry.
    """
    if not (isinstance(cls, type) and issubclass(cls, Tuner)):
        raise ConfigError("register_tuner needs a Tuner subclass")
    key = name or cls.name
    if not key:
        raise ConfigError("a tuner needs a non-empty name")
    if key in TUNERS and not replace:
        raise ConfigError(f"tuner {key!r} is already registered; pass replace=True")
    TUNERS[key] = cls
    return cls


def available_tuners() -> tuple[str, ...]:
    """Registered tuner names."""
    return tuple(TUNERS)


def make_tuner(
    name: str, space: SearchSpace, seed: int, budget: int, options: Mapping[str, Any] | None = None
) -> Tuner:
    """Instantiate a registered tuner; :class:`ConfigError` if the name is unknown."""
    try:
        cls = TUNERS[name]
    except KeyError:
        raise ConfigError(
            f"unknown tuner {name!r}; choose one of {', '.join(available_tuners())}"
        ) from None
    return cls(space, seed, budget, **dict(options or {}))


# ---------------------------------------------------------------------- random
@register_tuner
class RandomTuner(Tuner):
    """Uniform random search (``random``)."""

    name = "random"

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        super().__init__(space, seed, budget, **options)
        self._rng = np.random.Generator(np.random.PCG64(self.seed))

    def ask(self) -> dict[str, float]:
        """Draw every parameter uniformly within its bounds."""
        return {n: float(self._rng.uniform(lo, hi)) for n, (lo, hi) in self.space.bounds.items()}

    def ask_batch(self, n: int) -> list[dict[str, float]]:
        """``n`` independent draws (the same numbers as ``n`` calls of :meth:`ask`)."""
        return [self.ask() for _ in range(max(1, int(n)))]

    def _tell(self, params: dict[str, float], cost: float) -> None:
        pass

    def snapshot(self) -> dict[str, Any] | None:
        """The generator state."""
        state: dict[str, Any] = dict(self._rng.bit_generator.state)
        return {"bit_generator": state["bit_generator"], "state": {
            "state": str(state["state"]["state"]), "inc": str(state["state"]["inc"])},
            "has_uint32": state["has_uint32"], "uinteger": state["uinteger"]}

    def restore(
        self, history: Sequence[tuple[Mapping[str, float], float]], snapshot: dict[str, Any] | None
    ) -> None:
        """Restore the generator from the snapshot, or replay."""
        if snapshot is None:
            super().restore(history, snapshot)
            return
        self._rng.bit_generator.state = {
            "bit_generator": snapshot["bit_generator"],
            "state": {"state": int(snapshot["state"]["state"]), "inc": int(snapshot["state"]["inc"])},
            "has_uint32": snapshot["has_uint32"], "uinteger": snapshot["uinteger"],
        }
        self.n_told = len(history)


# ----------------------------------------------------------------------- paper
class _Quiet:
    """Context for bayes_opt calls: one BLAS thread, no warnings, no prints, light checks.

    ``bayes_opt`` prints a line for every duplicate point registered, so ``sys.stdout`` is
    swapped for a buffer inside. A Ctrl-C can land anywhere, including inside
    ``__enter__`` (after which ``with`` never calls ``__exit__``) or between the exit
    callbacks, so the original stream is put back in a ``finally`` on both paths;
    otherwise the command's own output (``flexjoint tune --json``) could vanish.
    """

    _controller: Any = None

    def __init__(self) -> None:
        self._stack = contextlib.ExitStack()
        self._stdout = sys.stdout

    def __enter__(self) -> _Quiet:
        import sklearn
        from threadpoolctl import ThreadpoolController

        if _Quiet._controller is None:
            _Quiet._controller = ThreadpoolController()
        st = self._stack
        self._stdout = sys.stdout
        try:
            st.enter_context(_Quiet._controller.limit(limits=1))
            st.enter_context(warnings.catch_warnings())
            warnings.simplefilter("ignore")
            st.enter_context(sklearn.config_context(assume_finite=True, skip_parameter_validation=True))
            sys.stdout = io.StringIO()
        except BaseException:
            self._restore()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._restore()

    def _restore(self) -> None:
        try:
            self._stack.close()
        finally:
            sys.stdout = self._stdout


@register_tuner
class PaperTuner(Tuner):
    """The paper's GP-UCB Bayesian optimization on ``bayes_opt`` (``paper``).

    Options
    -------
    kappa : float
        UCB exploration weight, default 2.576 (the package's and the paper's).
    init_points : int
        Random initial points, default 5 (``maximize``'s default).
    """

    name = "paper"
    defaults: ClassVar[dict[str, Any]] = {"kappa": 2.576, "init_points": 5}

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        super().__init__(space, seed, budget, **options)
        kappa = as_real("kappa", self.options["kappa"])
        init = self.options["init_points"]
        if kappa < 0:
            raise ConfigError(f"kappa must be >= 0, got {kappa}")
        if isinstance(init, bool) or not isinstance(init, int) or init < 1:
            raise ConfigError(f"init_points must be a positive integer, got {init!r}")
        self._init_points = init
        from bayes_opt import BayesianOptimization

        from ._leangp import LeanUCB, lean_copy

        self._opt = BayesianOptimization(
            f=None,
            pbounds=dict(space.bounds),
            # bayes_opt's UCB with a lean one-point evaluation (same numbers, see _leangp)
            acquisition_function=LeanUCB(kappa=kappa),
            random_state=self.seed,
            verbose=0,
            allow_duplicate_points=True,
        )
        # Same GP, same numbers, without scikit-learn's per-call input checks (see _leangp).
        self._opt._gp = lean_copy(self._opt._gp)
        self.n_asked = 0

    @property
    def optimizer(self) -> Any:
        """The underlying ``bayes_opt.BayesianOptimization``."""
        return self._opt

    def ask(self) -> dict[str, float]:
        """A random point for the first ``init_points`` asks, then ``suggest()``."""
        with _Quiet():
            initial = self.n_asked < self._init_points
            raw = self._opt.random_sample(1)[0] if initial else self._opt.suggest()
        self.n_asked += 1
        return {n: float(raw[n]) for n in self.space.names}

    def _tell(self, params: dict[str, float], cost: float) -> None:
        with _Quiet():
            self._opt.register(params=params, target=-cost)  # the one negation: bayes_opt maximizes

    def snapshot(self) -> dict[str, Any] | None:
        """RandomState, number of asks and the acquisition's call counter."""
        st = self._opt._random_state.get_state(legacy=False)
        return {
            "random_state": {
                "key": st["state"]["key"].tolist(), "pos": int(st["state"]["pos"]),
                "has_gauss": int(st["has_gauss"]), "gauss": float(st["gauss"]),
            },
            "n_asked": self.n_asked,
            "acq_i": int(self._opt.acquisition_function.i),
        }

    def restore(
        self, history: Sequence[tuple[Mapping[str, float], float]], snapshot: dict[str, Any] | None
    ) -> None:
        """Register the stored points and restore the random state (or replay if no snapshot)."""
        if snapshot is None:
            super().restore(history, snapshot)
            return
        for params, cost in history:
            self.tell(params, cost)
        try:
            rs = snapshot["random_state"]
            self._opt._random_state.set_state(
                ("MT19937", np.array(rs["key"], dtype=np.uint32), rs["pos"], rs["has_gauss"], rs["gauss"])
            )
            self.n_asked = int(snapshot["n_asked"])
            self._opt.acquisition_function.i = int(snapshot["acq_i"])
        except (KeyError, TypeError, ValueError) as exc:
            raise StudyError(
                f"the stored state of tuner 'paper' is damaged ({exc!r}); start a new study path"
            ) from None


# ---------------------------------------------------------------------- optuna
def _import_optuna(tuner: str) -> Any:
    try:
        import optuna
    except ImportError:
        raise ConfigError(f"tuner {tuner!r} needs Optuna: pip install 'flexjoint[optuna]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


class OptunaTuner(Tuner):
    """Base of the Optuna-backed tuners; subclasses build the sampler."""

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        super().__init__(space, seed, budget, **options)
        optuna = _import_optuna(self.name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sampler = self._sampler(optuna)
            self._study = optuna.create_study(direction="minimize", sampler=sampler)
        self._pending: deque[tuple[dict[str, float], Any]] = deque()

    @abc.abstractmethod
    def _sampler(self, optuna: Any) -> Any:
        """Build the seeded Optuna sampler."""

    def ask(self) -> dict[str, float]:
        """``study.ask()`` and one ``suggest_float`` per free parameter."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trial = self._study.ask()
            params = {n: float(trial.suggest_float(n, lo, hi)) for n, (lo, hi) in self.space.bounds.items()}
        self._pending.append((params, trial))
        return params

    def _tell(self, params: dict[str, float], cost: float) -> None:
        for i, (p, trial) in enumerate(self._pending):
            if _params_equal(p, params):
                del self._pending[i]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    self._study.tell(trial, cost)
                return
        raise ConfigError(f"tuner {self.name!r} was told parameters it did not ask for")


@register_tuner
class TPETuner(OptunaTuner):
    """Optuna's tree-structured Parzen estimator (``tpe``); options are TPESampler's."""

    name = "tpe"
    defaults: ClassVar[dict[str, Any]] = {"n_startup_trials": 10, "multivariate": False}

    def _sampler(self, optuna: Any) -> Any:
        return optuna.samplers.TPESampler(seed=self.seed, **self.options)


@register_tuner
class CmaEsTuner(OptunaTuner):
    """Optuna's CMA-ES sampler (``cmaes``; needs the ``cmaes`` package)."""

    name = "cmaes"
    defaults: ClassVar[dict[str, Any]] = {"n_startup_trials": 1, "sigma0": None, "popsize": None}

    def _sampler(self, optuna: Any) -> Any:
        try:
            import cmaes  # noqa: F401
        except ImportError:
            raise ConfigError(
                "tuner 'cmaes' needs Optuna and cmaes: pip install 'flexjoint[optuna]' cmaes"
            ) from None
        return optuna.samplers.CmaEsSampler(seed=self.seed, **self.options)


# -------------------------------------------------------------------------- de
class _Stop(Exception):
    """Raised inside the DE thread to end it."""


_STOP = object()


@register_tuner
class DETuner(Tuner):
    """SciPy differential evolution as an ask/tell tuner (``de``), the global reference.

    Options are those of :func:`scipy.optimize.differential_evolution` listed in
    :attr:`defaults`.
    """

    name = "de"
    defaults: ClassVar[dict[str, Any]] = {
        "strategy": "best1bin", "popsize": 15, "mutation": (0.5, 1.0), "recombination": 0.7,
        "init": "latinhypercube", "tol": 0.01, "atol": 0.0, "maxiter": 1_000_000,
    }

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        super().__init__(space, seed, budget, **options)
        if isinstance(self.options["mutation"], list):
            self.options["mutation"] = tuple(self.options["mutation"])
        self.restarts = 0
        self._gen: list[dict[str, float]] = []
        self._costs: list[float] = []
        self._given = 0
        self._thread: threading.Thread | None = None
        self._out: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._in: queue.Queue[Any] = queue.Queue()

    # The helper thread runs scipy's DE; its objective hands each generation to the
    # main thread and blocks until the costs come back. Only one side runs at a time,
    # so the sequence of generations is deterministic.
    def _start(self) -> None:
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(self.restarts,)))
        self._out = queue.Queue()
        self._in = queue.Queue()
        out, inp = self._out, self._in
        bounds = list(zip(self.space.lower.tolist(), self.space.upper.tolist(), strict=True))
        opts = dict(self.options)

        def func(x: np.ndarray) -> np.ndarray:
            out.put(("batch", np.array(x, dtype=np.float64).T.copy()))
            costs = inp.get()
            if costs is _STOP:
                raise _Stop
            return np.asarray(costs, dtype=np.float64)

        def run() -> None:
            from scipy.optimize import differential_evolution

            try:
                res = differential_evolution(
                    func, bounds, polish=False, updating="deferred", vectorized=True, rng=rng, **opts
                )
                out.put(("done", res))
            except _Stop:
                return
            except BaseException as exc:  # handed to the main thread
                out.put(("error", exc))

        self._thread = threading.Thread(target=run, name="flexjoint-de", daemon=True)
        self._thread.start()

    def _next_generation(self) -> None:
        while True:
            if self._thread is None:
                self._start()
            kind, payload = self._out.get()
            if kind == "batch":
                self._gen = [self.space.from_vector(row) for row in payload]
                self._costs = []
                self._given = 0
                return
            self._thread = None
            if kind == "error":
                raise payload
            self.restarts += 1  # converged: restart with the next seed

    def ask_batch(self, n: int) -> list[dict[str, float]]:
        """The next up to ``n`` members of the current generation."""
        if self._given == len(self._gen):
            if len(self._costs) < len(self._gen):
                raise ConfigError("tuner 'de' needs the costs of its current generation first")
            self._next_generation()
        k = min(max(1, int(n)), len(self._gen) - self._given)
        out = self._gen[self._given:self._given + k]
        self._given += k
        return [dict(p) for p in out]

    def ask(self) -> dict[str, float]:
        """The next member of the current generation."""
        return self.ask_batch(1)[0]

    def _tell(self, params: dict[str, float], cost: float) -> None:
        i = len(self._costs)
        if i >= self._given or not _params_equal(self._gen[i], params):
            raise ConfigError("tuner 'de' must be told its asks in order")
        self._costs.append(cost)
        if len(self._costs) == len(self._gen):
            self._in.put(list(self._costs))

    def close(self) -> None:
        """Stop the helper thread."""
        if self._thread is not None and self._thread.is_alive():
            self._in.put(_STOP)
            self._thread.join(timeout=5.0)
        self._thread = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        with contextlib.suppress(Exception):
            self.close()


# flexjoint's default tuner lives in its own module; importing it registers ``safe-bo``.
from . import safe as _safe  # noqa: E402, F401
