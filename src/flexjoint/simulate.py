"""Simulation front end: configuration, batch runs and typed results.

:func:`simulate_batch` runs ``B`` episodes in the compiled kernel
(:mod:`flexjoint.kernel`), each with its own controller, gains, plant parameters,
initial state and seed; :func:`simulate` runs one and returns a :class:`Trajectory`.

Examples
--------
>>> from flexjoint import paper_preset, simulate
>>> traj = simulate(paper_preset("fuzzy-fuzzy"))
>>> traj.diverged, round(traj.cost, 3) > 0
(False, True)
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, positive
from .controllers import (
    CONTROLLERS,
    GAIN_FIELDS,
    N_GAINS,
    ControllerSpec,
    controller_mode,
    fuzzy_domain_array,
)
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .fuzzy import DE_DOMAIN, E_DOMAIN
from .kernel import CONTROL_SIGNALS, INTEGRATORS, N_CONTROL_SIGNALS, run_batch, run_batch_serial
from .metrics import Metrics, compute_metrics
from .plant import PLANT_FIELDS, PlantParams
from .references import Reference

__all__ = [
    "MAX_SEED",
    "BatchResult",
    "SimConfig",
    "Trajectory",
    "simulate",
    "simulate_batch",
]

#: Largest accepted seed (seeds are stored as signed 64-bit integers).
MAX_SEED = 2**63 - 1
#: Largest number of integration steps of one episode (guards against absurd grids).
MAX_STEPS = 10**7


@dataclass(frozen=True)
class SimConfig:
    """Time grid and integrator (SPEC.md §2).

    Parameters
    ----------
    dt : float
        Integration (Euler) step, s. Default 0.005.
    control_period : float
        Control period ``Tc``, s; must be a whole number of ``dt``. Default 0.05.
    duration : float
        Episode length, s; must be a whole number of ``Tc``. Default 10.
    integrator : {"euler", "rk4", "exact"}
        Forward Euler (the paper's), classical RK4 over each ``dt``, or ``exact``: the
        exact zero-order-hold response, each ``dt`` interval (torque and disturbance
        held) integrated by adaptive Dormand–Prince 5(4) to a local tolerance of
        1e-10 relative, 1e-12 absolute. With ``exact``, ``dt`` only sets the output grid
        and how often a ``uniform`` disturbance is redrawn.
    divergence_limit : float
        An episode stops as diverged when any ``|x_i|`` exceeds this. Default 1e6.
    e_domain, de_domain : (float, float)
        FLR input domains (rad, rad/s).
    """

    dt: float = 0.005
    control_period: float = 0.05
    duration: float = 10.0
    integrator: str = "euler"
    divergence_limit: float = 1e6
    e_domain: tuple[float, float] = E_DOMAIN
    de_domain: tuple[float, float] = DE_DOMAIN

    def __post_init__(self) -> None:
        dt = positive("dt", self.dt)
        tc = positive("control_period", self.control_period)
        duration = positive("duration", self.duration)
        positive("divergence_limit", self.divergence_limit)
        if self.integrator not in INTEGRATORS:
            raise ConfigError(
                f"unknown integrator {self.integrator!r}; choose one of {', '.join(INTEGRATORS)}"
            )
        spc = round(tc / dt)
        if spc < 1 or abs(spc * dt - tc) > 1e-9 * tc:
            raise ParameterError(
                f"control_period {tc} s is not a whole number of Euler steps dt = {dt} s"
            )
        n = round(duration / tc)
        if n < 1 or abs(n * tc - duration) > 1e-9 * duration:
            raise ParameterError(
                f"duration {duration} s is not a whole number of control periods {tc} s"
            )
        if n * spc > MAX_STEPS:
            raise ParameterError(
                f"duration / dt = {n * spc:.3g} integration steps exceeds the limit {MAX_STEPS:.0e}; "
                "use a larger dt or a shorter duration"
            )
        for name in ("e_domain", "de_domain"):
            lo, hi = (as_real(name, v) for v in getattr(self, name))
            if not lo < hi:
                raise ParameterError(f"{name} must have lower < upper, got {(lo, hi)}")
            object.__setattr__(self, name, (lo, hi))

    @property
    def discretization(self) -> str:
        """The analysis' name for this integrator's control-period map.

        ``euler`` and ``rk4`` map to themselves, ``exact`` to the exact zero-order hold
        ``zoh`` (see :func:`flexjoint.analysis.discretize`).
        """
        return "zoh" if self.integrator == "exact" else self.integrator

    @property
    def steps_per_control(self) -> int:
        """Integration steps per control period (10 by default)."""
        return round(self.control_period / self.dt)

    @property
    def n_control(self) -> int:
        """Control steps per episode (200 by default)."""
        return round(self.duration / self.control_period)

    @property
    def n_steps(self) -> int:
        """Integration steps per episode (2000 by default)."""
        return self.n_control * self.steps_per_control

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a dictionary."""
        return asdict(self)


def _as_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} must be numbers, got {value!r}") from None


