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

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, positive
from .controllers import CASCADE, GAIN_FIELDS, ControllerSpec, fuzzy_domain_array
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .families import ControllerFamily, controller_family
from .fuzzy import DE_DOMAIN, E_DOMAIN
from .integrators import INTEGRATORS
from .kernel import SINGLE_LINK, BatchSettings, EpisodeInputs, EpisodeOutputs, compiled_kernel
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


def _unpack(family: ControllerFamily, name: str, row: NDArray[np.float64]) -> Any:
    """The controller object of one packed parameter row."""
    if family is CASCADE:
        flat = dict(zip(GAIN_FIELDS, row.tolist(), strict=True))
        need = ControllerSpec.flat_fields(name)
        return ControllerSpec.from_flat(name, {k: flat[k] for k in need})
    unpack = getattr(family, "unpack", None)
    if unpack is None:
        raise ConfigError(f"controller family {family.name!r} cannot rebuild its controller objects")
    return unpack(name, row)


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
        cols = ["t", "x1", "x2", "x3", "x4", *self.signals]
        data = np.column_stack([self.t_control, self.states[idx]] + list(self.signals.values()))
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
        (B, n_control, n_signals) (columns :data:`CONTROL_SIGNALS` for the paper's
        controllers) and (B, n_steps, 2).
    peak_torque, effort, energy : ndarray, shape (B,)
        Applied torque: ``max |u|`` (N·m), ``∫ u² dt`` (N²·m²·s) and the motor's absolute
        mechanical work ``∫ |u x4| dt`` (J), over the part of the episode that ran.
    model_plants : ndarray, shape (B, 7)
        The controller's own plant model of each episode (``plants`` is the simulated one).
    scenario : Scenario
        The real-machine scenario the batch ran.
    family : str
        The controller family.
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
    peak_torque: NDArray[np.float64] | None = None
    effort: NDArray[np.float64] | None = None
    energy: NDArray[np.float64] | None = None
    model_plants: NDArray[np.float64] | None = None
    scenario: Any = None
    family: str = "cascade"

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
        family = controller_family(name)
        spec = _unpack(family, name, self.gains[b])
        columns = PLANT_SIGNALS + family.signal_names
        sig = {c: self.signals[b, :nc, i].copy() for i, c in enumerate(columns)}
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



#: Per-control-step columns recorded for a one-joint plant, before the law's own signals:
#: reference, its rate, link error, applied torque, commanded torque.
PLANT_SIGNALS: tuple[str, ...] = ("x1d", "x1d_dot", "e1", "u", "u_cmd")
#: Every per-control-step signal of the single link under the paper's controllers.
CONTROL_SIGNALS: tuple[str, ...] = PLANT_SIGNALS + CASCADE.signal_names
#: Below this many episodes a batch runs on the calling thread only.
MIN_THREADED_BATCH = 16


