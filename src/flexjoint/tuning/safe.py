"""``safe-bo``: stability-certified, noise-aware Bayesian optimization, flexjoint's default tuner.

Why not the paper's GP-UCB as it is? On this problem only about 12 % of the paper's
pd-pd search box gives a locally stable sampled-data loop, the cost spans orders of
magnitude near the stability edge, the best gains sit on the box boundary
(``kp2 = 150``), and under the paper's random disturbance every episode's cost is a
noisy sample (standard deviation about 4 % of ``J``). Plain GP-UCB on the raw cost
spends many episodes on unstable gains, models the cost poorly and reports its luckiest
episode. This tuner:

1. **never runs a gain set the analysis already shows unstable**: every candidate is
   checked with the vectorized spectral-radius test
   (:func:`flexjoint.analysis.is_stable_batch`, microseconds per gain set) against
   both the simulator's own sampled-data map (10 Euler steps per control period by
   default) and the exact zero-order-hold map of the continuous plant — the loop of
   the real machine — with a configurable margin: the larger spectral radius must be
   below ``1 - margin``. The option ``stability_maps`` checks one map only. The check
   (:meth:`SafeBOTuner.certify`) restricts the acquisition's domain, so it costs no
   episode;
2. starts from a scrambled Sobol design drawn from the *certified* part of the box;
3. models ``log J`` with a scikit-learn Gaussian process on inputs normalized to the
   unit cube: constant × Matérn-5/2 with one length scale per input plus a learned
   noise term, ``normalize_y=True``, hyperparameters re-estimated (L-BFGS-B) each time
   the data grow by 20 % and reused in between. In ``log J`` the disturbance's
   multiplicative noise is nearly homoscedastic; whether it is not is decided by the
   data (a likelihood-ratio test of a noise level that varies with the cost level,
   :mod:`flexjoint.tuning._noisy`);
4. chooses the next episode by

   * **noise-free objective** (no or a deterministic disturbance, or common random
     numbers): expected improvement over the best posterior mean, on a candidate set of
     uniform points plus Gaussian perturbations around the five best posterior means at
     three scales that shrink over ``horizon`` episodes, clipped to the box (so boundary
     optima are reached); candidates are certified in EI order until one passes;
   * **noisy objective** (a random disturbance with fresh seeds per episode, the
     paper's setting): the knowledge gradient — the expected decrease of the best
     estimated mean cost after one more episode — over the same kind of new candidates
     *and* re-evaluations of the ``incumbents`` best evaluated parameter sets, computed
     exactly from the lower envelope of the updated means. Re-evaluating a promising set
     and exploring a new one are compared on one scale, within the episode budget;
5. **recommends** (:meth:`SafeBOTuner.recommend`) the evaluated parameter set with the
   best estimated mean cost — the lowest told cost when the objective is noise-free,
   the lowest posterior estimate of ``E[J]`` under noise — not the luckiest episode, and
   gives the GP's estimate of that mean with its standard error
   (:meth:`SafeBOTuner.recommendation_estimate`).

Every random choice comes from ``numpy.random.default_rng([seed, n, …])`` where
``n`` is the number of results told, so replaying the told history reproduces the
next suggestion exactly (a killed study resumes bit for bit). Linear algebra runs
with BLAS limited to one thread (``threadpoolctl``): on tiny matrices more threads
only slow it down, badly so on a loaded machine.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, StudyError
from .space import SearchSpace
from .tuners import Tuner, register_tuner

__all__ = ["NoCertifiedGainsError", "SafeBOTuner", "SafeBayesTuner"]


class NoCertifiedGainsError(StudyError):
    """No gain set of the search box is certified stable: a safe tuner runs nothing."""

#: Feasibility oracle: rows of parameters (in parameter units) -> bool per row.
Constraint = Callable[[NDArray[np.float64]], NDArray[np.bool_]]


@lru_cache(maxsize=1)
def _blas_controller() -> Any:
    """One threadpoolctl controller, made after the BLAS libraries the tuner uses are loaded.

    Entering ``threadpool_limits`` rescans every loaded library (milliseconds each time,
    hundreds of times per study); a controller made once limits the same libraries in
    microseconds.
    """
    import scipy.linalg  # noqa: F401 - load SciPy's BLAS before the scan
    import sklearn.gaussian_process  # noqa: F401
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread() -> Any:
    """Context limiting BLAS to one thread (tiny matrices: more threads only add overhead)."""
    return _blas_controller().limit(limits=1)


def _lbfgs(obj: Any, theta: NDArray[np.float64], bounds: NDArray[np.float64]) -> tuple[Any, float]:
    import scipy.optimize

    res = scipy.optimize.minimize(obj, theta, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": 60})
    return res.x, float(res.fun)


class SafeBayesTuner:
    """Stability-certified Bayesian optimization on ``log J`` (ask/tell).

    Two modes. **Noise-free** (``noisy=False``, a deterministic objective): GP-EI over the
    posterior-mean incumbent. **Noisy** (``noisy=True``: episode costs are random draws):
    a GP with learned, possibly heteroscedastic noise (:mod:`flexjoint.tuning._noisy`), the
    knowledge-gradient acquisition over new candidates *and* re-evaluations of the best
    evaluated points, and the recommendation is the evaluated point with the best
    estimated mean cost.

    Parameters
    ----------
    names : sequence of str
        Parameter names (``GAIN_FIELDS`` names).
    lows, highs : sequence of float
        Box bounds, ``low < high``.
    seed : int
        Seed of every random choice.
    constraint : callable, optional
        ``constraint(X) -> bool array`` for rows ``X`` (n, d) in parameter units; only
        rows it accepts are ever suggested. None accepts everything.
    budget : int
        Planned number of episodes (sets how fast the local search narrows).
    n_init : int, optional
        Size of the initial Sobol design (default ``max(2 d, 6)``).
    n_candidates : int
        Acquisition candidates per suggestion.
    refit_growth : float
        Re-estimate GP hyperparameters when the data grew by this factor.
    noisy : bool
        Noise-aware search (see above).
    incumbents : int
        Noisy mode: the best evaluated points (by estimated mean) that the knowledge
        gradient takes as the recommendation's candidates, and that may be re-evaluated.
    intensify : int
        Noisy mode: when positive, the current recommendation is re-evaluated whenever it
        has fewer than ``1 + n // intensify`` episodes (``n`` told so far), so that it
        carries its own sample of episodes; 0 (default) leaves re-evaluation to the
        knowledge gradient alone.
    """

    name = "safe-bo"

    def __init__(
        self,
        names: Sequence[str],
        lows: Sequence[float] | NDArray[np.float64],
        highs: Sequence[float] | NDArray[np.float64],
        seed: int,
        constraint: Constraint | None = None,
        budget: int = 150,
        n_init: int | None = None,
        n_candidates: int = 1200,
        refit_growth: float = 1.2,
        noisy: bool = False,
        incumbents: int = 20,
        intensify: int = 0,
    ) -> None:
        self.names = tuple(names)
        self.lo = np.asarray(lows, dtype=np.float64)
        self.hi = np.asarray(highs, dtype=np.float64)
        if self.lo.shape != (len(self.names),) or self.hi.shape != self.lo.shape:
            raise ConfigError("safe-bo: names, lows and highs must have the same length")
        if not np.all(self.hi > self.lo):
            raise ConfigError("safe-bo: every parameter needs low < high")
        self.d = len(self.names)
        self.seed = int(seed)
        self.constraint = constraint
        self.budget = max(int(budget), 1)
        self.n_init = int(n_init) if n_init is not None else max(2 * self.d, 6)
        self.n_candidates = int(n_candidates)
        self.refit_growth = float(refit_growth)
        self.noisy = bool(noisy)
        self.n_incumbents = int(incumbents)
        self.intensify = int(intensify)
        self._u: list[NDArray[np.float64]] = []
        self._y: list[float] = []
        #: Told parameter sets, exactly as told (a recommendation or re-evaluation returns them).
        self._told: list[dict[str, float]] = []
        self._kernel: Any = None
        self._noise: Any = None
        self._last_fit = 0
        self._post: tuple[int, Any] | None = None
        self._rec: tuple[int, dict[str, float]] | None = None
        self._init_pool: NDArray[np.float64] | None = None
        #: Candidates rejected by the constraint (never run).
        self.rejected = 0
        #: Noisy mode: suggestions that re-evaluated an evaluated point.
        self.reevaluations = 0

    # ------------------------------------------------------------------ helpers
    def _to_x(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.lo + u * (self.hi - self.lo)

    def _feasible(self, u: NDArray[np.float64]) -> NDArray[np.bool_]:
        if self.constraint is None:
            return np.ones(u.shape[0], dtype=bool)
        ok = np.asarray(self.constraint(self._to_x(u)), dtype=bool)
        self.rejected += int((~ok).sum())
        return ok

    def _params(self, u: NDArray[np.float64]) -> dict[str, float]:
        x = self._to_x(u)
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def _pool(self) -> NDArray[np.float64]:
        if self._init_pool is None:
            from scipy.stats import qmc

            sobol = qmc.Sobol(self.d, scramble=True, seed=np.random.default_rng([self.seed, 1]))
            pool = sobol.random(1024)
            self._init_pool = pool[self._feasible(pool)]
            if self._init_pool.shape[0] == 0:
                raise NoCertifiedGainsError(
                    "safe-bo: no gain set of the search box passes the stability check (1024 Sobol "
                    "points tried), so no episode was run; widen the box, lower the margin "
                    "(--tuner-option margin=...), certify on the exact zero-order-hold map only "
                    "(--integrator exact or --tuner-option stability_maps=zoh), or use --tuner paper "
                    "to search it without the check"
                )
        return self._init_pool

    def _targets(self) -> NDArray[np.float64]:
        y = np.asarray(self._y, dtype=np.float64)
        finite = np.isfinite(y) & (y > 0)
        ly = np.full(y.shape, np.nan)
        ly[finite] = np.log(y[finite])
        worst = float(np.max(ly[finite])) if finite.any() else 0.0
        # Diverged (or non-positive) results: one log-unit above the worst finite one.
        ly[~finite] = worst + 1.0
        return ly

    def _gp(self, u: NDArray[np.float64], ly: NDArray[np.float64]) -> Any:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        n = u.shape[0]
        if self._kernel is None or n >= self.refit_growth * self._last_fit:
            kernel = self._kernel
            if kernel is None:
                kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
                    length_scale=np.full(self.d, 0.3), length_scale_bounds=(1e-3, 1e1), nu=2.5
                ) + WhiteKernel(1e-4, (1e-8, 1e-1))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=_lbfgs)
                gp.fit(u, ly)
            self._kernel = gp.kernel_
            self._last_fit = n
            return gp
        gp = GaussianProcessRegressor(kernel=self._kernel, optimizer=None, normalize_y=True)
        return gp.fit(u, ly)

    def _posterior(self) -> Any:
        """Noisy mode: the GP posterior on everything told (hyperparameters refitted on growth)."""
        from ._noisy import Posterior, fit_noisy_gp

        n = len(self._y)
        if self._post is not None and self._post[0] == n:
            return self._post[1]
        u = np.asarray(self._u)
        ly = self._targets()
        if self._kernel is None or n >= self.refit_growth * self._last_fit:
            self._kernel, self._noise = fit_noisy_gp(u, ly, self._kernel, fresh_start=True)
            self._last_fit = n
        post = Posterior(u, ly, self._kernel.k1, self._noise)
        self._post = (n, post)
        return post

    def _unique(self) -> tuple[list[int], NDArray[np.float64]]:
        """First row of every distinct told parameter set, and those rows' inputs."""
        first: dict[tuple[float, ...], int] = {}
        for i, p in enumerate(self._told):
            first.setdefault(tuple(p[n] for n in self.names), i)
        rows = sorted(first.values())
        return rows, np.asarray(self._u)[rows]

    def _count(self, params: Mapping[str, float]) -> int:
        key = tuple(params[n] for n in self.names)
        return sum(1 for p in self._told if tuple(p[n] for n in self.names) == key)

    def _candidates(self, u: NDArray[np.float64], centres: NDArray[np.float64], n: int) -> NDArray[np.float64]:
        rng = np.random.default_rng([self.seed, n, 7])
        m = max(self.n_candidates // 4, 1)
        progress = min(n / self.budget, 1.0)
        parts = [rng.random((m, self.d))]
        for scale in (0.2 * (1 - progress) + 0.03, 0.05 * (1 - progress) + 0.005,
                      0.01 * (1 - progress) + 0.001):
            centre = centres[rng.choice(centres.shape[0], m)]
            parts.append(np.clip(centre + rng.normal(scale=scale, size=(m, self.d)), 0.0, 1.0))
        return np.vstack(parts)

    # ------------------------------------------------------------------ ask/tell
    def ask(self) -> dict[str, float]:
        """Suggest the next parameters (always certified by the constraint)."""
        with _one_blas_thread():
            return self._ask()

    def _ask(self) -> dict[str, float]:
        n = len(self._y)
        pool = self._pool()
        if n < self.n_init and n < pool.shape[0]:
            return self._params(pool[n])
        return self._ask_noisy(n) if self.noisy else self._ask_ei(n)

    def _ask_ei(self, n: int) -> dict[str, float]:
        from scipy.stats import norm

        u = np.asarray(self._u)
        ly = self._targets()
        gp = self._gp(u, ly)
        mu_obs = gp.predict(u)
        incumbent = float(np.min(mu_obs))
        top = np.argsort(mu_obs, kind="stable")[:5]
        cand = self._candidates(u, u[top], n)
        mu, sd = gp.predict(cand, return_std=True)
        sd = np.maximum(sd, 1e-12)
        z = (incumbent - mu) / sd
        ei = (incumbent - mu) * norm.cdf(z) + sd * norm.pdf(z)
        order = np.argsort(-ei, kind="stable")
        for start in range(0, order.size, 64):
            chunk = order[start:start + 64]
            ok = self._feasible(cand[chunk])
            if ok.any():
                return self._params(cand[chunk[int(np.argmax(ok))]])
        # Nothing certified among the candidates: re-use the best certified point seen.
        return dict(self._told[int(np.argmin(ly))])

    def _ask_noisy(self, n: int) -> dict[str, float]:
        from ._noisy import knowledge_gradient

        post = self._posterior()
        rows, uu = self._unique()
        m = post.mean_cost(post.mean(uu))
        order_m = np.argsort(m, kind="stable")
        inc_rows = order_m[: self.n_incumbents]
        incumbents = uu[inc_rows]
        rec_params = self._told[rows[int(order_m[0])]]
        if self.intensify and self._count(rec_params) < 1 + n // self.intensify:
            self.reevaluations += 1
            return dict(rec_params)  # the recommendation earns more samples as the study grows
        new = self._candidates(uu, uu[order_m[:5]], n)
        cand = np.vstack([new, incumbents])
        where = np.concatenate([np.full(new.shape[0], -1), np.arange(inc_rows.size)])
        kg = knowledge_gradient(post, incumbents, cand, where)
        order = np.argsort(-kg, kind="stable")
        for start in range(0, order.size, 64):
            chunk = order[start:start + 64]
            ok = where[chunk] >= 0
            fresh = ~ok
            if fresh.any():
                ok[fresh] = self._feasible(cand[chunk[fresh]])
            if ok.any():
                pick = int(chunk[int(np.argmax(ok))])
                if where[pick] >= 0:  # re-evaluate an evaluated point, with its exact parameters
                    self.reevaluations += 1
                    return dict(self._told[rows[int(inc_rows[where[pick]])]])
                return self._params(cand[pick])
        return dict(self._told[rows[int(order_m[0])]])

    def tell(self, params: Mapping[str, float], cost: float) -> None:
        """Record the cost ``J`` (rad; ``inf`` if diverged) of ``params``."""
        x = np.array([float(params[n]) for n in self.names])
        self._u.append(np.clip((x - self.lo) / (self.hi - self.lo), 0.0, 1.0))
        self._told.append({n: float(params[n]) for n in self.names})
        c = float(cost)
        self._y.append(c if math.isfinite(c) else math.inf)

    def recommend(self) -> dict[str, float] | None:
        """The told parameter set with the best estimated mean cost, or ``None`` before any tell.

        Noise-free: the lowest told cost. Noisy: the lowest posterior estimate of the mean
        cost (``log E[J]`` of the GP with its learned noise) among the distinct told sets.
        """
        if not self._y:
            return None
        n = len(self._y)
        if self._rec is not None and self._rec[0] == n:
            return dict(self._rec[1])
        if not self.noisy or n < self.n_init:
            rec = self._told[int(np.argmin(self._targets()))]
        else:
            with _one_blas_thread():
                post = self._posterior()
                rows, uu = self._unique()
                m = post.mean_cost(post.mean(uu))
            rec = self._told[rows[int(np.argmin(m))]]
        self._rec = (n, rec)
        return dict(rec)

    def recommendation_estimate(self) -> tuple[float, float | None] | None:
        """Noisy mode: the GP's estimate of the recommendation's mean cost ``E[J]`` and its standard error, rad.

        With ``log J`` Gaussian under the posterior (mean ``μ``, latent variance ``s²``) and
        lognormal observation noise ``σ_n²``, ``E[J] = exp(μ + σ_n²/2 + s²/2)`` and its
        standard error is about ``E[J] · s``. ``None`` in the noise-free mode (the study
        then uses the recommendation's own, exact, episodes).
        """
        rec = self.recommend()
        if rec is None or not self.noisy or len(self._y) < self.n_init:
            return None
        post = self._posterior()
        u = np.clip((np.array([rec[n] for n in self.names]) - self.lo) / (self.hi - self.lo), 0.0, 1.0)
        with _one_blas_thread():
            mu, var, _ = post.mean_var(u[None, :])
        s2 = float(var[0]) * post.y_std**2
        log_mean = float(post.to_log(post.mean_cost(mu))[0]) + 0.5 * s2
        est = math.exp(log_mean)
        return est, est * math.sqrt(s2)


# --------------------------------------------------------------------------- registry adapter


@register_tuner
class SafeBOTuner(Tuner):
    """flexjoint's default tuner ``safe-bo`` (see the module docstring).

    Options
    -------
    margin : float
        Stability margin: only gains whose one-period maps (linearized at the set
        point) have spectral radius ``ρ < 1 - margin`` are ever run. Default 0.05.
    stability_maps : {"both", "simulator", "zoh"}
        Which maps must pass (:data:`flexjoint.analysis.STABILITY_MAPS`):

        * ``"both"`` (default): the simulator's own map (the study's integrator: 10
          Euler steps per control period by default, RK4 steps with ``rk4``, the exact
          ZOH map with ``exact``) *and* the exact zero-order-hold map. Every gain set
          run is locally stable in the simulated episodes and in the sampled-data loop
          of the continuous plant, i.e. on the machine the model describes.
        * ``"simulator"``: the simulator's map only. The episodes are locally stable,
          but near the stability edge the machine's loop may not be (example: pd-pd
          ``kp1, kd1, kp2, kd2 = 30.19, 1.107, 142.34, 11.46`` has Euler ρ 0.948 and
          exact-ZOH ρ 1.074).
        * ``"zoh"``: the exact ZOH map only: stable on the machine; a simulated Euler
          episode may still grow (the study then counts it as unstable).
    n_init : int or None
        Initial Sobol design size (default ``max(2 d, 6)``).
    n_candidates : int
        Acquisition candidates per suggestion (default 1200).
    horizon : int
        Episodes over which the local search narrows (default 150, the paper's budget).
        It is an option, not the study budget, so extending a study's budget replays
        the same history. A search space may declare the horizon it needs as an
        attribute ``safe_bo_horizon`` (the n-link arm's
        :attr:`~flexjoint.arm.tuning.ArmSearchSpace.safe_bo_horizon`: 500 beyond four
        free parameters); it replaces the default, an explicit ``horizon`` option wins,
        and the value used is the one stored with the study's tuner options.
    certificate : None, true, str or list of str
        Also require the LMI certificate of the whole FLR gain box
        (:func:`flexjoint.analysis.certificate.tuner_constraint`; needs ``flexjoint[certify]``):
        ``true`` for the study's own map, or ``"euler"``, ``"zoh"``, ``"continuous"``,
        ``"all"`` or a list. Applies to controllers with a fuzzy regulator. Default off.
    noise : {"auto", "on", "off"}
        Noise-aware search. ``auto`` (default): on when the study's episode costs are
        random (a random disturbance with fresh seeds per episode, the paper's setting),
        off for a deterministic objective (no or a deterministic disturbance, or common
        random numbers, ``noise="common"``). ``on``/``off`` force it.
    incumbents : int
        Noise-aware search: how many of the best evaluated parameter sets the knowledge
        gradient weighs as the recommendation and may re-evaluate (default 20).
    intensify : int
        Noise-aware search: re-evaluate the current recommendation whenever it has fewer
        than ``1 + n // intensify`` episodes (``n`` episodes so far), so that its own
        episodes estimate its mean; 0 (default) leaves re-evaluation to the knowledge
        gradient (measured better: the re-evaluations cost search episodes, see
        docs/tuning.md).

    The stability check uses the plant, set point and time grid the study binds with
    :meth:`bind` (the study's own); unbound, the paper's plant, a 1 rad set point and
    the default grid.
    """

    name = "safe-bo"
    defaults: ClassVar[dict[str, Any]] = {
        "margin": 0.05, "stability_maps": "both", "n_init": None, "n_candidates": 1200, "horizon": 150,
        "noise": "auto", "incumbents": 20, "intensify": 0, "certificate": None,
    }
    #: Values of the ``noise`` option.
    NOISE_OPTIONS: ClassVar[tuple[str, ...]] = ("auto", "on", "off")

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        declared = getattr(space, "safe_bo_horizon", None)  # the space's own horizon (the arm's)
        if declared is not None and "horizon" not in options:
            options = {**options, "horizon": declared}
        super().__init__(space, seed, budget, **options)
        if self.options["certificate"] in (None, False):  # off: stored options stay those of earlier studies
            del self.options["certificate"]
        margin = float(self.options["margin"])
        if not (math.isfinite(margin) and 0.0 <= margin < 1.0):
            raise ConfigError(f"safe-bo margin must lie in [0, 1), got {self.options['margin']!r}")
        from ..analysis import STABILITY_MAPS

        maps = self.options["stability_maps"]
        if maps not in STABILITY_MAPS:
            raise ConfigError(
                f"safe-bo stability_maps must be one of {', '.join(STABILITY_MAPS)}, got {maps!r}"
            )
        n_init = self.options["n_init"]
        if n_init is not None and (isinstance(n_init, bool) or not isinstance(n_init, int) or n_init < 1):
            raise ConfigError(f"safe-bo n_init must be a positive integer or null, got {n_init!r}")
        n_cand = self.options["n_candidates"]
        if isinstance(n_cand, bool) or not isinstance(n_cand, int) or n_cand < 8:
            raise ConfigError(f"safe-bo n_candidates must be an integer >= 8, got {n_cand!r}")
        horizon = self.options["horizon"]
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ConfigError(f"safe-bo horizon must be a positive integer, got {horizon!r}")
        noise = self.options["noise"]
        if noise not in self.NOISE_OPTIONS:
            raise ConfigError(f"safe-bo noise must be one of {', '.join(self.NOISE_OPTIONS)}, got {noise!r}")
        inc = self.options["incumbents"]
        if isinstance(inc, bool) or not isinstance(inc, int) or inc < 1:
            raise ConfigError(f"safe-bo incumbents must be a positive integer, got {inc!r}")
        intensify = self.options["intensify"]
        if isinstance(intensify, bool) or not isinstance(intensify, int) or intensify < 0:
            raise ConfigError(f"safe-bo intensify must be a non-negative integer, got {intensify!r}")
        self._maps = str(maps)
        self._margin = margin
        if "certificate" in self.options:  # a bad value or a missing solver fails here, before any episode
            from ..analysis.certificate import tuner_constraint

            tuner_constraint(self.options["certificate"], space.controller, margin)
        # Arm hook: a search space with its own batch stability check (the n-link arm's,
        # flexjoint.arm.tuning.ArmSearchSpace.stability_check) certifies its candidates itself.
        self._space_check = getattr(space, "stability_check", None)
        if self._space_check is None:
            from ..baselines import BASELINES
            from ..controllers import CASCADE
            from ..families import controller_family

            family = controller_family(space.controller)
            if family is not CASCADE and family.name not in BASELINES:
                raise ConfigError(
                    f"safe-bo runs only gain sets the stability analysis certifies, and {space.controller} "
                    "has no linearization in it; tune it with another tuner (random, tpe, cmaes, de)"
                )
            # Family-aware (classical baselines, docs/baselines.md): the free parameters' columns in the
            # family's packed layout; is_stable_batch passes non-cascade controllers to
            # flexjoint.analysis.family_spectral_radius_batch.
            # (a shared footprint name, flr1_blur, sets two columns: _src maps columns to free parameters)
            cols = [(k, c) for k, n in enumerate(space.names) for c in space.columns(n)]
            self._free = np.array([c for _, c in cols], dtype=np.int64)
            self._src = np.array([k for k, _ in cols], dtype=np.int64)
            self._base = space.gains_array([{n: float(lo) for n, lo in zip(space.names, space.lower, strict=True)}])[0]
        self._context: dict[str, Any] = {}
        self._engine = SafeBayesTuner(
            space.names, space.lower, space.upper, self.seed, constraint=self.certify,
            budget=horizon, n_init=n_init, n_candidates=n_cand, noisy=noise == "on", incumbents=inc,
            intensify=intensify,
        )

    def bind(self, *, plant: Any = None, config: Any = None, set_point: Any = 1.0,
             noisy: bool | None = None) -> None:
        """Certify against this plant (PlantParams), SimConfig and set point (rad; per joint for an arm).

        ``noisy`` says whether the study's episode costs are random (a random disturbance
        with fresh seeds per episode); ``None`` leaves the tuner's default.
        """
        point = float(set_point) if np.ndim(set_point) == 0 else tuple(float(v) for v in set_point)  # arm hook
        ctx: dict[str, Any] = {"plant": plant, "set_point": point}
        if config is not None:
            ctx.update(method=config.discretization, control_period=config.control_period, dt=config.dt,
                       e_domain=config.e_domain, de_domain=config.de_domain)
        self._context = ctx
        if self.options["noise"] == "auto" and noisy is not None:
            self._engine.noisy = bool(noisy)

    @property
    def noisy(self) -> bool:
        """Whether the noise-aware search is on (after :meth:`bind`)."""
        return self._engine.noisy

    def certify(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The safety constraint: which rows of free parameters may be run.

        Parameters
        ----------
        x : ndarray, shape (n, d)
            Free parameters in :attr:`space` order (parameter units).

        Returns
        -------
        ndarray of bool, shape (n,)
            True where the linearized one-period maps selected by ``stability_maps``
            (both the simulator's and the exact ZOH map by default) have spectral
            radius below ``1 - margin`` at the bound plant, set point and time grid.
        """
        if self._space_check is not None:  # arm hook (see __init__)
            return np.asarray(self._space_check(x, margin=self._margin, **self._context), dtype=np.bool_)
        from ..analysis import is_stable_batch

        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        gains = np.repeat(self._base[None, :], x.shape[0], axis=0)
        gains[:, self._free] = x[:, self._src]
        ok = np.asarray(is_stable_batch(
            self.space.controller, gains, margin=self._margin, maps=self._maps, **self._context,
        ))
        if self.options.get("certificate") is not None:
            from ..analysis.certificate import tuner_constraint

            ok &= tuner_constraint(self.options["certificate"], self.space.controller, self._margin,
                                   **self._context)(gains, ok)
        return ok

    @property
    def rejected(self) -> int:
        """Candidates the stability check rejected so far (never run)."""
        return self._engine.rejected

    def ask(self) -> dict[str, float]:
        """The next certified suggestion."""
        return self._engine.ask()

    def recommend(self) -> dict[str, float] | None:
        """The told parameter set with the best estimated mean cost (see :class:`SafeBayesTuner`)."""
        return self._engine.recommend()

    def recommendation_estimate(self) -> tuple[float, float | None] | None:
        """The GP's estimate of the recommendation's mean cost and its standard error (noisy mode)."""
        return self._engine.recommendation_estimate()

    def _tell(self, params: dict[str, float], cost: float) -> None:
        self._engine.tell(params, cost)