def _check_seeds(seeds: ArrayLike) -> NDArray[np.int64]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        seeds = [int(seeds)]
    if isinstance(seeds, (list, tuple)) and all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in seeds
    ):
        bad = [int(v) for v in seeds if not 0 <= int(v) <= MAX_SEED]
        if bad:
            raise ParameterError(f"seeds must lie in [0, 2**63 - 1], got {bad[0]}")
    arr = np.asarray(seeds)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.float64)
        else:
            raise ParameterError(f"seeds must be integers, got {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() > MAX_SEED):
        raise ParameterError(f"seeds must lie in [0, 2**63 - 1], got {arr.min()} … {arr.max()}")
    return arr.astype(np.int64)


def _plants_array(plant: PlantParams | Sequence[PlantParams] | ArrayLike | None) -> NDArray[np.float64]:
    if plant is None:
        return PlantParams().to_array()[None, :]
    if isinstance(plant, PlantParams):
        return plant.to_array()[None, :]
    if isinstance(plant, Sequence) and plant and isinstance(plant[0], PlantParams):
        return np.stack([p.to_array() for p in plant])  # type: ignore[union-attr]
    arr = np.atleast_2d(_as_float_array("plant", plant))  # type: ignore[arg-type]
    if arr.ndim != 2 or arr.shape[1] != len(PLANT_FIELDS):
        raise ParameterError(f"plant array must have shape (B, {len(PLANT_FIELDS)})")
    for i, name in enumerate(PLANT_FIELDS):
        col = arr[:, i]
        allow_zero = name in ("g", "mu")
        if not np.all(np.isfinite(col)) or np.any(col < 0) or (not allow_zero and np.any(col == 0)):
            need = "non-negative" if allow_zero else "positive"
            raise ParameterError(f"plant {name} must be finite and {need}")
    return arr


@dataclass(frozen=True)
class Trajectory:
    """One simulated episode.

    Attributes
    ----------
    controller : ControllerSpec
        Controller and gains used.
    t : ndarray, shape (S,)
        Integration-grid times, s (``S = n_steps + 1`` unless the episode diverged).
    states : ndarray, shape (S, 4)
        ``x1 … x4`` on that grid (rad, rad/s, rad, rad/s).
    t_control : ndarray, shape (N,)
        Control instants ``t_n``, s.
    signals : dict of ndarray
        Per control step: ``x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2``
        (``x3d`` is NaN for single-pd).
    disturbance_values : ndarray, shape (S - 1, 2)
        ``(d1, d2)`` applied over each integration step, rad/s².
    metrics : Metrics
        Cost and derived metrics.
    """

    controller: ControllerSpec
    reference: Reference
    disturbance: Disturbance
    seed: int
    plant: PlantParams
    config: SimConfig
    x0: tuple[float, float, float, float]
    t: NDArray[np.float64]
    states: NDArray[np.float64]
    t_control: NDArray[np.float64]
    signals: dict[str, NDArray[np.float64]]
    disturbance_values: NDArray[np.float64]
    metrics: Metrics = field(repr=False)

    @property
    def cost(self) -> float:
        """The paper's cost ``J`` (rad), ``+inf`` if diverged."""
        return self.metrics.cost

    @property
    def diverged(self) -> bool:
        """Whether the episode diverged."""
        return self.metrics.diverged

    def __getattr__(self, name: str) -> NDArray[np.float64]:
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(name)

    def control_rate_table(self) -> tuple[list[str], NDArray[np.float64]]:
        """Columns and rows sampled at the control instants (states at ``t_n``)."""
        spc = self.config.steps_per_control
        n = self.t_control.size
        idx = np.minimum(np.arange(n) * spc, self.states.shape[0] - 1)
        cols = ["t", "x1", "x2", "x3", "x4", *CONTROL_SIGNALS]
        data = np.column_stack([self.t_control, self.states[idx]] + [self.signals[c] for c in CONTROL_SIGNALS])
        return cols, data

    def to_csv(self, path: str | Path) -> Path:
        """Write the control-rate table to ``path`` (CSV, 17 significant digits)."""
        cols, data = self.control_rate_table()
        path = Path(path)
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(cols)
            writer.writerows([repr(float(v)) for v in row] for row in data)
        return path

    def states_to_csv(self, path: str | Path) -> Path:
        """Write the integration-grid states and disturbances to ``path`` (CSV)."""
        path = Path(path)
        d = np.vstack([self.disturbance_values, np.full((1, 2), np.nan)])[: self.t.size]
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["t", "x1", "x2", "x3", "x4", "d1", "d2"])
            for row in np.column_stack([self.t, self.states, d]):
                writer.writerow([repr(float(v)) for v in row])
        return path

    def to_dict(self) -> dict[str, Any]:
        """Configuration and metrics as a strict-JSON-safe dictionary."""
        return {
            "controller": self.controller.name,
            "gains": self.controller.to_mapping(),
            "reference": self.reference.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "seed": self.seed,
            "plant": self.plant.to_dict(),
            "config": self.config.to_dict(),
            "x0": list(self.x0),
            "metrics": self.metrics.to_dict(),
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return path

    def summary(self) -> str:
        """A short readable description."""
        m = self.metrics
        def fmt(v: float | None, unit: str = "") -> str:
            return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}{unit}"
        lines = [
            f"controller {self.controller.name}, reference {self.reference.kind}, "
            f"disturbance {self.disturbance.kind} (seed {self.seed})",
            f"  cost J = {fmt(m.cost, ' rad')}" + ("  (DIVERGED)" if m.diverged else ""),
            f"  overshoot {fmt(m.overshoot_pct, ' %')}, settling (2 %) {fmt(m.settling_time_s, ' s')}, "
            f"final |e1| {fmt(m.final_error, ' rad')}, peak |u| {fmt(m.peak_torque, ' N·m')}",
        ]
        return "\n".join(lines)


