"""Robustness: Monte Carlo over randomized plants and real-machine scenarios (docs/benchmark.md).

* :func:`run_batch` — the one route of every large batch of episodes flexjoint runs for
  Monte Carlo and benchmark evaluation (``scheduler=`` names where it runs);
* :func:`cvar`, :func:`summarize`, :class:`EnsembleStats` — the statistics of an ensemble
  of episodes: mean, 95 % CVaR, worst case, failure rate, torque and energy;
* :func:`monte_carlo` — every controller of a set on the same episodes (common random
  numbers: the same seeds, hence the same plant draws, disturbances and sensor noise);
* :func:`local_stability` — the fast sampled-data stability check of each controller on
  each drawn plant, to set the probability of local stability beside the simulated
  failure rate.

Failure
-------
An episode **fails** when

* it diverges (some ``|x_i|`` beyond the divergence limit), or
* its cost is not below that of leaving the plant uncontrolled, ``J₀`` (zero torque on the
  nominal plant, same reference and time grid, :func:`uncontrolled_cost`): with a torque
  limit an unstable loop cannot diverge, but its link spins, or
* it ends away from the reference: ``|x1d(t_{N-1}) - x1(T)| > FAIL_BAND`` (0.1 rad, a tenth
  of the paper's 1 rad step), the last reference sample the controller saw against the
  link angle at the end — a loop that holds the link elsewhere has not done its job.

``mean_cost`` is the mean over the episodes that did not fail;
``cvar95_cost`` and ``worst_cost`` are over every episode, a failed one counting as
``+inf`` (so they are infinite as soon as failures reach the tail).

Seeds
-----
Evaluation episodes of a benchmark seed ``s`` use :func:`evaluation_seeds`:
``SeedSequence([s, stream]).generate_state(n, uint64) >> 1`` — independent of the tuning
studies' seeds (:func:`flexjoint.tuning.episode_seeds`), so evaluation plants are held out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, ParameterError

__all__ = [
    "CVAR_LEVEL",
    "FAIL_BAND",
    "BatchOutputs",
    "EnsembleStats",
    "MonteCarloResult",
    "StabilityEstimate",
    "cvar",
    "evaluation_seeds",
    "failed_episodes",
    "final_errors",
    "local_stability",
    "monte_carlo",
    "register_stability_check",
    "run_batch",
    "summarize",
    "uncontrolled_cost",
]

#: Level of the conditional value at risk reported everywhere (the worst 5 % of episodes).
CVAR_LEVEL = 0.95
#: Largest link error at the end of an episode that did not fail, rad (see the module notes).
FAIL_BAND = 0.1
#: Seed streams of :func:`evaluation_seeds` ("EVAL", "MC").
EVAL_STREAM = 0x4556414C
MC_STREAM = 0x4D43


# ----------------------------------------------------------------------------- statistics

def cvar(values: ArrayLike, level: float = CVAR_LEVEL) -> float:
    """Upper-tail conditional value at risk: the mean of the worst ``1 - level`` of ``values``.

    With the ``n`` values sorted from the largest, ``x₍₁₎ ≥ x₍₂₎ ≥ …``, and the tail mass
    ``m = (1 - level) n = k + f`` (``k`` whole, ``0 ≤ f < 1``)::

        CVaR = (x₍₁₎ + … + x₍ₖ₎ + f · x₍ₖ₊₁₎) / m

    which is Rockafellar and Uryasev's ``min_c c + E[(X - c)⁺] / (1 - level)`` of the
    empirical distribution. ``m < 1`` gives the maximum, ``level = 0`` the mean. A
    ``+inf`` in the tail makes it ``+inf``.

    Parameters
    ----------
    values : array_like, shape (n,)
        Costs (``+inf`` allowed; NaN is refused).
    level : float
        In ``[0, 1)``.

    Examples
    --------
    >>> cvar([1.0, 2.0, 3.0, 4.0], 0.5)
    3.5
    >>> cvar([1.0, 2.0, 3.0, 10.0], 0.9)
    10.0
    """
    lv = float(level)
    if not (math.isfinite(lv) and 0.0 <= lv < 1.0):
        raise ParameterError(f"CVaR level must lie in [0, 1), got {level!r}")
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ParameterError("CVaR of no values")
    if np.isnan(x).any():
        raise ParameterError("CVaR of values with NaN")
    x = -np.sort(-x)
    m = (1.0 - lv) * x.size
    k = min(math.floor(m + 1e-9 * m), x.size)  # (1 - level)·n may fall a rounding error short of a whole number
    f = m - k
    total = float(np.sum(x[:k])) if k else 0.0
    if f > 1e-12 and k < x.size:
        total += f * float(x[k])
    return total / m


@lru_cache(maxsize=32)
def _uncontrolled_cost(reference: Any, config: Any) -> float:
    from .simulate import simulate_batch

    res = simulate_batch("single-pd", np.zeros((1, _n_cascade_params())), reference=reference,
                         disturbance="none", config=config, parallel=False)
    return float(res.cost[0])


def _n_cascade_params() -> int:
    from .controllers import GAIN_FIELDS

    return len(GAIN_FIELDS)


def uncontrolled_cost(reference: Any = "step", config: Any = None) -> float:
    """``J₀``: the cost of leaving the nominal plant uncontrolled (zero torque), rad.

    The failure threshold of :func:`summarize` (see the module notes). Computed once per
    ``(reference, config)`` by the batch kernel: the single PD with ``kp = kd = 0``, no
    disturbance.
    """
    from .references import Reference
    from .simulate import SimConfig

    return _uncontrolled_cost(Reference.from_name(reference), config or SimConfig())


def failed_episodes(
    cost: ArrayLike, diverged: ArrayLike, threshold: float, final_error: ArrayLike | None = None,
    band: float = FAIL_BAND,
) -> NDArray[np.bool_]:
    """Episodes that diverged, cost not below ``threshold``, or end more than ``band`` from the reference.

    ``final_error`` is ``|x1d(t_{N-1}) - x1(T)|`` per episode, rad (not checked when ``None``).
    """
    c = np.asarray(cost, dtype=np.float64)
    out = np.asarray(diverged, dtype=np.bool_) | ~(c < threshold)
    if final_error is not None:
        out |= ~(np.abs(np.asarray(final_error, dtype=np.float64)) <= band)
    return out


def final_errors(reference: Any, config: Any, final_state: ArrayLike) -> NDArray[np.float64]:
    """``|x1d(t_{N-1}) - x1(T)|`` of each episode's final state (rows ``x1 … x4``), rad."""
    from .references import Reference
    from .simulate import SimConfig

    cfg = config or SimConfig()
    x1d, _ = Reference.from_name(reference).evaluate(np.array([(cfg.n_control - 1) * cfg.control_period]))
    return np.abs(float(x1d[0]) - np.asarray(final_state, dtype=np.float64)[:, 0])


