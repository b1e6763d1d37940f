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
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numba.core.errors import NumbaWarning
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, positive
from .controllers import CASCADE, CASCADE_PARAMS, GAIN_FIELDS, ControllerSpec, fuzzy_domain_array
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .families import ControllerFamily, ControllerObject, controller_family, pack_rows
from .fuzzy import DE_DOMAIN, E_DOMAIN
from .integrators import INTEGRATORS
from .kernel import SINGLE_LINK, BatchSettings, EpisodeInputs, EpisodeOutputs, compiled_kernel
from .metrics import Metrics, compute_metrics
from .plant import PLANT_FIELDS, PlantParams
from .references import Reference

if TYPE_CHECKING:  # pragma: no cover
    from .arm import ArmGains, ArmParams

__all__ = [
    "MAX_SEED",
    "SIGNAL_UNITS",
    "STATE_NAMES",
    "TIME_BASES",
    "BatchResult",
    "EpisodeRecord",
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
    """Time grid and integrator (docs/method.md §2).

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


def _seed_error_range(value: object) -> ParameterError:
    return ParameterError(f"seeds must lie in [0, 2**63 - 1], got {value}")


def _check_seed(value: Any) -> int:
    """One seed as a Python int, checked exactly (no float rounding, no wrap-around)."""
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"seeds must be integers, got the boolean {value!r}")
    if isinstance(value, (int, np.integer)):
        out = int(value)
    elif isinstance(value, (float, np.floating)):
        f = float(value)
        if not math.isfinite(f) or f != math.floor(f):
            raise ParameterError(f"seeds must be integers, got {value!r}")
        out = int(f)  # exact: an integral float converts without rounding
    else:
        raise ParameterError(f"seeds must be integers, got {type(value).__name__} {value!r}")
    if not 0 <= out <= MAX_SEED:
        raise _seed_error_range(out)
    return out


def _initial_states(x0: ArrayLike | None, nx: int, what: str) -> NDArray[np.float64]:
    """Initial states as rows of ``nx`` finite floats (zeros when ``None``); ``what`` names the input."""
    x0a = np.zeros((1, nx)) if x0 is None else np.atleast_2d(_as_float_array("x0", x0))
    if x0a.ndim != 2 or x0a.shape[1] != nx:
        raise ParameterError(f"{what} must have shape ({nx},) or (B, {nx}), got {x0a.shape}")
    if not np.all(np.isfinite(x0a)):
        raise ParameterError("x0 must be finite")
    return x0a


def _seed_rows(seeds: ArrayLike) -> NDArray[np.int64]:
    """Episode seeds as a 1-D array (one seed, or one per episode), validated."""
    seed_arr = np.atleast_1d(_check_seeds(seeds))
    if seed_arr.ndim != 1:
        raise ParameterError("seeds must be an integer or a 1-D array of integers")
    return seed_arr


def _batch_size(*lengths: int) -> int:
    """The batch size per-episode inputs of these lengths broadcast to (1 broadcasts)."""
    sizes = set(lengths) - {1}
    if len(sizes) > 1:
        raise ParameterError(f"per-episode inputs have incompatible batch sizes {sorted(sizes)}")
    return sizes.pop() if sizes else 1


def _check_seeds(seeds: ArrayLike) -> NDArray[np.int64]:
    """Disturbance seeds as ``int64``, every value checked before any conversion.

    Integers and integral floats in ``[0, 2**63 - 1]`` are accepted; anything else
    (booleans, fractions, NaN, ±inf, out-of-range values such as ``2.0**63``, text) is a
    :class:`~flexjoint.errors.ParameterError`. Values are compared exactly (as Python
    integers), so nothing is rounded, wrapped or cast with a warning.
    """
    if isinstance(seeds, (list, tuple)) and not any(isinstance(v, (list, tuple, np.ndarray)) for v in seeds):
        return np.array([_check_seed(v) for v in seeds], dtype=np.int64)
    if not isinstance(seeds, np.ndarray) and np.ndim(seeds) == 0 and not isinstance(seeds, (str, bytes)):
        return np.array(_check_seed(seeds), dtype=np.int64)
    try:
        arr = np.asarray(seeds)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"seeds must be an integer or a 1-D array of integers, got {seeds!r}") from None
    kind = arr.dtype.kind
    if kind == "O":
        flat = [_check_seed(v) for v in arr.ravel().tolist()]
        return np.array(flat, dtype=np.int64).reshape(arr.shape)
    if kind in "iu":
        if arr.size and (arr.min() < 0 or arr.max() > MAX_SEED):
            bad = arr[(arr < 0) | (arr > MAX_SEED)].ravel()[0]
            raise _seed_error_range(int(bad))
        return arr.astype(np.int64)
    if kind == "f":
        if arr.size and not (np.all(np.isfinite(arr)) and np.all(arr == np.floor(arr))):
            raise ParameterError("seeds must be integers, got non-integral or non-finite floats")
        # 2.0**63 is the smallest float above MAX_SEED (the float below it is 2**63 - 1024).
        out_of_range = (arr < 0) | (arr >= 2.0**63)
        if np.any(out_of_range):
            raise _seed_error_range(int(arr[out_of_range].ravel()[0]))
        return arr.astype(np.int64)
    raise ParameterError(f"seeds must be integers, got {arr.dtype}")


def _unpack(family: ControllerFamily, name: str, row: NDArray[np.float64]) -> Any:
    """The controller object of one packed parameter row."""
    if family is CASCADE:
        names = GAIN_FIELDS if row.shape[0] == len(GAIN_FIELDS) else CASCADE_PARAMS
        flat = dict(zip(names, row.tolist(), strict=True))
        need = list(ControllerSpec.flat_fields(name))
        for f in ("flr1", "flr2"):  # the footprints of interval type-2 regulators the controller uses
            if f"{f}_kp_l" in need and flat.get(f"{f}_it2", 0.0) != 0.0:
                need += [n for n in CASCADE_PARAMS[len(GAIN_FIELDS):] if n.startswith(f"{f}_")]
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


#: Per-control-step columns recorded for a one-joint plant, before the law's own signals:
#: reference, its rate, link error, applied torque, commanded torque.
PLANT_SIGNALS: tuple[str, ...] = ("x1d", "x1d_dot", "e1", "u", "u_cmd")
#: Every per-control-step signal of the single link under the paper's controllers.
CONTROL_SIGNALS: tuple[str, ...] = PLANT_SIGNALS + CASCADE.signal_names
#: Names of the four states, in ``states`` column order (rad, rad/s, rad, rad/s).
STATE_NAMES: tuple[str, str, str, str] = ("x1", "x2", "x3", "x4")
#: Disturbance columns of ``disturbance_values`` (rad/s²).
DISTURBANCE_NAMES: tuple[str, str] = ("d1", "d2")
#: Unit of every named signal of a :class:`Trajectory`.
SIGNAL_UNITS: dict[str, str] = {
    "x1": "rad", "x2": "rad/s", "x3": "rad", "x4": "rad/s", "d1": "rad/s²", "d2": "rad/s²",
    "x1d": "rad", "x1d_dot": "rad/s", "e1": "rad", "x3d": "rad", "u": "N·m", "u_cmd": "N·m",
    "dkp1": "1", "dkd1": "1", "dkp2": "1", "dkd2": "1",
}
#: Time base of every named signal: ``"t"`` (the integration grid, ``t_j = j dt``) or
#: ``"t_control"`` (the control instants ``t_n = n Tc``; the value is held until ``t_{n+1}``).
#: ``d1, d2`` apply over each integration step, so they live on ``t[:-1]``.
TIME_BASES: dict[str, str] = {
    **dict.fromkeys(STATE_NAMES, "t"), **dict.fromkeys(DISTURBANCE_NAMES, "t"),
    **dict.fromkeys(CONTROL_SIGNALS, "t_control"),
}


def _equal(a: Any, b: Any) -> bool:
    """Value equality that never raises: arrays elementwise (NaN equals NaN), recursively."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or a.shape != b.shape:
            return False
        nan_ok = a.dtype.kind in "fc" and b.dtype.kind in "fc"
        try:
            return bool(np.array_equal(a, b, equal_nan=nan_ok))
        except (TypeError, ValueError):
            return False
    if type(a) is not type(b) and not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return False
    if isinstance(a, float) or isinstance(b, float):
        return bool(a == b or (math.isnan(a) and math.isnan(b)))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if is_dataclass(a) and not isinstance(a, type):
        return all(_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # pragma: no cover - defensive
        return False


def _dataclass_eq(self: Any, other: Any) -> Any:
    """``__eq__`` of the result dataclasses: every field by :func:`_equal`."""
    if type(other) is not type(self):
        return NotImplemented
    return all(_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))


def _install_extra(what: str, extra: str, package: str) -> ConfigError:
    return ConfigError(f"{what} needs {package}: pip install 'flexjoint[{extra}]'")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One simulated episode.

    Every named signal is an attribute (``traj.x1``, ``traj.u``, ``traj.d1``) on one
    documented time base (:data:`TIME_BASES`, :meth:`time_of`):

    ==========================================  ===============  ====================================
    signals                                     time base        values
    ==========================================  ===============  ====================================
    ``x1, x2, x3, x4`` (``states``)             ``t``            at the integration-grid points
    ``d1, d2`` (``disturbance_values``)         ``t[:-1]``       applied over ``[t_j, t_{j+1})``
    ``x1d, x1d_dot, e1, x3d, u, dk…`` (signals) ``t_control``    at ``t_n``, held until ``t_{n+1}``
    ==========================================  ===============  ====================================

    Attributes
    ----------
    controller : ControllerSpec or a baseline spec
        Controller and gains used (the family's own controller object for the classical
        baselines, e.g. :class:`flexjoint.baselines.LQRSpec`).
    reference, disturbance : Reference, Disturbance
        Models used.
    seed : int
        Disturbance seed.
    plant : PlantParams
    config : SimConfig
    x0 : tuple of 4 float
        Initial state (rad, rad/s, rad, rad/s).
    t : ndarray, shape (S,)
        Integration-grid times ``t_j = j dt``, s (``S = n_steps + 1`` unless the episode
        diverged).
    states : ndarray, shape (S, 4)
        ``x1 … x4`` on that grid (rad, rad/s, rad, rad/s).
    t_control : ndarray, shape (N,)
        Control instants ``t_n = n Tc``, s.
    signals : dict of ndarray, each shape (N,)
        Per control step: ``x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2``
        (``x3d`` is NaN for single-pd).
    disturbance_values : ndarray, shape (S - 1, 2)
        ``(d1, d2)`` applied over each integration step, rad/s².
    metrics : Metrics
        Cost and derived metrics.

    Notes
    -----
    Two trajectories are equal (``==``) when every field is: arrays elementwise with NaN
    equal to NaN (``x3d`` of single-pd), so two runs of the same episode compare equal.
    Comparing never raises; trajectories are not hashable.
    """

    controller: Any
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

    __eq__ = _dataclass_eq
    __hash__ = None  # type: ignore[assignment]  # holds arrays: compared by value, not hashable

    @property
    def cost(self) -> float:
        """The paper's cost ``J`` (rad), ``+inf`` if diverged."""
        return self.metrics.cost

    @property
    def diverged(self) -> bool:
        """Whether the episode diverged."""
        return self.metrics.diverged

    def __getattr__(self, name: str) -> NDArray[np.float64]:
        d = self.__dict__
        if name.startswith("_") or "states" not in d or "plant" not in d:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        states, dists = self.state_names, self.disturbance_names
        if name in states:
            return d["states"][:, states.index(name)]
        if name in dists and "disturbance_values" in d:
            return d["disturbance_values"][:, dists.index(name)]
        signals = d.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(
            f"{type(self).__name__!r} object has no attribute {name!r}; signals are {', '.join(self.time_bases)}"
        )

    def __dir__(self) -> list[str]:
        return sorted({*super().__dir__(), *self.time_bases})

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the columns of :attr:`states` (``x1 … x4``; per joint for an arm)."""
        return STATE_NAMES

    @property
    def disturbance_names(self) -> tuple[str, ...]:
        """Names of the columns of :attr:`disturbance_values` (``d1, d2``; per joint for an arm)."""
        return DISTURBANCE_NAMES

    @property
    def time_bases(self) -> dict[str, str]:
        """Time base of every named signal (:data:`TIME_BASES`; per joint for an arm)."""
        return TIME_BASES

    @property
    def signal_units(self) -> dict[str, str]:
        """Unit of every named signal (:data:`SIGNAL_UNITS` and the family's own; per joint for an arm)."""
        units = dict(SIGNAL_UNITS)
        for name in self.signals:
            units.setdefault(name, _signal_unit(name))
        return units

    def time_of(self, name: str) -> NDArray[np.float64]:
        """The times (s) at which signal ``name`` is given (its :data:`TIME_BASES` entry).

        ``x1 … x4``: ``t``; ``d1, d2``: ``t[:-1]`` (each value holds over one integration
        step); ``x1d, x1d_dot, e1, x3d, u, dk…``: ``t_control`` (each holds over one
        control period).
        """
        if name in self.signals:
            return self.t_control
        if name not in self.time_bases:
            known = [*self.state_names, *self.disturbance_names, *self.signals]
            raise ConfigError(f"unknown signal {name!r}; choose one of {', '.join(known)}")
        if self.time_bases[name] == "t_control":
            return self.t_control
        return self.t[:-1] if name in self.disturbance_names else self.t

    def _held_control(self) -> NDArray[np.int64]:
        """Index of the control step in force at each integration-grid point (zero-order hold)."""
        spc = self.config.steps_per_control
        return np.minimum(np.arange(self.t.size) // spc, max(self.t_control.size - 1, 0))

    def control_rate_table(self) -> tuple[list[str], NDArray[np.float64]]:
        """Columns and rows sampled at the control instants (states at ``t_n``)."""
        spc = self.config.steps_per_control
        n = self.t_control.size
        idx = np.minimum(np.arange(n) * spc, self.states.shape[0] - 1)
        cols = ["t", *self.state_names, *self.signals]
        data = np.column_stack([self.t_control, self.states[idx]] + list(self.signals.values()))
        return cols, data

    def to_pandas(self, grid: str = "control") -> Any:
        """The trajectory as a :class:`pandas.DataFrame` indexed by time ``t`` (s).

        Parameters
        ----------
        grid : {"control", "integration"}
            ``"control"`` (default): one row per control instant ``t_n``, the columns of
            :meth:`to_csv` (states sampled at ``t_n``). ``"integration"``: one row per
            integration-grid point ``t_j``: ``x1 … x4``, ``d1, d2`` (NaN in the last row,
            where no step follows) and every control signal held from its ``t_n``.

        Returns
        -------
        pandas.DataFrame
            ``df.attrs["units"]`` maps each column to its unit.

        Raises
        ------
        ConfigError
            If pandas is not installed (``pip install 'flexjoint[pandas]'``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise _install_extra("Trajectory.to_pandas", "pandas", "pandas") from None
        if grid == "control":
            cols, data = self.control_rate_table()
            df = pd.DataFrame(data[:, 1:], columns=cols[1:], index=pd.Index(data[:, 0], name="t"))
        elif grid == "integration":
            nd = len(self.disturbance_names)
            d = np.vstack([self.disturbance_values, np.full((1, nd), np.nan)])[: self.t.size]
            held = self._held_control()
            columns: dict[str, NDArray[np.float64]] = {n: self.states[:, i] for i, n in enumerate(self.state_names)}
            columns.update({n: d[:, i] for i, n in enumerate(self.disturbance_names)})
            if self.t_control.size:
                columns.update({c: v[held] for c, v in self.signals.items()})
            df = pd.DataFrame(columns, index=pd.Index(self.t, name="t"))
        else:
            raise ConfigError(f"unknown grid {grid!r}; choose 'control' or 'integration'")
        df.attrs["units"] = {c: self.signal_units[c] for c in df.columns}
        return df

    def to_response(self) -> Any:
        """The episode as python-control's :class:`control.TimeResponseData`.

        The closed loop seen as a system with inputs ``x1d`` (the reference as the
        controller sampled it, held over each control period), ``d1, d2`` (as applied
        over each integration step); states ``x1 … x4``; outputs ``x1 … x4`` and the
        torque ``u`` (held). Everything is on the integration grid :attr:`t`; the last
        point repeats the previous input values. The labels are the flexjoint names,
        the same as those of :meth:`flexjoint.analysis.Linearization.to_ss`, so
        ``resp.outputs`` can be compared with a linear model's response row by row.

        Returns
        -------
        control.TimeResponseData
            ``time`` (S,), ``states`` (4, S), ``inputs`` (3, S), ``outputs`` (5, S).
        """
        import control

        held = self._held_control()
        n = self.t.size
        if self.t_control.size:
            x1d = self.signals["x1d"][held]
            u = self.signals["u"][held]
        else:  # pragma: no cover - an episode always has its first control step
            x1d = u = np.full(n, np.nan)
        d = self.disturbance_values
        d_full = np.vstack([d, d[-1:]]) if d.shape[0] else np.zeros((n, 2))
        d_full = d_full[:n]
        return control.TimeResponseData(
            self.t, np.vstack([self.states.T, u]), states=self.states.T,
            inputs=np.vstack([x1d, d_full.T]),
            output_labels=[*STATE_NAMES, "u"], state_labels=list(STATE_NAMES),
            input_labels=["x1d", *DISTURBANCE_NAMES], issiso=False,
            title=f"flexjoint {self.controller.name}: {self.reference.kind} reference, "
                  f"{self.disturbance.kind} disturbance (seed {self.seed})",
            sysname=f"flexjoint {self.controller.name}",
            success=not self.diverged, message="diverged" if self.diverged else None,
        )

    def plot(self, axes: Sequence[Any] | None = None) -> Any:
        """Draw the trajectory and return the Matplotlib figure (nothing is written).

        Four panels (``x1`` and ``x1d``; ``x3`` and ``x3d``; ``u``; the FLR outputs) on a
        stand-alone figure, or into four given ``axes``; the Matplotlib backend is never
        changed. Save it with ``fig.savefig("run.png")``.

        Returns
        -------
        matplotlib.figure.Figure
            ``fig.axes`` are the four panels.
        """
        from .plots import trajectory_figure

        return trajectory_figure(self, axes)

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
        nd = len(self.disturbance_names)
        d = np.vstack([self.disturbance_values, np.full((1, nd), np.nan)])[: self.t.size]
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["t", *self.state_names, *self.disturbance_names])
            for row in np.column_stack([self.t, self.states, d]):
                writer.writerow([repr(float(v)) for v in row])
        return path

    def to_dict(self) -> dict[str, Any]:
        """Configuration and metrics as a strict-JSON-safe dictionary.

        A step reference that never switches back (``switch_time = inf``) is stored as
        ``null`` (:meth:`Reference.from_mapping` reads it back as ``inf``).
        """
        ref = self.reference.to_dict()
        if not math.isfinite(ref["switch_time"]):
            ref["switch_time"] = None
        return {
            "controller": self.controller.name,
            "gains": self.controller.to_mapping(),
            "reference": ref,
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
            f"controller {getattr(self.controller, 'label', self.controller.name)}, reference {self.reference.kind}, "
            f"disturbance {self.disturbance.kind} (seed {self.seed})",
            f"  cost J = {fmt(m.cost, ' rad')}" + ("  (DIVERGED)" if m.diverged else ""),
            f"  overshoot {fmt(m.overshoot_pct, ' %')}, settling (2 %) {fmt(m.settling_time_s, ' s')}, "
            f"final |e1| {fmt(m.final_error, ' rad')}, peak |u| {fmt(m.peak_torque, ' N·m')}",
        ]
        return "\n".join(lines)


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode of a :class:`BatchResult` run without ``record=True``.

    Attributes
    ----------
    index : int
        Position ``b`` in the batch.
    controller : ControllerSpec or a baseline spec
    plant : PlantParams
    x0 : tuple of 4 float
        Initial state (rad, rad/s, rad, rad/s).
    seed : int
        Disturbance seed.
    cost : float
        Cost ``J`` (rad); ``+inf`` if diverged.
    diverged : bool
    n_control_done : int
        Control steps started before the episode ended.
    n_states : int
        Integration-grid points reached (``n_steps + 1`` if it ran to the end).
    final_state : tuple of 4 float
        Last valid state.
    """

    index: int
    controller: Any
    plant: PlantParams
    x0: tuple[float, float, float, float]
    seed: int
    cost: float
    diverged: bool
    n_control_done: int
    n_states: int
    final_state: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Result of :func:`simulate_batch`.

    A batch is a sequence of its episodes: ``len(res)``, ``res[b]`` (negative indices
    and slices too) and ``for episode in res``. Each item is a :class:`Trajectory` when
    the batch was run with ``record=True``, else an :class:`EpisodeRecord`. Two results
    are equal (``==``) when every field is (arrays elementwise, NaN equal to NaN);
    comparing never raises.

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
    effects : ndarray, shape (B, 8)
        The real-machine settings each episode ran (:func:`flexjoint.kernel.effect_names`):
        the scenario's, or the ``effects`` given.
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
    effects: NDArray[np.float64] | None = None

    __eq__ = _dataclass_eq
    __hash__ = None  # type: ignore[assignment]  # holds arrays: compared by value, not hashable

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    @property
    def recorded(self) -> bool:
        """Whether full trajectories were kept (``record=True``)."""
        return self.states is not None and self.signals is not None and self.disturbance_values is not None

    def _index(self, b: Any) -> int:
        if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)):
            raise TypeError(f"batch indices must be integers or slices, not {type(b).__name__}")
        n = len(self)
        i = int(b)
        if not -n <= i < n:
            raise IndexError(f"episode index {i} out of range for a batch of {n}")
        return i % n

    def __getitem__(self, b: Any) -> Any:
        if isinstance(b, slice):
            return [self[i] for i in range(*b.indices(len(self)))]
        i = self._index(b)
        return self.trajectory(i) if self.recorded else self.episode(i)

    def __iter__(self) -> Iterator[Any]:
        for i in range(len(self)):
            yield self[i]

    def _spec(self, b: int) -> Any:
        """The controller object of episode ``b``."""
        name = self.controllers[b]
        return _unpack(controller_family(name), name, self.gains[b])

    def _plant(self, b: int) -> PlantParams:
        return PlantParams(**dict(zip(PLANT_FIELDS, self.plants[b].tolist(), strict=True)))

    def episode(self, b: int = 0) -> EpisodeRecord:
        """Episode ``b`` as an :class:`EpisodeRecord` (with or without ``record=True``)."""
        i = self._index(b)
        return EpisodeRecord(
            index=i, controller=self._spec(i), plant=self._plant(i),
            x0=tuple(float(v) for v in self.x0[i]),  # type: ignore[arg-type]
            seed=int(self.seeds[i]), cost=float(self.cost[i]), diverged=bool(self.diverged[i]),
            n_control_done=int(self.n_control_done[i]), n_states=int(self.n_states[i]),
            final_state=tuple(float(v) for v in self.final_state[i]),  # type: ignore[arg-type]
        )

    def trajectory(self, b: int = 0) -> Trajectory:
        """Episode ``b`` as a :class:`Trajectory` (requires ``record=True``)."""
        if self.states is None or self.signals is None or self.disturbance_values is None:
            raise ConfigError("trajectories were not recorded; call simulate_batch(..., record=True)")
        b = self._index(b)
        ns = int(self.n_states[b])
        nc = int(self.n_control_done[b])
        cfg = self.config
        name = self.controllers[b]
        spec = self._spec(b)
        columns = PLANT_SIGNALS + controller_family(name).signal_names
        sig = {c: self.signals[b, :nc, i].copy() for i, c in enumerate(columns)}
        t: NDArray[np.float64] = np.arange(ns, dtype=np.float64) * cfg.dt
        t_control: NDArray[np.float64] = np.arange(nc, dtype=np.float64) * cfg.control_period
        plant = self._plant(b)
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



#: Below this many episodes a batch runs on the calling thread only.
MIN_THREADED_BATCH = 16


def _specs_to_family(
    controller: str | ControllerSpec | ControllerObject | Sequence[Any], gains: ArrayLike | None,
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
        names = [sp.name for sp in specs]
        g = pack_rows(family, specs)
    widths = family.row_widths
    if g.ndim != 2 or (widths[0] and g.shape[1] not in widths):  # no names: a variable-length layout
        shown = " or ".join(map(str, widths)) if widths[0] else "P"
        raise ParameterError(f"gains must have shape (B, {shown}), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return family, names, g


def _aux(family: ControllerFamily, cfg: SimConfig) -> NDArray[np.float64]:
    """The family's per-batch constants (by default the FLR input domains)."""
    if family.aux is None:
        return fuzzy_domain_array(cfg.e_domain, cfg.de_domain)
    return np.ascontiguousarray(family.aux(cfg), dtype=np.float64)


def _rows(arr: NDArray[Any], B: int, dtype: Any) -> NDArray[Any]:
    """A fresh C-contiguous copy with leading axis ``B`` (or 1 when shared by every episode)."""
    n = B if arr.shape[0] == B else 1
    out: NDArray[Any] = np.array(np.broadcast_to(arr[:n] if n == 1 else arr, (n,) + arr.shape[1:]),
                                 dtype=dtype, order="C")
    return out


def _run_threaded(run: Any, inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs, threads: int) -> None:
    """Run a batch in ``threads`` threads, each on contiguous chunks of episodes (the kernel releases the GIL)."""
    with warnings.catch_warnings():  # a Python user law compiles an object-mode block: documented, slow
        warnings.filterwarnings("ignore", message=".*Code running in object mode", category=NumbaWarning)
        _run_chunks(run, inp, cfg, out, threads)


def _run_chunks(run: Any, inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs, threads: int) -> None:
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
    controller: str | ControllerSpec | ControllerObject | Sequence[Any] | ArmGains,
    gains: ArrayLike | None = None,
    *,
    plant: PlantParams | Sequence[PlantParams] | ArmParams | Sequence[ArmParams] | ArrayLike | None = None,
    x0: ArrayLike | None = None,
    seeds: ArrayLike = 0,
    reference: str | Reference | Sequence[Any] = "step",
    disturbance: str | Disturbance | None = None,
    config: SimConfig | None = None,
    record: bool = False,
    parallel: bool = True,
    scenario: Any = None,
    effects: ArrayLike | None = None,
) -> BatchResult:
    """Run a batch of episodes in the compiled kernel.

    Parameters
    ----------
    controller : str, spec or sequence of specs
        A controller name (then ``gains`` is required), one spec, or one spec per episode
        (all of one controller family): a :class:`ControllerSpec` or another family's spec
        (:class:`flexjoint.baselines.LQRSpec`, …). For an n-link arm: :class:`~flexjoint.arm.ArmGains`
        (one or one per episode) or a cascade name with gains of shape ``(B, 12 n)``.
    gains : array_like, shape (B, P) or (P,), optional
        Packed parameters in the family's ``param_names`` order (with a name; for the
        paper's controllers :data:`flexjoint.controllers.GAIN_FIELDS`). A family with a
        ``prepare`` hook (``lqr``: the gain designed for each episode's controller model,
        reference and control period) turns them into the rows its law reads; the
        result's ``gains`` keep the parameters given.
    plant : PlantParams, sequence of PlantParams or array (B, 7), optional
        Parameters of the simulated plant (the paper's by default). An
        :class:`~flexjoint.arm.ArmParams` (or one per episode) simulates the n-link arm and
        returns an :class:`~flexjoint.arm.simulate.ArmBatchResult` (per-joint references,
        signals and metrics: :mod:`flexjoint.arm.simulate`, ``docs/arm.md``).
    x0 : array_like, shape (4,) or (B, 4), optional
        Initial states; zero by default (``(4n,)`` or ``(B, 4n)`` for an arm).
    seeds : int or array_like of int, shape (B,)
        Episode seeds in [0, 2**63 - 1] (episode ``b`` draws its disturbance from
        ``numpy.random.default_rng(seeds[b])``; its sensor noise and plant randomization
        from streams spawned from the same seed).
    reference : str or Reference
        Reference model (an arm also takes one per joint).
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
    effects : array_like, shape (8,) or (B, 8), optional
        Per-episode real-machine settings, replacing the scenario's: ``torque_limit``,
        ``slew_limit``, ``quantization``, ``delay`` (whole control periods), then the sensor
        noise standard deviations of ``x1 … x4`` (:func:`flexjoint.kernel.effect_names`;
        validated by :func:`flexjoint.scenarios.check_effects`). The scenario's controller
        model, plant randomization and disturbance still apply. Single link only.

    Returns
    -------
    BatchResult
        ``B`` is the broadcast length of the per-episode inputs.
    """
    from .arm.simulate import is_arm_request, simulate_arm_batch
    from .scenarios import Scenario, check_effects

    if is_arm_request(controller, plant):  # the n-link arm (docs/arm.md): its own families, the same kernel
        if effects is not None:
            raise ConfigError("effects (per-episode real-machine settings) are for the single link; "
                              "give the arm a scenario")
        return simulate_arm_batch(controller, gains, plant=plant, x0=x0, seeds=seeds, reference=reference,
                                  disturbance=disturbance, config=config, record=record, parallel=parallel,
                                  scenario=scenario)
    cfg = config or SimConfig()
    ref = Reference.from_name(reference)  # type: ignore[arg-type]
    scen = Scenario.from_name(scenario)
    if disturbance is None:
        disturbance = scen.disturbance if scen.disturbance is not None else "none"
    dist = Disturbance.from_name(disturbance)
    family, names, g = _specs_to_family(controller, gains)  # type: ignore[arg-type]
    plants = _plants_array(plant)  # type: ignore[arg-type]
    x0a = _initial_states(x0, 4, "x0")
    seed_arr = _seed_rows(seeds)
    eff_in = None if effects is None else check_effects(effects, 4, cfg.n_control)
    B = _batch_size(len(names), g.shape[0], plants.shape[0], x0a.shape[0], seed_arr.shape[0],
                    *(() if eff_in is None else (eff_in.shape[0],)))
    seed_b = np.array(np.broadcast_to(seed_arr, (B,)), dtype=np.int64, order="C")
    true_plants, model_plants, eff = scen.pack(plants, seed_b, cfg)
    if eff_in is not None:
        eff = eff_in
    variants = np.array([family.variant(n) for n in names], dtype=np.int64)
    # Families whose law reads more than its parameters (e.g. the LQR gain designed for the
    # controller's model) compute those rows here, once per distinct parameter set.
    law_rows = g if family.prepare is None else np.asarray(family.prepare(g, model_plants, ref, cfg),
                                                            dtype=np.float64)
    names_b = tuple(names) if len(names) == B else tuple(names * B)

    inp = EpisodeInputs(
        variant=_rows(variants, B, np.int64),
        params=_rows(law_rows, B, np.float64),
        plant=_rows(true_plants, B, np.float64),
        model=_rows(model_plants, B, np.float64),
        x0=_rows(x0a, B, np.float64),
        seed=_rows(seed_b, B, np.uint64),
        ref=np.ascontiguousarray(ref.to_array()[None, None, :]),
        effects=_rows(eff, B, np.float64),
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
        dist=dist.to_array(), aux=_aux(family, cfg), dt=float(cfg.dt),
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
        effects=np.array(np.broadcast_to(eff, (B, eff.shape[1])), order="C"),
    )


def _is_family_spec(spec: Any) -> bool:
    """Whether ``spec`` is a controller object a registered family packs (e.g. ``LQRSpec``)."""
    name = getattr(spec, "name", None)
    if not isinstance(name, str) or isinstance(spec, (str, bytes)):
        return False
    try:
        return controller_family(name).pack is not None
    except ConfigError:
        return False


def _signal_unit(name: str) -> str:
    """Unit of a trajectory signal: :data:`SIGNAL_UNITS`, else the family that records it."""
    if name in SIGNAL_UNITS:
        return SIGNAL_UNITS[name]
    from .families import controller_names

    for c in controller_names():
        units = controller_family(c).signal_units
        if name in units:
            return units[name]
    return ""


def _single_x0(x0: ArrayLike | None) -> NDArray[np.float64] | None:
    """``x0`` of one episode: shape (4,), or a clear error for anything batch-shaped or empty."""
    if x0 is None:
        return None
    arr = _as_float_array("x0", x0)
    if arr.shape == (4,):
        return arr
    if arr.ndim == 2 and arr.shape[1] == 4 and arr.shape[0] == 0:
        raise ParameterError("x0 has shape (0, 4): no initial state; give 4 numbers (x1, x2, x3, x4)")
    if arr.ndim == 2 and arr.shape[1] == 4:
        raise ParameterError(
            f"simulate runs one episode, but x0 has shape {arr.shape} ({arr.shape[0]} initial states); "
            "give one state of shape (4,), or use simulate_batch for several"
        )
    raise ParameterError(f"x0 must have shape (4,): the numbers x1, x2, x3, x4; got shape {arr.shape}")


def _single_plant(plant: Any) -> PlantParams | None:
    """``plant`` of one episode, or a clear error for a list of plants."""
    if plant is None or isinstance(plant, PlantParams):
        return plant
    if isinstance(plant, (Sequence, np.ndarray)) and not isinstance(plant, (str, bytes)):
        n = len(plant)
        if n and all(isinstance(p, PlantParams) for p in plant):
            raise ConfigError(
                f"simulate runs one episode, but plant is a sequence of {n} PlantParams; "
                "give one PlantParams, or use simulate_batch for several"
            )
        arr = _as_float_array("plant", plant)
        if arr.ndim == 2:
            raise ConfigError(
                f"simulate runs one episode, but plant is an array of shape {arr.shape}; "
                "give one PlantParams, or use simulate_batch for several"
            )
        if arr.shape == (len(PLANT_FIELDS),):
            return PlantParams(**dict(zip(PLANT_FIELDS, arr.tolist(), strict=True)))
    raise ConfigError(f"plant must be PlantParams (or None for the paper's), got {type(plant).__name__}")


def simulate(
    spec: ControllerSpec | ControllerObject | ArmGains,
    *,
    reference: str | Reference | Sequence[Any] = "step",
    disturbance: str | Disturbance = "none",
    seed: int = 0,
    plant: PlantParams | ArmParams | None = None,
    x0: ArrayLike | None = None,
    config: SimConfig | None = None,
) -> Trajectory:
    """Simulate one episode and return its :class:`Trajectory`.

    Parameters
    ----------
    spec : ControllerSpec or a baseline spec
        Controller and gains: a :class:`ControllerSpec` or another registered family's
        controller object (:class:`flexjoint.baselines.LQRSpec`, …). For an n-link arm:
        :class:`~flexjoint.arm.ArmGains`.
    reference : str or Reference
        ``"step"`` (default), ``"sine"``, ``"square"`` or a :class:`Reference`. The
        default step returns to 0 at 10 s (the paper's); for a longer episode with a
        constant step give ``Reference("step", switch_time=math.inf)``.
    disturbance : str or Disturbance
        ``"none"`` (default), ``"uniform"`` (±10 rad/s² every Euler step), … .
    seed : int
        Disturbance seed, ``0 … 2**63 - 1``.
    plant : PlantParams, optional
        Plant parameters (the paper's by default). An :class:`~flexjoint.arm.ArmParams`
        simulates the n-link arm and returns an :class:`~flexjoint.arm.simulate.ArmTrajectory`
        (per-joint references and signals; the reference ``"step"`` then steps joint 1 to
        1.0 rad and every further joint to 0.5 rad).
    x0 : array_like, shape (4,), optional
        Initial state; zero by default (``(4n,)`` for an arm).
    config : SimConfig, optional
        Time grid and integrator.

    Raises
    ------
    ConfigError, ParameterError
        For bad input, including batch-shaped input (several initial states or plants),
        which :func:`simulate_batch` takes.
    """
    from .arm.simulate import is_arm_request, simulate_arm

    if is_arm_request(spec, plant):  # the n-link arm (docs/arm.md)
        return simulate_arm(spec, plant=plant, reference=reference, disturbance=disturbance,  # type: ignore[arg-type]
                            seed=seed, x0=x0, config=config)
    if isinstance(spec, Sequence) and not isinstance(spec, str) and spec and all(
            isinstance(s, ControllerSpec) for s in spec):
        raise ConfigError(
            f"simulate runs one episode, but got a sequence of {len(spec)} ControllerSpecs; "
            "use simulate_batch for several"
        )
    if isinstance(spec, str) or not hasattr(spec, "name"):
        raise ConfigError(f"simulate needs a controller object (a ControllerSpec or another family's spec), "
                          f"got {type(spec).__name__}")
    controller_family(spec.name)  # a registered controller
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(
            f"seed must be an integer, got {seed!r}"
            + ("; use simulate_batch for several seeds" if np.ndim(seed) else "")
        )
    res = simulate_batch(
        spec, plant=_single_plant(plant), x0=_single_x0(x0), seeds=seed, reference=reference,
        disturbance=disturbance, config=config, record=True, parallel=False,
    )
    return res.trajectory(0)