@dataclass(frozen=True)
class BatchResult:
    """Result of :func:`simulate_batch`.

    Attributes
    ----------
    cost : ndarray, shape (B,)
        Cost ``J`` per episode (rad); ``+inf`` where diverged.
    diverged : ndarray of bool, shape (B,)
    n_control_done : ndarray of int, shape (B,)
        Control steps started before the episode ended.
    n_states : ndarray of int, shape (B,)
        Valid rows of ``states`` per episode.
    final_state : ndarray, shape (B, 4)
        Last valid state.
    states, signals, disturbance_values : ndarray or None
        Recorded data (``record=True``): shapes (B, n_steps + 1, 4),
        (B, n_control, 9) and (B, n_steps, 2).
    """

    cost: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    n_control_done: NDArray[np.int64]
    n_states: NDArray[np.int64]
    final_state: NDArray[np.float64]
    states: NDArray[np.float64] | None
    signals: NDArray[np.float64] | None
    disturbance_values: NDArray[np.float64] | None
    controllers: tuple[str, ...]
    gains: NDArray[np.float64]
    plants: NDArray[np.float64]
    x0: NDArray[np.float64]
    seeds: NDArray[np.int64]
    reference: Reference
    disturbance: Disturbance
    config: SimConfig

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    def trajectory(self, b: int = 0) -> Trajectory:
        """Episode ``b`` as a :class:`Trajectory` (requires ``record=True``)."""
        if self.states is None or self.signals is None or self.disturbance_values is None:
            raise ConfigError("trajectories were not recorded; call simulate_batch(..., record=True)")
        ns = int(self.n_states[b])
        nc = int(self.n_control_done[b])
        cfg = self.config
        name = self.controllers[b]
        flat = dict(zip(GAIN_FIELDS, self.gains[b].tolist(), strict=True))
        need = ControllerSpec.flat_fields(name)
        spec = ControllerSpec.from_flat(name, {k: flat[k] for k in need})
        sig = {c: self.signals[b, :nc, i].copy() for i, c in enumerate(CONTROL_SIGNALS)}
        t: NDArray[np.float64] = np.arange(ns, dtype=np.float64) * cfg.dt
        t_control: NDArray[np.float64] = np.arange(nc, dtype=np.float64) * cfg.control_period
        plant = PlantParams(**dict(zip(PLANT_FIELDS, self.plants[b].tolist(), strict=True)))
        step = None
        horizon = cfg.duration
        if self.reference.kind == "step":
            step = (self.reference.amplitude, float(self.x0[b, 0]))
            horizon = min(cfg.duration, self.reference.switch_time)
        metrics = compute_metrics(
            cost=float(self.cost[b]), diverged=bool(self.diverged[b]),
            control_period=cfg.control_period, t_control=t_control, e1=sig["e1"], u=sig["u"],
            t=t, x1=self.states[b, :ns, 0], step=step, duration=horizon,
        )
        return Trajectory(
            controller=spec, reference=self.reference, disturbance=self.disturbance,
            seed=int(self.seeds[b]), plant=plant, config=cfg,
            x0=tuple(float(v) for v in self.x0[b]),  # type: ignore[arg-type]
            t=t, states=self.states[b, :ns].copy(), t_control=t_control, signals=sig,
            disturbance_values=self.disturbance_values[b, : ns - 1].copy(), metrics=metrics,
        )