@dataclass(frozen=True)
class EnsembleStats:
    """Statistics of an ensemble of episodes (see the module notes for ``failed``).

    Attributes
    ----------
    episodes : int
    mean_cost : float
        Mean cost ``J`` over the episodes that did not fail, rad (NaN if all failed).
    cvar95_cost : float
        Mean of the worst 5 % of the costs, a failed episode counting as ``+inf``, rad.
    worst_cost : float
        Largest cost, ``+inf`` if any episode failed, rad.
    failure_rate : float
        Fraction of episodes that failed.
    divergence_rate : float
        Fraction that diverged (a part of the failures).
    peak_torque : float
        Mean over the episodes that did not fail of each episode's largest applied ``|u|``,
        N·m (NaN if all failed).
    max_peak_torque : float
        The largest applied ``|u|`` of any episode that did not fail, N·m (NaN if all failed).
    mean_effort, mean_energy : float
        Mean ``∫ u² dt`` (N²·m²·s) and mean motor work ``∫ |u θ̇_m| dt`` (J) over the
        episodes that did not fail (NaN if all failed).
    """

    episodes: int
    mean_cost: float
    cvar95_cost: float
    worst_cost: float
    failure_rate: float
    divergence_rate: float
    peak_torque: float
    max_peak_torque: float
    mean_effort: float
    mean_energy: float

    def to_dict(self) -> dict[str, Any]:
        """Every field (non-finite numbers stay floats; strict JSON writers turn them into null)."""
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


