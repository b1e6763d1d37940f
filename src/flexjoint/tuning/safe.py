"""``safe-bo``: stability-certified Bayesian optimization, flexjoint's default tuner.

Why not the paper's GP-UCB as it is? On this problem only about 13 % of the paper's
pd-pd search box gives a locally stable sampled-data loop, the cost spans orders of
magnitude near the stability edge, and the best gains sit on the box boundary
(``kp2 = 150``). Plain GP-UCB on the raw cost spends many episodes on unstable gains
and models the cost poorly. This tuner:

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
3. models ``log J`` with a scikit-learn Gaussian process — inputs normalized to the
   unit cube, constant × Matérn-5/2 ARD kernel plus a white-noise term (learned, so
   noisy objectives under random disturbances are handled), ``normalize_y=True`` —
   re-estimating the hyperparameters (L-BFGS-B, warm-started) each time the data
   grow by 20 % and reusing them in between;
4. maximizes expected improvement over the posterior-mean incumbent (noise-robust)
   on a candidate set: uniform points plus Gaussian perturbations around the five
   best posterior means at three scales that shrink with the budget used, clipped to
   the box (so boundary optima are reached); candidates are certified in EI order
   until one passes.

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


def _lbfgs(obj: Any, theta: NDArray[np.float64], bounds: NDArray[np.float64]) -> tuple[Any, float]:
    import scipy.optimize

    res = scipy.optimize.minimize(obj, theta, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": 60})
    return res.x, float(res.fun)


class SafeBayesTuner:
    """Stability-certified GP-EI tuner on ``log J`` (ask/tell).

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
        self._u: list[NDArray[np.float64]] = []
        self._y: list[float] = []
        self._kernel: Any = None
        self._last_fit = 0
        self._init_pool: NDArray[np.float64] | None = None
        #: Candidates rejected by the constraint (never run).
        self.rejected = 0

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

    # ------------------------------------------------------------------ ask/tell
    def ask(self) -> dict[str, float]:
        """Suggest the next parameters (always certified by the constraint)."""
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):
            return self._ask()

    def _ask(self) -> dict[str, float]:
        from scipy.stats import norm

        n = len(self._y)
        pool = self._pool()
        if n < self.n_init and n < pool.shape[0]:
            return self._params(pool[n])
        u = np.asarray(self._u)
        ly = self._targets()
        gp = self._gp(u, ly)
        mu_obs = gp.predict(u)
        incumbent = float(np.min(mu_obs))
        rng = np.random.default_rng([self.seed, n, 7])
        m = max(self.n_candidates // 4, 1)
        progress = min(n / self.budget, 1.0)
        top = np.argsort(mu_obs, kind="stable")[:5]
        parts = [rng.random((m, self.d))]
        for scale in (0.2 * (1 - progress) + 0.03, 0.05 * (1 - progress) + 0.005,
                      0.01 * (1 - progress) + 0.001):
            centre = u[rng.choice(top, m)]
            parts.append(np.clip(centre + rng.normal(scale=scale, size=(m, self.d)), 0.0, 1.0))
        cand = np.vstack(parts)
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
        return self._params(u[int(np.argmin(ly))])

    def tell(self, params: Mapping[str, float], cost: float) -> None:
        """Record the cost ``J`` (rad; ``inf`` if diverged) of ``params``."""
        x = np.array([float(params[n]) for n in self.names])
        self._u.append(np.clip((x - self.lo) / (self.hi - self.lo), 0.0, 1.0))
        c = float(cost)
        self._y.append(c if math.isfinite(c) else math.inf)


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
        the same history.

    The stability check uses the plant, set point and time grid the study binds with
    :meth:`bind` (the study's own); unbound, the paper's plant, a 1 rad set point and
    the default grid.
    """

    name = "safe-bo"
    defaults: ClassVar[dict[str, Any]] = {
        "margin": 0.05, "stability_maps": "both", "n_init": None, "n_candidates": 1200, "horizon": 150,
    }

    def __init__(self, space: SearchSpace, seed: int, budget: int, **options: Any) -> None:
        super().__init__(space, seed, budget, **options)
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
        from ..controllers import GAIN_FIELDS

        self._margin = margin
        self._maps = str(maps)
        self._free = np.array([GAIN_FIELDS.index(n) for n in space.names], dtype=np.int64)
        self._base = space.gains_array([{n: float(lo) for n, lo in zip(space.names, space.lower, strict=True)}])[0]
        self._context: dict[str, Any] = {}
        self._engine = SafeBayesTuner(
            space.names, space.lower, space.upper, self.seed, constraint=self.certify,
            budget=horizon, n_init=n_init, n_candidates=n_cand,
        )

    def bind(self, *, plant: Any = None, config: Any = None, set_point: float = 1.0) -> None:
        """Certify against this plant (PlantParams), SimConfig and set point (rad)."""
        ctx: dict[str, Any] = {"plant": plant, "set_point": float(set_point)}
        if config is not None:
            ctx.update(method=config.discretization, control_period=config.control_period, dt=config.dt,
                       e_domain=config.e_domain, de_domain=config.de_domain)
        self._context = ctx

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
        from ..analysis import is_stable_batch

        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        gains = np.repeat(self._base[None, :], x.shape[0], axis=0)
        gains[:, self._free] = x
        return np.asarray(is_stable_batch(
            self.space.controller, gains, margin=self._margin, maps=self._maps, **self._context,
        ))

    @property
    def rejected(self) -> int:
        """Candidates the stability check rejected so far (never run)."""
        return self._engine.rejected

    def ask(self) -> dict[str, float]:
        """The next certified suggestion."""
        return self._engine.ask()

    def _tell(self, params: dict[str, float], cost: float) -> None:
        self._engine.tell(params, cost)