def simulate_batch(
    controller: str | ControllerSpec | Sequence[ControllerSpec],
    gains: ArrayLike | None = None,
    *,
    plant: PlantParams | Sequence[PlantParams] | ArrayLike | None = None,
    x0: ArrayLike | None = None,
    seeds: ArrayLike = 0,
    reference: str | Reference = "step",
    disturbance: str | Disturbance = "none",
    config: SimConfig | None = None,
    record: bool = False,
    parallel: bool = True,
) -> BatchResult:
    """Run a batch of episodes in the compiled kernel.

    Parameters
    ----------
    controller : str, ControllerSpec or sequence of ControllerSpec
        A controller name (then ``gains`` is required), one spec, or one spec per episode.
    gains : array_like, shape (B, 14) or (14,), optional
        Packed gains in :data:`flexjoint.controllers.GAIN_FIELDS` order (with a name).
    plant : PlantParams, sequence of PlantParams or array (B, 7), optional
        Plant parameters (the paper's by default).
    x0 : array_like, shape (4,) or (B, 4), optional
        Initial states; zero by default.
    seeds : int or array_like of int, shape (B,)
        Disturbance seeds in [0, 2**63 - 1] (episode ``b`` draws from
        ``numpy.random.default_rng(seeds[b])``).
    reference, disturbance : str or object
        Reference and disturbance models.
    config : SimConfig, optional
        Time grid and integrator.
    record : bool
        Keep full trajectories (memory ``B × (n_steps + 1) × 4`` floats and more).
    parallel : bool
        Spread episodes over Numba's threads (``numba.set_num_threads``).

    Returns
    -------
    BatchResult
        ``B`` is the broadcast length of the per-episode inputs.
    """
    cfg = config or SimConfig()
    ref = Reference.from_name(reference)
    dist = Disturbance.from_name(disturbance)
    if isinstance(controller, ControllerSpec):
        names: list[str] = [controller.name]
        g = controller.to_array()[None, :]
        if gains is not None:
            raise ConfigError("give either a ControllerSpec or a controller name with gains, not both")
    elif isinstance(controller, str):
        controller_mode(controller)
        if gains is None:
            raise ConfigError(f"controller {controller!r} given by name needs a gains array")
        g = np.atleast_2d(_as_float_array("gains", gains))
        names = [controller]
    else:
        specs = list(controller)
        if not specs or not all(isinstance(s, ControllerSpec) for s in specs):
            raise ConfigError("controller must be a name, a ControllerSpec or a sequence of them")
        names = [s.name for s in specs]
        g = np.stack([s.to_array() for s in specs])
    if g.ndim != 2 or g.shape[1] != N_GAINS:
        raise ParameterError(f"gains must have shape (B, {N_GAINS}), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    plants = _plants_array(plant)
    x0a = np.zeros((1, 4)) if x0 is None else np.atleast_2d(_as_float_array("x0", x0))
    if x0a.ndim != 2 or x0a.shape[1] != 4:
        raise ParameterError(f"x0 must have shape (4,) or (B, 4), got {x0a.shape}")
    if not np.all(np.isfinite(x0a)):
        raise ParameterError("x0 must be finite")
    seed_arr = np.atleast_1d(_check_seeds(seeds))
    if seed_arr.ndim != 1:
        raise ParameterError("seeds must be an integer or a 1-D array of integers")
    lengths = {len(names), g.shape[0], plants.shape[0], x0a.shape[0], seed_arr.shape[0]}
    lengths.discard(1)
    if len(lengths) > 1:
        raise ParameterError(f"per-episode inputs have incompatible batch sizes {sorted(lengths)}")
    B = lengths.pop() if lengths else 1
    modes = np.array([CONTROLLERS.index(n) for n in names], dtype=np.int64)
    # Fresh, writable, C-contiguous copies: one compiled kernel signature for every call.
    modes = np.array(np.broadcast_to(modes, (B,)), dtype=np.int64, order="C")
    g = np.array(np.broadcast_to(g, (B, N_GAINS)), dtype=np.float64, order="C")
    plants = np.array(np.broadcast_to(plants, (B, len(PLANT_FIELDS))), dtype=np.float64, order="C")
    x0a = np.array(np.broadcast_to(x0a, (B, 4)), dtype=np.float64, order="C")
    seed_arr = np.array(np.broadcast_to(seed_arr, (B,)), dtype=np.int64, order="C")
    names_b = tuple(names) if len(names) == B else tuple(names * B)

    n_control, spc, n_steps = cfg.n_control, cfg.steps_per_control, cfg.n_steps
    rb = B if record else 1
    rec_x = np.zeros((rb, n_steps + 1 if record else 1, 4))
    rec_c = np.zeros((rb, n_control if record else 1, N_CONTROL_SIGNALS))
    rec_d = np.zeros((rb, n_steps if record else 1, 2))
    cost = np.empty(B)
    diverged = np.zeros(B, dtype=np.bool_)
    n_done = np.zeros(B, dtype=np.int64)
    n_states = np.zeros(B, dtype=np.int64)
    final = np.empty((B, 4))
    kernel = run_batch if parallel else run_batch_serial
    kernel(
        modes, g, plants, fuzzy_domain_array(cfg.e_domain, cfg.de_domain), x0a,
        seed_arr.astype(np.uint64), ref.to_array(), dist.to_array(), cfg.dt, spc, n_control,
        INTEGRATORS.index(cfg.integrator), cfg.divergence_limit, record,
        rec_x, rec_c, rec_d, cost, diverged, n_done, n_states, final,
    )
    return BatchResult(
        cost=cost, diverged=diverged, n_control_done=n_done, n_states=n_states, final_state=final,
        states=rec_x if record else None, signals=rec_c if record else None,
        disturbance_values=rec_d if record else None, controllers=names_b, gains=g,
        plants=plants, x0=x0a, seeds=seed_arr, reference=ref, disturbance=dist, config=cfg,
    )


def simulate(
    spec: ControllerSpec,
    *,
    reference: str | Reference = "step",
    disturbance: str | Disturbance = "none",
    seed: int = 0,
    plant: PlantParams | None = None,
    x0: ArrayLike | None = None,
    config: SimConfig | None = None,
) -> Trajectory:
    """Simulate one episode and return its :class:`Trajectory`.

    Parameters
    ----------
    spec : ControllerSpec
        Controller and gains.
    reference : str or Reference
        ``"step"`` (default), ``"sine"``, ``"square"`` or a :class:`Reference`.
    disturbance : str or Disturbance
        ``"none"`` (default), ``"uniform"`` (±10 rad/s² every Euler step), … .
    seed : int
        Disturbance seed.
    plant : PlantParams, optional
        Plant parameters (the paper's by default).
    x0 : array_like, shape (4,), optional
        Initial state; zero by default.
    config : SimConfig, optional
        Time grid and integrator.
    """
    if not isinstance(spec, ControllerSpec):
        raise ConfigError(f"simulate needs a ControllerSpec, got {type(spec).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed must be an integer, got {seed!r}")
    res = simulate_batch(
        spec, plant=plant, x0=x0, seeds=seed, reference=reference, disturbance=disturbance,
        config=config, record=True, parallel=False,
    )
    return res.trajectory(0)