def summarize(
    cost: ArrayLike, diverged: ArrayLike, *, threshold: float, final_error: ArrayLike | None = None,
    peak_torque: ArrayLike | None = None, effort: ArrayLike | None = None, energy: ArrayLike | None = None,
    level: float = CVAR_LEVEL,
) -> EnsembleStats:
    """The :class:`EnsembleStats` of per-episode outputs.

    ``threshold`` is the failure cost ``J₀`` (rad) and ``final_error`` the end-of-episode
    link error (rad) of :func:`failed_episodes`.
    """
    c = np.asarray(cost, dtype=np.float64).ravel()
    n = c.size
    if n == 0:
        raise ParameterError("statistics of no episodes")
    fail = failed_episodes(c, diverged, threshold, final_error)
    ok = ~fail
    tail = np.where(fail, np.inf, c)

    def mean_ok(v: ArrayLike | None) -> float:
        if v is None or not ok.any():
            return math.nan
        return float(np.mean(np.asarray(v, dtype=np.float64).ravel()[ok]))

    peak_max = math.nan
    if peak_torque is not None and ok.any():
        peak_max = float(np.max(np.asarray(peak_torque, dtype=np.float64).ravel()[ok]))
    return EnsembleStats(
        episodes=int(n), mean_cost=float(np.mean(c[ok])) if ok.any() else math.nan,
        cvar95_cost=cvar(tail, level), worst_cost=float(np.max(tail)),
        failure_rate=float(fail.mean()), divergence_rate=float(np.mean(np.asarray(diverged, dtype=bool))),
        peak_torque=mean_ok(peak_torque), max_peak_torque=peak_max, mean_effort=mean_ok(effort),
        mean_energy=mean_ok(energy),
    )


# ------------------------------------------------------------------------ batch route

class BatchOutputs(NamedTuple):
    """Per-episode outputs of :func:`run_batch`, in episode order (shape ``(B,)`` each).

    ``cost`` (rad, ``+inf`` if diverged), ``diverged``, ``peak_torque`` (N·m), ``effort``
    (N²·m²·s), ``energy`` (J), ``final_state`` (``(B, 4)``, the last valid state): the
    kernel's outputs (:class:`flexjoint.BatchResult`).
    """

    cost: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    peak_torque: NDArray[np.float64]
    effort: NDArray[np.float64]
    energy: NDArray[np.float64]
    final_state: NDArray[np.float64]


#: Targets :func:`run_batch` accepts in this installation.
SCHEDULERS: tuple[str, ...] = ("in-process",)


def run_batch(
    episodes: Mapping[str, Any], shared: Mapping[str, Any], *, scheduler: Any = None,
) -> BatchOutputs:
    """Run one large batch of episodes: the route of every Monte Carlo and benchmark batch.

    Parameters
    ----------
    episodes : mapping
        :func:`flexjoint.simulate_batch` keyword arguments with one entry per episode
        along their first axis (``gains``, ``seeds``, ``plant``, ``x0``).
    shared : mapping
        The other keyword arguments, shared by every episode (``controller``,
        ``reference``, ``disturbance``, ``config``, ``scenario``).
    scheduler : None, str or flexjoint.execution.Executor
        Where the episodes run: ``None`` or ``"in-process"`` — this process, spread over
        Numba's threads; ``local:N``, a scheduler address ``tcp://HOST:PORT`` or an open
        :class:`flexjoint.execution.Executor` — chunks of the batch on Dask
        (:func:`flexjoint.execution.run_episodes`). An episode's result depends only on its
        own inputs (plant draws and noise come from its seed), so every target gives the
        same numbers.

    Returns
    -------
    BatchOutputs
    """
    from .simulate import simulate_batch

    clash = sorted(set(episodes) & set(shared))
    if clash:
        raise ConfigError(f"batch inputs given both per episode and shared: {', '.join(clash)}")
    if {"record", "parallel"} & (set(episodes) | set(shared)):
        raise ConfigError("run_batch chooses record and parallel itself")
    if scheduler not in (None, *SCHEDULERS):
        from .execution import run_episodes

        got = run_episodes(dict(episodes), dict(shared), scheduler=scheduler,
                           outputs=("cost", "diverged", "peak_torque", "effort", "energy", "final_state"))
        return BatchOutputs(cost=got["cost"], diverged=got["diverged"], peak_torque=got["peak_torque"],
                            effort=got["effort"], energy=got["energy"], final_state=got["final_state"])
    res = simulate_batch(**dict(shared), **dict(episodes), record=False, parallel=True)
    return BatchOutputs(cost=res.cost, diverged=res.diverged, peak_torque=_array(res.peak_torque),
                        effort=_array(res.effort), energy=_array(res.energy), final_state=res.final_state)