def _specs_to_family(
    controller: str | ControllerSpec | Sequence[ControllerSpec], gains: ArrayLike | None,
) -> tuple[ControllerFamily, list[str], NDArray[np.float64]]:
    """Resolve the controller argument of :func:`simulate_batch` to one family, names and packed rows."""
    if isinstance(controller, str):
        family = controller_family(controller)
        if gains is None:
            raise ConfigError(f"controller {controller!r} given by name needs a gains array")
        g = np.atleast_2d(_as_float_array("gains", gains))
        names = [controller]
    else:
        if gains is not None:
            raise ConfigError("give either a ControllerSpec or a controller name with gains, not both")
        specs: list[Any] = [controller] if not isinstance(controller, Sequence) else list(controller)
        if not specs or any(isinstance(sp, str) or not hasattr(sp, "name") for sp in specs):
            raise ConfigError("controller must be a name, a ControllerSpec or a sequence of them")
        families = {controller_family(sp.name).name for sp in specs}
        if len(families) > 1:
            raise ConfigError(
                f"one batch runs one controller family; got {', '.join(sorted(families))} "
                "(call simulate_batch once per family)"
            )
        family = controller_family(specs[0].name)
        if family.pack is None:
            raise ConfigError(f"controller family {family.name!r} cannot pack a spec")
        names = [sp.name for sp in specs]
        g = np.stack([np.asarray(family.pack(sp), dtype=np.float64) for sp in specs])
    n_params = len(family.param_names)
    if g.ndim != 2 or g.shape[1] != n_params:
        raise ParameterError(f"gains must have shape (B, {n_params}), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return family, names, g


def _rows(arr: NDArray[Any], B: int, dtype: Any) -> NDArray[Any]:
    """A fresh C-contiguous copy with leading axis ``B`` (or 1 when shared by every episode)."""
    n = B if arr.shape[0] == B else 1
    out: NDArray[Any] = np.array(np.broadcast_to(arr[:n] if n == 1 else arr, (n,) + arr.shape[1:]),
                                 dtype=dtype, order="C")
    return out


def _run_threaded(run: Any, inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs, threads: int) -> None:
    """Run a batch in ``threads`` threads, each on contiguous chunks of episodes (the kernel releases the GIL)."""
    B = out.cost.shape[0]
    if threads <= 1 or B < MIN_THREADED_BATCH:
        run(inp, cfg, out)
        return
    from concurrent.futures import ThreadPoolExecutor

    n_chunks = min(B, 4 * threads)
    bounds = np.linspace(0, B, n_chunks + 1).astype(np.int64)

    def part(k: int) -> None:
        a, b = int(bounds[k]), int(bounds[k + 1])
        sl = slice(a, b)
        run(
            EpisodeInputs._make(f[sl] if f.shape[0] == B and B > 1 else f for f in inp),
            cfg,
            EpisodeOutputs._make(f[sl] if f.shape[0] == B else f for f in out),
        )

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for fut in [pool.submit(part, k) for k in range(n_chunks)]:
            fut.result()


def simulate_batch(
    controller: str | ControllerSpec | Sequence[ControllerSpec],
    gains: ArrayLike | None = None,
    *,
    plant: PlantParams | Sequence[PlantParams] | ArrayLike | None = None,
    x0: ArrayLike | None = None,
    seeds: ArrayLike = 0,
    reference: str | Reference = "step",
    disturbance: str | Disturbance | None = None,
    config: SimConfig | None = None,
    record: bool = False,
    parallel: bool = True,
    scenario: Any = None,
) -> BatchResult:
    """Run a batch of episodes in the compiled kernel.

    Parameters
    ----------
    controller : str, ControllerSpec or sequence of ControllerSpec
        A controller name (then ``gains`` is required), one spec, or one spec per episode
        (all of one controller family).
    gains : array_like, shape (B, P) or (P,), optional
        Packed parameters in the family's ``param_names`` order (with a name; for the
        paper's controllers :data:`flexjoint.controllers.GAIN_FIELDS`).
    plant : PlantParams, sequence of PlantParams or array (B, 7), optional
        Parameters of the simulated plant (the paper's by default).
    x0 : array_like, shape (4,) or (B, 4), optional
        Initial states; zero by default.
    seeds : int or array_like of int, shape (B,)
        Episode seeds in [0, 2**63 - 1] (episode ``b`` draws its disturbance from
        ``numpy.random.default_rng(seeds[b])``; its sensor noise and plant randomization
        from streams spawned from the same seed).
    reference : str or Reference
        Reference model.
    disturbance : str, Disturbance or None
        Disturbance model; ``None`` takes the scenario's (a tier brings the paper's uniform
        disturbance), else ``"none"``.
    config : SimConfig, optional
        Time grid and integrator.
    record : bool
        Keep full trajectories (memory ``B × (n_steps + 1) × 4`` floats and more).
    parallel : bool
        Spread episodes over ``numba.get_num_threads()`` threads.
    scenario : Scenario, str or None
        Real-machine effects (torque and slew-rate limits, sensor noise, quantization,
        input delay), the controller's own plant model and plant randomization
        (:mod:`flexjoint.scenarios`); ``None`` for the ideal machine.

    Returns
    -------
    BatchResult
        ``B`` is the broadcast length of the per-episode inputs.
    """
    from .scenarios import Scenario

    cfg = config or SimConfig()
    ref = Reference.from_name(reference)
    scen = Scenario.from_name(scenario)
    if disturbance is None:
        disturbance = scen.disturbance if scen.disturbance is not None else "none"
    dist = Disturbance.from_name(disturbance)
    family, names, g = _specs_to_family(controller, gains)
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
    seed_b = np.array(np.broadcast_to(seed_arr, (B,)), dtype=np.int64, order="C")
    true_plants, model_plants, effects = scen.pack(plants, seed_b, cfg)
    variants = np.array([family.variant(n) for n in names], dtype=np.int64)
    names_b = tuple(names) if len(names) == B else tuple(names * B)

    inp = EpisodeInputs(
        variant=_rows(variants, B, np.int64),
        params=_rows(g, B, np.float64),
        plant=_rows(true_plants, B, np.float64),
        model=_rows(model_plants, B, np.float64),
        x0=_rows(x0a, B, np.float64),
        seed=_rows(seed_b, B, np.uint64),
        ref=np.ascontiguousarray(ref.to_array()[None, None, :]),
        effects=_rows(effects, B, np.float64),
    )
    n_control, spc, n_steps = cfg.n_control, cfg.steps_per_control, cfg.n_steps
    n_cols = len(PLANT_SIGNALS) + len(family.signal_names)
    rb = B if record else 1
    out = EpisodeOutputs(
        cost=np.empty(B), diverged=np.zeros(B, dtype=np.bool_), n_control_done=np.zeros(B, dtype=np.int64),
        n_states=np.zeros(B, dtype=np.int64), final_state=np.empty((B, 4)), peak_torque=np.zeros(B),
        effort=np.zeros(B), energy=np.zeros(B),
        rec_x=np.zeros((rb, n_steps + 1 if record else 1, 4)),
        rec_c=np.zeros((rb, n_control if record else 1, n_cols)),
        rec_d=np.zeros((rb, n_steps if record else 1, 2)),
    )
    settings = BatchSettings(
        dist=dist.to_array(), aux=fuzzy_domain_array(cfg.e_domain, cfg.de_domain), dt=float(cfg.dt),
        spc=int(spc), n_control=int(n_control), integrator=int(INTEGRATORS.index(cfg.integrator)),
        limit=float(cfg.divergence_limit), record=bool(record),
    )
    run = compiled_kernel(SINGLE_LINK, family, cfg.integrator)
    _run_threaded(run, inp, settings, out, numba.get_num_threads() if parallel else 1)
    return BatchResult(
        cost=out.cost, diverged=out.diverged, n_control_done=out.n_control_done, n_states=out.n_states,
        final_state=out.final_state, states=out.rec_x if record else None,
        signals=out.rec_c if record else None, disturbance_values=out.rec_d if record else None,
        controllers=names_b, gains=np.array(np.broadcast_to(g, (B, g.shape[1])), order="C"),
        plants=np.array(np.broadcast_to(true_plants, (B, true_plants.shape[1])), order="C"),
        x0=np.array(np.broadcast_to(x0a, (B, 4)), order="C"), seeds=seed_b,
        reference=ref, disturbance=dist, config=cfg,
        peak_torque=out.peak_torque, effort=out.effort, energy=out.energy,
        model_plants=np.array(np.broadcast_to(model_plants, (B, model_plants.shape[1])), order="C"),
        scenario=scen, family=family.name,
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