def _array(v: NDArray[np.float64] | None) -> NDArray[np.float64]:
    if v is None:  # pragma: no cover - the kernel always reports them
        raise ConfigError("the kernel did not report torque statistics")
    return v


def evaluation_seeds(seed: int, n: int, stream: int = EVAL_STREAM) -> NDArray[np.int64]:
    """``n`` episode seeds in ``[0, 2**63 - 1]`` derived from ``seed`` (see the module notes)."""
    from .tuning.objective import check_study_seed

    s = check_study_seed(seed)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"number of episodes must be a positive integer, got {n!r}")
    state = np.random.SeedSequence([s, int(stream)]).generate_state(int(n), dtype=np.uint64)
    return (state >> np.uint64(1)).astype(np.int64)


# ----------------------------------------------------------------------- Monte Carlo

@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """One controller's episodes of a Monte Carlo run.

    Attributes
    ----------
    label : str
        The name the set was given.
    controller : str
    scenario : Scenario
    seeds : ndarray of int64, (N,)
        Episode seeds (the same for every set of the run).
    cost, diverged, peak_torque, effort, energy : ndarray, (N,)
        Per-episode outputs (:class:`BatchOutputs`).
    final_error : ndarray, (N,)
        ``|x1d(t_{N-1}) - x1(T)|``, rad.
    threshold : float
        Failure threshold ``J₀``, rad.
    """

    label: str
    controller: str
    scenario: Any
    seeds: NDArray[np.int64]
    cost: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    peak_torque: NDArray[np.float64]
    effort: NDArray[np.float64]
    energy: NDArray[np.float64]
    final_error: NDArray[np.float64]
    threshold: float

    @property
    def failed(self) -> NDArray[np.bool_]:
        """Per-episode failure (:func:`failed_episodes`)."""
        return failed_episodes(self.cost, self.diverged, self.threshold, self.final_error)

    @property
    def stats(self) -> EnsembleStats:
        """The ensemble statistics."""
        return summarize(self.cost, self.diverged, threshold=self.threshold, final_error=self.final_error,
                         peak_torque=self.peak_torque, effort=self.effort, energy=self.energy)


def monte_carlo(
    sets: Mapping[str, Any],
    scenario: Any = "randomized",
    *,
    episodes: int = 10_000,
    seed: int = 0,
    seeds: ArrayLike | None = None,
    reference: Any = "step",
    disturbance: Any = None,
    config: Any = None,
    plant: Any = None,
    scheduler: Any = None,
) -> dict[str, MonteCarloResult]:
    """Run every controller of ``sets`` on the same ``episodes`` episodes of ``scenario``.

    Parameters
    ----------
    sets : mapping of str to controller spec
        Label → controller (a :class:`~flexjoint.ControllerSpec` or another family's spec).
    scenario : Scenario or str
        Real-machine scenario (default ``"randomized"``: ±20 % plant spread).
    episodes : int
        Episodes per controller (ignored when ``seeds`` is given).
    seed : int
        Seed of the episode seeds (:func:`evaluation_seeds`, Monte Carlo stream).
    seeds : array_like of int, optional
        The episode seeds themselves.
    reference, disturbance, config, plant
        As for :func:`flexjoint.simulate_batch` (``disturbance=None``: the scenario's).
    scheduler : optional
        Passed to :func:`run_batch`.

    Returns
    -------
    dict of str to MonteCarloResult
        In the order of ``sets``. Every set sees the same plants, disturbances and noise.

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> mc = monte_carlo({"PD": paper_preset("pd-pd")}, episodes=64)
    >>> mc["PD"].stats.episodes
    64
    """
    from .families import controller_family, pack_rows
    from .scenarios import Scenario
    from .simulate import SimConfig

    scen = Scenario.from_name(scenario)
    cfg = config or SimConfig()
    sd = evaluation_seeds(seed, episodes, MC_STREAM) if seeds is None else np.atleast_1d(
        np.asarray(seeds, dtype=np.int64))
    threshold = uncontrolled_cost(reference, cfg)
    groups: dict[str, list[str]] = {}
    for label, spec in sets.items():
        groups.setdefault(getattr(spec, "name", ""), []).append(label)
    out: dict[str, MonteCarloResult] = {}
    for name, labels in groups.items():
        family = controller_family(name)
        rows = pack_rows(family, [sets[lb] for lb in labels])
        k, n = len(labels), sd.shape[0]
        shared: dict[str, Any] = {"controller": name, "reference": reference, "disturbance": disturbance,
                                  "config": cfg, "scenario": scen}
        if plant is not None:
            shared["plant"] = plant
        res = run_batch({"gains": np.repeat(rows, n, axis=0), "seeds": np.tile(sd, k)}, shared,
                        scheduler=scheduler)
        err = final_errors(reference, cfg, res.final_state)
        for i, lb in enumerate(labels):
            part = slice(i * n, (i + 1) * n)
            out[lb] = MonteCarloResult(
                label=lb, controller=name, scenario=scen, seeds=sd.copy(), cost=res.cost[part].copy(),
                diverged=res.diverged[part].copy(), peak_torque=res.peak_torque[part].copy(),
                effort=res.effort[part].copy(), energy=res.energy[part].copy(), final_error=err[part].copy(),
                threshold=threshold,
            )
    return {lb: out[lb] for lb in sets}


# -------------------------------------------------------------------- local stability

#: ``check(controller, gains (k, P), plant: PlantParams, set_point, config) -> ρ (k,)`` per family.
StabilityCheck = Callable[[str, NDArray[np.float64], Any, float, Any], NDArray[np.float64]]
_CHECKS: dict[str, StabilityCheck] = {}


def register_stability_check(family: str, check: StabilityCheck) -> None:
    """Register the fast sampled-data stability check of a controller family.

    ``check(controller, gains, plant, set_point, config)`` returns the spectral radius of
    the linearized one-control-period map of each packed gain row (``< 1``: locally
    stable). Families without one are reported as "n/a".
    """
    if not callable(check):
        raise ConfigError("a stability check must be callable")
    _CHECKS[str(family)] = check


def _cascade_check(name: str, gains: NDArray[np.float64], plant: Any, set_point: float, config: Any) -> Any:
    from .analysis import spectral_radius_batch, stability_methods

    # the larger radius of the simulator's map and the exact zero-order-hold map
    return spectral_radius_batch(
        name, gains, plant=plant, set_point=set_point, method=stability_methods(config.discretization),
        control_period=config.control_period, dt=config.dt, e_domain=config.e_domain,
        de_domain=config.de_domain,
    )


def _baseline_check(name: str, gains: NDArray[np.float64], plant: Any, set_point: float, config: Any) -> Any:
    from .analysis import family_spectral_radius_batch, stability_methods
    from .plant import PlantParams

    # The drawn plant is the true one; the controller keeps its nominal model. The larger
    # radius of the simulator's map and the exact zero-order-hold map.
    radii = [
        family_spectral_radius_batch(
            name, gains, plant=plant, set_point=set_point, discretization=method,
            model=PlantParams(), control_period=config.control_period, dt=config.dt,
        )
        for method in stability_methods(config.discretization)
    ]
    return np.maximum.reduce(radii)


register_stability_check("cascade", _cascade_check)
for _family in ("lqr", "feedback-linearization", "composite"):
    register_stability_check(_family, _baseline_check)


@dataclass(frozen=True, eq=False)
class StabilityEstimate:
    """Local stability of one controller over drawn plants.

    Attributes
    ----------
    label, controller : str
    stable : ndarray of bool, (M,), or None
        Verdict per plant; ``None`` when the family has no stability check ("n/a").
    """

    label: str
    controller: str
    stable: NDArray[np.bool_] | None

    @property
    def plants(self) -> int:
        """Number of plants checked (0 if n/a)."""
        return 0 if self.stable is None else int(self.stable.size)

    @property
    def probability(self) -> float | None:
        """Fraction of plants on which the loop is locally stable (``None``: n/a)."""
        return None if self.stable is None else float(self.stable.mean())

    @property
    def interval(self) -> tuple[float, float] | None:
        """Wilson 95 % interval of :attr:`probability`."""
        if self.stable is None:
            return None
        return wilson_interval(int(self.stable.sum()), int(self.stable.size))


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n <= 0:
        raise ParameterError("Wilson interval of no trials")
    p = successes / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def local_stability(
    sets: Mapping[str, Any], plants: ArrayLike, *, set_point: float = 1.0, config: Any = None,
) -> dict[str, StabilityEstimate]:
    """The fast sampled-data stability check of every controller of ``sets`` on every plant.

    For the paper's controllers this is :func:`flexjoint.analysis.spectral_radius_batch`
    (``ρ < 1`` on both the simulator's map and the exact zero-order-hold map, the larger
    radius of the two), on each drawn plant with the controller knowing that plant; other
    families use the check registered with :func:`register_stability_check`, or are
    "n/a" (``stable is None``).

    Parameters
    ----------
    sets : mapping of str to controller spec
    plants : array_like, shape (M, 7)
        Packed plant rows (:data:`flexjoint.plant.PLANT_FIELDS` order), e.g. the plants a
        randomized scenario drew (:meth:`flexjoint.scenarios.Randomization.draw`).
    set_point : float
        Link set point, rad (the step reference's amplitude).
    config : SimConfig, optional
        Time grid and integrator (its discretization and the exact zero-order hold are
        checked).
    """
    from .families import controller_family, pack_rows
    from .plant import PLANT_FIELDS, PlantParams
    from .simulate import SimConfig

    cfg = config or SimConfig()
    rows = np.atleast_2d(np.asarray(plants, dtype=np.float64))
    if rows.ndim != 2 or rows.shape[1] != len(PLANT_FIELDS):
        raise ParameterError(f"plants must have shape (M, {len(PLANT_FIELDS)})")
    by_name: dict[str, list[str]] = {}
    for label, spec in sets.items():
        by_name.setdefault(spec.name, []).append(label)
    verdict: dict[str, NDArray[np.bool_] | None] = {}
    checks: dict[str, tuple[StabilityCheck, NDArray[np.float64]]] = {}
    for name, labels in by_name.items():
        family = controller_family(name)
        check = _CHECKS.get(family.name)
        if check is None or family.pack is None:
            for lb in labels:
                verdict[lb] = None
            continue
        checks[name] = (check, pack_rows(family, [sets[lb] for lb in labels]))
        for lb in labels:
            verdict[lb] = np.zeros(rows.shape[0], dtype=np.bool_)
    # plants outer: a plant's sampled-data matrices are computed once for every controller
    for m, row in enumerate(rows):
        plant = PlantParams(**dict(zip(PLANT_FIELDS, row.tolist(), strict=True)))
        for name, (check, gains) in checks.items():
            rho = np.asarray(check(name, gains, plant, float(set_point), cfg), dtype=np.float64)
            for i, lb in enumerate(by_name[name]):
                v = verdict[lb]
                if v is not None:
                    v[m] = bool(rho[i] < 1.0)
    return {lb: StabilityEstimate(label=lb, controller=sets[lb].name, stable=verdict[lb]) for lb in sets}

