"""Gain, parameter and Monte Carlo sweeps (``flexjoint sweep``) on the execution layer.

A sweep is a set of episodes that differ in a few named parameters — gains, FLR bounds,
plant parameters, real-machine settings — run through :mod:`flexjoint.execution` in this process, on a local
cluster or on a Dask scheduler, with the same numbers whatever runs it.

* **Grid** — ``--grid NAME=START:STOP:COUNT`` (repeatable): ``COUNT`` evenly spaced
  values, both ends included (``numpy.linspace``); ``COUNT = 1`` needs ``START = STOP``.
  The points are the Cartesian product, the last ``--grid`` varying fastest.
* **Random** — ``--random N --bounds NAME=LO:HI`` (repeatable): ``N`` points uniform in the
  box, ``numpy.random.default_rng([seed, 0x73776565]).uniform(LO, HI, size=(N, d))`` with
  the ``d`` bounds in the order given.
* **Samples** — ``--samples N`` runs every point ``N`` times; sample ``j`` of every point
  has disturbance seed ``seed + j`` (common random numbers across points).
* **Parameter randomization** — ``--randomize PCT|FILE.toml``: each episode's plant is drawn
  around its nominal plant, uniform ±PCT % on ``m, l, I_l, I_m, k, mu`` (see
  :func:`randomize_plants`) or from the per-parameter distributions of a randomization file
  (:meth:`flexjoint.scenarios.Randomization.from_toml`), from a stream derived from the
  episode's seed.
* **Fixed** — ``--fixed NAME=VALUE`` sets a parameter for every episode; parameters neither
  swept nor fixed come from ``--gains`` and ``--plant``.

Names (:data:`PARAMETERS`): the flat gain names (``kp1 … kd2``, ``flr1_kp_l … flr2_kd_u``,
``kp``, ``kd``), the plant parameters (``g, m, l, I_l, I_m, k, mu``) and the real-machine
settings ``torque_limit`` (N·m), ``slew_limit`` (N·m/s), ``quantization`` (rad), ``delay``
(whole control periods) and ``sensor_noise_x1 … sensor_noise_x4`` (the standard deviations
of ``--sensor-noise``), which replace the ``--scenario``'s value per episode through the
``effects`` input of :func:`flexjoint.simulate_batch`. The disturbance amplitude is one
setting of the whole batch in the kernel and is refused (:data:`PER_BATCH`).

Output (``--output FILE.parquet`` or ``FILE.csv``): one row per episode — points in order,
each point's samples together — and the columns: every swept parameter, then every fixed
one, under its own name; then ``seed, cost, diverged, peak_torque``. The same columns in
the same order, and the same bytes, whatever runs the sweep. A Parquet file carries the
sweep's definition in its schema metadata (key ``flexjoint.sweep``).

Files: the output is written whole at the end (a temporary file in the same directory,
then renamed). While the sweep runs, finished chunks are kept in ``FILE.journal/`` beside
it; after a kill or Ctrl-C the same command resumes from there (each finished episode kept
exactly once) and the journal is removed when the output is in place. An existing output
is never replaced without ``--overwrite`` (rerunning a finished sweep with the same settings
does nothing).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_real, path_arg
from .controllers import GAIN_FIELDS, ControllerSpec
from .disturbances import Disturbance
from .errors import ConfigError, ExecutionError, ParameterError
from .execution import SCHEDULER_HELP, ChunkSizing, Executor, environment_signature
from .plant import PLANT_FIELDS, PlantParams
from .references import Reference
from .scenarios import Randomization
from .simulate import MAX_SEED, SimConfig

__all__ = [
    "FORMATS",
    "MAX_EPISODES",
    "PARAMETERS",
    "PER_BATCH",
    "RANDOMIZED",
    "RESULT_COLUMNS",
    "Bound",
    "GridAxis",
    "SweepDefinition",
    "SweepParameter",
    "SweepResult",
    "add_sweep_arguments",
    "load_sweep",
    "plot_sweep",
    "randomize_plants",
    "run_sweep",
    "run_sweep_command",
    "stability_grid",
]

#: Outputs of the execution layer (:data:`flexjoint.execution.OUTPUTS`) the sweep stores.
_OUTPUTS: tuple[str, ...] = ("cost", "diverged", "peak_torque")
#: Columns after the parameter columns, in order.
RESULT_COLUMNS: tuple[str, ...] = ("seed", *_OUTPUTS)
#: Output formats.
FORMATS: tuple[str, ...] = ("parquet", "csv")
_SUFFIXES = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}
#: Largest number of episodes of one sweep (the client holds the whole table).
MAX_EPISODES = 10**8
#: Plant parameters :func:`randomize_plants` draws, in draw order (``g`` stays exact).
RANDOMIZED: tuple[str, ...] = ("m", "l", "I_l", "I_m", "k", "mu")
#: ``SeedSequence`` spawn key of the randomization stream of an episode seed.
RANDOMIZE_SPAWN_KEY: tuple[int, ...] = (2,)
#: Second entropy word of the stream that draws ``--random`` points (ASCII "swee").
RANDOM_POINTS_KEY = 0x73776565
#: Schema-metadata key of a Parquet sweep file.
METADATA_KEY = "flexjoint.sweep"
_PARQUET_HINT = "writing Parquet needs pyarrow: pip install 'flexjoint[sweep]' (or give a .csv output)"


# ------------------------------------------------------------------ names
@dataclass(frozen=True)
class SweepParameter:
    """A name a sweep can vary or fix.

    Attributes
    ----------
    name : str
        Column name and option name (``--grid NAME=…``).
    argument : str
        The :func:`flexjoint.simulate_batch` argument it feeds (``gains``, ``plant`` or ``effects``).
    column : int
        Its position in that argument's packed row (``GAIN_FIELDS``, ``PLANT_FIELDS`` or
        :func:`flexjoint.kernel.effect_names` order).
    unit : str
    description : str
    minimum : float or None
        Values must be ``>= minimum`` (``> minimum`` when ``strict``); ``None``: any finite value.
    strict : bool
    integer : bool
        Values must be whole numbers (``delay``, in control periods).
    """

    name: str
    argument: str
    column: int
    unit: str
    description: str
    minimum: float | None = None
    strict: bool = False
    integer: bool = False

    def check(self, value: Any, where: str) -> float:
        """Return ``value`` as a float allowed for this parameter, or raise :class:`ParameterError`."""
        try:
            v = as_real(self.name, value)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None
        if self.minimum is not None and (v < self.minimum or (self.strict and v == self.minimum)):
            need = "positive" if self.strict and self.minimum == 0 else f">= {self.minimum:g}"
            raise ParameterError(f"{where}: {self.name} must be {need}, got {v!r}")
        if self.integer and v != math.floor(v):
            raise ParameterError(f"{where}: {self.name} must be a whole number of {self.unit}, got {v!r}")
        return v


_GAIN_UNITS = {"kp1": "1/s²", "kd1": "1/s", "kp2": "N·m/rad", "kd2": "N·m·s/rad", "kp": "N·m/rad",
               "kd": "N·m·s/rad"}
_PLANT_UNITS = {"g": "m/s²", "m": "kg", "l": "m", "I_l": "kg·m²", "I_m": "kg·m²", "k": "N·m/rad",
                "mu": "N·m·s/rad"}


def _gain_parameter(i: int, name: str) -> SweepParameter:
    if name.startswith("flr"):
        regulator, gain, end = name.split("_")
        adjusted = f"{gain}{regulator[-1]}"  # flr1_kp_l adjusts kp1
        bound = "NB singleton (lower)" if end == "l" else "PB singleton (upper)"
        return SweepParameter(name, "gains", i, _GAIN_UNITS[adjusted],
                              f"{regulator.upper()} bound Δ{adjusted}: {bound}")
    return SweepParameter(name, "gains", i, _GAIN_UNITS[name], f"gain {name}")


def _plant_parameter(i: int, name: str) -> SweepParameter:
    zero_ok = name in ("g", "mu")
    return SweepParameter(name, "plant", i, _PLANT_UNITS[name], f"plant parameter {name}",
                          minimum=0.0, strict=not zero_ok)


#: The real-machine settings a sweep can vary or fix (``--torque-limit`` … ``--sensor-noise``):
#: name → (unit, description, minimum, strict, integer), in the order of the packed
#: ``effects`` row of :func:`flexjoint.simulate_batch` (:func:`flexjoint.kernel.effect_names`).
_EFFECTS: dict[str, tuple[str, str, float, bool, bool]] = {
    "torque_limit": ("N·m", "actuator saturation |u| <= torque_limit (--torque-limit)", 0.0, True, False),
    "slew_limit": ("N·m/s", "slew-rate limit |du/dt| <= slew_limit (--slew-limit)", 0.0, True, False),
    "quantization": ("rad", "encoder resolution of the measured x1, x3 (--quantization)", 0.0, False, False),
    "delay": ("control periods", "input delay (--delay)", 0.0, False, True),
    **{f"sensor_noise_x{k}": (unit, f"sensor noise standard deviation on the measured x{k} (--sensor-noise S{k})",
                              0.0, False, False)
       for k, unit in ((1, "rad"), (2, "rad/s"), (3, "rad"), (4, "rad/s"))},
}
#: Settings that are one value per batch in the kernel, so a sweep cannot vary them: name → why.
PER_BATCH: dict[str, str] = dict.fromkeys(
    ("amplitude", "disturbance_amplitude"),
    "the disturbance (its amplitude included) is one setting of the whole batch in the simulation kernel, "
    "not a per-episode input; run one sweep per --amplitude",
)


def _effect_parameter(i: int, name: str) -> SweepParameter:
    unit, description, minimum, strict, integer = _EFFECTS[name]
    return SweepParameter(name, "effects", i, unit, description, minimum, strict, integer)


#: Every name a sweep can vary or fix, by name: the flat gains, the plant parameters and
#: the real-machine settings (column of the per-episode ``effects`` of ``simulate_batch``).
PARAMETERS: dict[str, SweepParameter] = {
    p.name: p for p in (
        *(_gain_parameter(i, n) for i, n in enumerate(GAIN_FIELDS)),
        *(_plant_parameter(i, n) for i, n in enumerate(PLANT_FIELDS)),
        *(_effect_parameter(i, n) for i, n in enumerate(_EFFECTS)),
    )
}


def parameters_for(controller: str) -> dict[str, SweepParameter]:
    """The names a sweep of ``controller`` can vary or fix.

    :data:`PARAMETERS` for the paper's controllers; for another family its packed parameter
    names (``flexjoint.families``) and the plant's.
    """
    from .families import controller_family

    family = controller_family(controller)
    if family.name == "cascade":
        return PARAMETERS
    if not family.param_names:
        raise ConfigError(f"controller {controller!r} has no named parameters to sweep")
    units = dict(family.signal_units)
    gains = {n: SweepParameter(n, "gains", i, units.get(n, ""), f"{controller} parameter {n}")
             for i, n in enumerate(family.param_names)}
    return {**gains, **{n: p for n, p in PARAMETERS.items() if p.argument != "gains"}}


def _used_names(controller: str) -> tuple[str, ...]:
    from .families import controller_family

    family = controller_family(controller)
    return ControllerSpec.flat_fields(controller) if family.name == "cascade" else tuple(family.param_names)


def _parameter(name: str, controller: str, option: str) -> SweepParameter:
    known = parameters_for(controller)
    if name in PER_BATCH:
        raise ConfigError(f"{option}: {name} cannot be swept: {PER_BATCH[name]}")
    if name not in known:
        raise ConfigError(
            f"{option}: unknown parameter {name!r}; choose from {', '.join(known)}"
        )
    par = known[name]
    if par.argument == "gains" and name not in _used_names(controller):
        raise ConfigError(
            f"{option}: controller {controller} does not use {name}; it uses "
            f"{', '.join(_used_names(controller))}"
        )
    return par


# ------------------------------------------------------------------ randomization
def randomize_plants(
    nominal: NDArray[np.float64], seeds: NDArray[np.int64], pct: float
) -> NDArray[np.float64]:
    """Each episode's randomized plant: uniform ±``pct`` % around its nominal plant.

    This is the simulator's plant randomization,
    ``flexjoint.scenarios.Randomization.percent(pct).draw(nominal, seeds)``: for episode
    ``b``, parameter by parameter of :data:`RANDOMIZED` in ``PLANT_FIELDS`` order, ``lo +
    (hi - lo) r`` with ``lo, hi = nominal (1 ∓ pct/100)`` and ``r`` the next ``random()``
    double of ``Generator(PCG64(SeedSequence(seeds[b], spawn_key=(2,))))``; ``g`` is not
    drawn. The stream is independent of the disturbance stream ``default_rng(seed)``.

    Parameters
    ----------
    nominal : ndarray, shape (B, 7)
        Nominal plants in ``PLANT_FIELDS`` order.
    seeds : ndarray of int, shape (B,)
        Episode seeds.
    pct : float
        Half-width, percent (``0 <= pct < 100``).

    Returns
    -------
    ndarray, shape (B, 7)

    Examples
    --------
    >>> p = np.array([PlantParams().to_array()])
    >>> out = randomize_plants(p, np.array([7]), 10.0)
    >>> bool(np.all(np.abs(out / p - 1.0) <= 0.1 + 1e-12)), bool(out[0, 0] == p[0, 0])
    (True, True)
    """
    from .scenarios import Randomization

    return Randomization.percent(pct, RANDOMIZED).draw(np.asarray(nominal, dtype=np.float64), seeds)


def _randomization(value: Any) -> float | Randomization:
    """``--randomize``: a percentage as a float, or a :class:`Randomization` (given or read from TOML)."""
    if isinstance(value, Randomization):
        return value
    if isinstance(value, (str, Path)) and not isinstance(value, bool):
        try:
            value = float(str(value))
        except ValueError:
            return Randomization.from_toml(value)
    pct = as_real("randomize", value)
    if not 0.0 <= pct < 100.0:
        raise ParameterError(f"randomize must be a percentage in [0, 100), got {pct!r}")
    return pct


def _randomize_label(value: float | Randomization) -> str:
    if isinstance(value, Randomization):
        return "randomized plant (" + ", ".join(value.spec) + ")" if value.spec else ""
    return f"randomized plant ±{value:g} %" if value else ""


# ------------------------------------------------------------------ definition
@dataclass(frozen=True)
class GridAxis:
    """``--grid NAME=START:STOP:COUNT``: ``numpy.linspace(start, stop, count)``."""

    name: str
    start: float
    stop: float
    count: int

    @property
    def values(self) -> NDArray[np.float64]:
        """The grid values."""
        return np.linspace(self.start, self.stop, self.count)


@dataclass(frozen=True)
class Bound:
    """``--bounds NAME=LO:HI`` of a random sweep."""

    name: str
    low: float
    high: float


@dataclass(frozen=True)
class SweepDefinition:
    """Everything that fixes a sweep's episodes (validated; equal definitions give equal files).

    Parameters
    ----------
    controller : str
    gains : ControllerSpec
        Base gains (parameters neither swept nor fixed).
    plant : PlantParams
        Base (nominal) plant.
    reference, disturbance, config
        As for :func:`flexjoint.simulate_batch`.
    x0 : (float, float, float, float) or None
        Initial state of every episode (zero by default).
    seed : int
        Base seed: sample ``j`` of every point has seed ``seed + j``; ``--random`` points
        are drawn from it too.
    grid : tuple of GridAxis
    random : int
        Number of random points (0: no random sweep).
    bounds : tuple of Bound
    randomize : float, Randomization, str or Path
        Parameter randomization: a percentage (uniform ±PCT % on :data:`RANDOMIZED`; 0:
        off), a :class:`flexjoint.scenarios.Randomization`, or the path of a randomization
        TOML file (:meth:`~flexjoint.scenarios.Randomization.from_toml`), as ``simulate
        --randomize`` takes; stored as a float or a Randomization.
    samples : int
        Episodes per point.
    fixed : tuple of (str, float)
    scenario : Scenario or str, optional
        Real-machine effects of every episode (:mod:`flexjoint.scenarios`); its plant
        randomization, if any, is drawn per episode as ``randomize`` is (give one of the two).
    """

    controller: str = "fuzzy-fuzzy"
    gains: ControllerSpec | None = None
    plant: PlantParams = field(default_factory=PlantParams)
    reference: Reference = field(default_factory=Reference)
    disturbance: Disturbance = field(default_factory=Disturbance)
    config: SimConfig = field(default_factory=SimConfig)
    x0: tuple[float, float, float, float] | None = None
    seed: int = 0
    grid: tuple[GridAxis, ...] = ()
    random: int = 0
    bounds: tuple[Bound, ...] = ()
    randomize: float | Randomization = 0.0
    samples: int = 1
    scenario: Any = None
    fixed: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        from .controllers import load_gains
        from .families import controller_family

        family = controller_family(self.controller)
        gains = self.gains if self.gains is not None else load_gains("paper", self.controller)
        if getattr(gains, "name", None) not in family.controllers:
            raise ConfigError(f"gains must be a controller object of {self.controller!r}'s family, "
                              f"got {type(gains).__name__}")
        if isinstance(gains, ControllerSpec):
            gains = gains.with_controller(self.controller)
        object.__setattr__(self, "gains", gains)
        for name, kind in (("plant", PlantParams), ("reference", Reference), ("disturbance", Disturbance),
                           ("config", SimConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if self.x0 is not None:
            x0 = tuple(as_real(f"x0[{i}]", v) for i, v in enumerate(self.x0))
            if len(x0) != 4:
                raise ParameterError(f"x0 must be 4 numbers, got {len(x0)}")
            object.__setattr__(self, "x0", x0)
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
            raise ParameterError(f"seed must be an integer in [0, 2**63 - 1], got {self.seed!r}")
        for name in ("random", "samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "random" else 1):
                raise ConfigError(f"{name} must be a whole number >= {0 if name == 'random' else 1}, got {v!r}")
        if self.seed + self.samples - 1 > MAX_SEED:
            raise ParameterError(f"seed + samples - 1 exceeds 2**63 - 1; use a smaller seed "
                                 f"(the samples use seeds seed … seed + {self.samples - 1})")
        rz = _randomization(self.randomize)
        object.__setattr__(self, "randomize", rz)
        from .scenarios import Scenario

        scen = Scenario.from_name(self.scenario)
        if rz and scen.randomize is not None:
            raise ConfigError("the scenario randomizes the plant already; drop --randomize or pick another scenario")
        object.__setattr__(self, "scenario", scen)
        self._check_names()
        if self.grid and self.random:
            raise ConfigError("give either --grid or --random (with --bounds), not both")
        if self.random and not self.bounds:
            raise ConfigError("--random N needs --bounds NAME=LO:HI for each parameter it draws")
        if self.bounds and not self.random:
            raise ConfigError("--bounds gives the box of a random sweep; add --random N (the number of points)")
        noisy = any(self.scenario.sensor_noise) or any(
            n.startswith("sensor_noise_") for n in self.swept) or any(
            n.startswith("sensor_noise_") and v for n, v in self.fixed)
        if self.samples > 1 and not self.randomize and not self.disturbance.is_random \
                and self.scenario.randomize is None and not noisy:
            raise ConfigError(
                "--samples N repeats each point with seeds seed … seed + N - 1, which changes nothing "
                "without --randomize, a random --disturbance (uniform) or sensor noise"
            )
        if self.n_episodes > MAX_EPISODES:
            raise ConfigError(f"the sweep has {self.n_episodes:.3g} episodes, more than {MAX_EPISODES:.0e}; "
                              "split it into several sweeps")
        # Every plant the sweep can produce must be a valid plant.
        known = parameters_for(self.controller)
        PlantParams(**{**self.plant.to_dict(), **{n: v for n, v in self.fixed if known[n].argument == "plant"}})
        self._check_delay()

    def _check_delay(self) -> None:
        """Every delay the sweep runs is shorter than the episode."""
        n_control = self.config.n_control
        values = [(f"--grid {a.name}", float(np.max(a.values))) for a in self.grid if a.name == "delay"]
        values += [(f"--fixed {n}", float(v)) for n, v in self.fixed if n == "delay"]
        for option, v in values:
            if v >= n_control:
                raise ConfigError(
                    f"{option}: delay {v:g} is not shorter than the episode ({n_control} control periods of "
                    f"{self.config.control_period:g} s); give a smaller delay or a longer --duration"
                )

    def _check_names(self) -> None:
        seen: dict[str, str] = {}

        def claim(name: str, option: str) -> SweepParameter:
            par = _parameter(name, self.controller, option)
            if name in seen:
                raise ConfigError(f"{name} is given twice ({seen[name]} and {option}); give each parameter once")
            seen[name] = option
            return par

        for axis in self.grid:
            if not isinstance(axis, GridAxis):
                raise ConfigError(f"grid entries must be GridAxis, got {type(axis).__name__}")
            option = f"--grid {axis.name}"
            par = claim(axis.name, option)
            start, stop = par.check(axis.start, option), par.check(axis.stop, option)
            if isinstance(axis.count, bool) or not isinstance(axis.count, (int, np.integer)) or axis.count < 1:
                raise ConfigError(f"{option}: COUNT must be a whole number >= 1, got {axis.count!r}")
            if axis.count == 1 and start != stop:
                raise ConfigError(f"{option}: COUNT 1 needs START = STOP (got {start:g} and {stop:g})")
            if par.integer:
                for v in axis.values:
                    par.check(float(v), f"{option}={start:g}:{stop:g}:{axis.count}")
        for b in self.bounds:
            if not isinstance(b, Bound):
                raise ConfigError(f"bounds entries must be Bound, got {type(b).__name__}")
            option = f"--bounds {b.name}"
            par = claim(b.name, option)
            if par.integer:
                raise ConfigError(f"{option}: {b.name} takes whole numbers of {par.unit}, which a random sweep "
                                  "(uniform draws) cannot give; sweep it with --grid")
            lo, hi = par.check(b.low, option), par.check(b.high, option)
            if not lo < hi:
                raise ConfigError(f"{option}: needs LO < HI, got {lo:g}:{hi:g} (fix a value with --fixed)")
        for name, value in self.fixed:
            option = f"--fixed {name}"
            claim(name, option).check(value, option)

    # -- shape
    @property
    def swept(self) -> tuple[str, ...]:
        """Names of the swept parameters, in option order."""
        return tuple(a.name for a in self.grid) + tuple(b.name for b in self.bounds)

    @property
    def parameter_columns(self) -> tuple[str, ...]:
        """Parameter columns of the output: swept, then fixed."""
        return self.swept + tuple(n for n, _ in self.fixed)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column of the output, in order."""
        return self.parameter_columns + RESULT_COLUMNS

    @property
    def n_points(self) -> int:
        """Parameter points (grid product, random points, or 1)."""
        if self.grid:
            return math.prod(a.count for a in self.grid)
        return self.random or 1

    @property
    def n_episodes(self) -> int:
        """Episodes: points × samples."""
        return self.n_points * self.samples

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (also the identity of the sweep for resuming)."""
        assert self.gains is not None  # set in __post_init__
        return {
            "controller": self.controller,
            "gains": self.gains.flat(),
            "plant": self.plant.to_dict(),
            "reference": self.reference.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "config": {k: list(v) if isinstance(v, tuple) else v for k, v in self.config.to_dict().items()},
            "x0": None if self.x0 is None else list(self.x0),
            "seed": int(self.seed),
            "grid": [[a.name, a.start, a.stop, int(a.count)] for a in self.grid],
            "random": int(self.random),
            "bounds": [[b.name, b.low, b.high] for b in self.bounds],
            "randomize": self.randomize if isinstance(self.randomize, float) else self.randomize.to_dict(),
            "scenario": self.scenario.to_dict(),
            "samples": int(self.samples),
            "fixed": [[n, v] for n, v in self.fixed],
            "columns": list(self.columns),
            "episodes": self.n_episodes,
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as canonical JSON (sorted keys, full float precision)."""
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=False, separators=(",", ":"))


class SweepSource:
    """The sweep's episodes as an :class:`flexjoint.execution.EpisodeSource` (built by range, in the client)."""

    def __init__(self, definition: SweepDefinition) -> None:
        d = definition
        if d.gains is None:  # pragma: no cover - SweepDefinition always sets it
            raise ConfigError("a sweep needs gains")
        self.definition = d
        self._axes = [a.values for a in d.grid]
        self._counts = tuple(a.count for a in d.grid)
        if d.random:
            rng = np.random.default_rng([int(d.seed), RANDOM_POINTS_KEY])
            lo = np.array([b.low for b in d.bounds])
            hi = np.array([b.high for b in d.bounds])
            self._points: NDArray[np.float64] | None = rng.uniform(lo, hi, size=(d.random, len(d.bounds)))
        else:
            self._points = None
        fixed = dict(d.fixed)
        from .families import controller_family

        self.parameters = parameters_for(d.controller)
        pack = controller_family(d.controller).pack
        if pack is None:  # pragma: no cover - every registered family packs its objects
            raise ConfigError(f"controller {d.controller!r} cannot be swept")
        self._base: dict[str, NDArray[np.float64]] = {
            "gains": np.array(pack(d.gains), dtype=np.float64), "plant": d.plant.to_array(),
        }
        if any(self.parameters[n].argument == "effects" for n in (*d.swept, *fixed)):
            # The scenario's real-machine settings, with the swept and fixed ones replaced per episode.
            self._base["effects"] = d.scenario.effects_row()
        for name, value in fixed.items():
            par = self.parameters[name]
            if par.argument in self._base:
                self._base[par.argument][par.column] = value
        varying = {self.parameters[n].argument for n in d.swept}
        self._varying = sorted(varying)
        scenario = d.scenario
        if d.randomize:
            # simulate_batch draws each episode's true plant around its nominal plant (the controller keeps
            # the nominal model), where the chunk runs: the simulator's randomization, as simulate's.
            rz = d.randomize if isinstance(d.randomize, Randomization) else Randomization.percent(
                d.randomize, RANDOMIZED)
            scenario = replace(scenario, randomize=rz)
        self.shared: dict[str, Any] = {
            "controller": d.controller, "reference": d.reference, "disturbance": d.disturbance,
            "config": d.config, "scenario": scenario,
        }
        if d.x0 is not None:
            self.shared["x0"] = np.array(d.x0)
        for arg, row in self._base.items():
            if arg not in varying:
                self.shared[arg] = row

    def __len__(self) -> int:
        return self.definition.n_episodes

    def swept_values(self, start: int, stop: int) -> dict[str, NDArray[np.float64]]:
        """Values of the swept parameters for episodes ``start … stop - 1``."""
        return self._at_points(np.arange(start, stop, dtype=np.int64) // self.definition.samples)

    def _at_points(self, point: NDArray[np.int64]) -> dict[str, NDArray[np.float64]]:
        d = self.definition
        if d.grid:
            index = np.unravel_index(point, self._counts)
            return {a.name: values[i] for a, values, i in zip(d.grid, self._axes, index, strict=True)}
        if self._points is not None:
            return {b.name: self._points[point, k] for k, b in enumerate(d.bounds)}
        return {}

    def seeds(self, start: int, stop: int) -> NDArray[np.int64]:
        """Seeds of episodes ``start … stop - 1``: ``seed + sample index``."""
        d = self.definition
        return (d.seed + np.arange(start, stop, dtype=np.int64) % d.samples).astype(np.int64)

    def slice(self, start: int, stop: int) -> dict[str, Any]:
        """``simulate_batch`` per-episode inputs of episodes ``start … stop - 1``."""
        n = stop - start
        values = self.swept_values(start, stop)
        out: dict[str, Any] = {}
        for arg in self._varying:
            rows = np.tile(self._base[arg], (n, 1))
            for name, vals in values.items():
                par = self.parameters[name]
                if par.argument == arg:
                    rows[:, par.column] = vals
            out[arg] = rows
        out["seeds"] = self.seeds(start, stop)
        return out

    def point_rows(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Packed gains (P, 14) and nominal plants (P, 7) of every point, before any randomization."""
        n = self.definition.n_points
        rows = {arg: np.tile(base, (n, 1)) for arg, base in self._base.items()}
        for name, vals in self._at_points(np.arange(n, dtype=np.int64)).items():
            par = self.parameters[name]
            if par.argument in rows:
                rows[par.argument][:, par.column] = vals
        return rows["gains"], rows["plant"]

    def parameter_table(self) -> dict[str, NDArray[np.float64]]:
        """The parameter columns of every episode."""
        n = len(self)
        table = dict(self.swept_values(0, n))
        for name, value in self.definition.fixed:
            table[name] = np.full(n, float(value))
        return table


# ------------------------------------------------------------------ result
@dataclass(frozen=True, eq=False)
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    definition : SweepDefinition
    table : dict of ndarray
        One array per column of :attr:`SweepDefinition.columns`, in that order.
    output : Path or None
        Where it was written.
    scheduler : str
        Where the episodes ran (``"journal"`` parts excepted).
    sizing : ChunkSizing or None
        How chunks were sized (None when nothing ran: everything came from the journal or a
        finished output).
    resumed_episodes : int
        Episodes taken from the journal of an interrupted run.
    wall_time_s : float
    already_complete : bool
        The output already held this sweep: nothing ran, the table was read back.
    """

    definition: SweepDefinition
    table: dict[str, NDArray[Any]]
    output: Path | None = None
    scheduler: str = "in-process"
    sizing: ChunkSizing | None = None
    resumed_episodes: int = 0
    wall_time_s: float = 0.0
    already_complete: bool = False

    def __len__(self) -> int:
        return self.definition.n_episodes

    @property
    def columns(self) -> tuple[str, ...]:
        """Column names, in order."""
        return tuple(self.table)

    def best(self) -> dict[str, Any] | None:
        """The row with the lowest cost among episodes that did not diverge (None if all diverged)."""
        cost = np.where(self.table["diverged"], np.inf, self.table["cost"])
        if not np.any(np.isfinite(cost)):
            return None
        i = int(np.argmin(cost))
        return {k: v[i].item() for k, v in self.table.items()}

    def to_arrow(self) -> Any:
        """The table as a :class:`pyarrow.Table` (with the definition in its schema metadata)."""
        try:
            import pyarrow as pa
        except ImportError:
            raise ConfigError(_PARQUET_HINT) from None
        meta = {METADATA_KEY: self.definition.to_json(), "flexjoint.version": _version()}
        return pa.table({k: pa.array(v) for k, v in self.table.items()}, metadata=meta)

    def to_pandas(self) -> Any:
        """The table as a :class:`pandas.DataFrame` (needs pandas: ``flexjoint[sweep]``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ConfigError("to_pandas needs pandas: pip install 'flexjoint[sweep]'") from None
        return pd.DataFrame(dict(self.table), columns=list(self.table))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe summary (``--json``)."""
        div = self.table["diverged"]
        return {
            "output": None if self.output is None else str(self.output),
            "episodes": len(self),
            "points": self.definition.n_points,
            "samples": self.definition.samples,
            "columns": list(self.columns),
            "diverged": int(np.sum(div)),
            "best": self.best(),
            "scheduler": self.scheduler,
            "chunk_size": None if self.sizing is None else self.sizing.chunk_size,
            "resumed_episodes": self.resumed_episodes,
            "already_complete": self.already_complete,
            "wall_time_s": self.wall_time_s,
        }

    def summary(self) -> str:
        """A short readable description."""
        d = self.definition
        what = (" × ".join(f"{a.name} ({a.count})" for a in d.grid) if d.grid else
                f"{d.random} random points over {', '.join(b.name for b in d.bounds)}" if d.random else "one point")
        lines = [f"sweep of {d.controller}: {what}, {d.samples} sample(s) each = {len(self)} episodes "
                 f"({self.scheduler}, {self.wall_time_s:.3g} s)"]
        if self.already_complete:
            lines[0] = (f"sweep of {d.controller}: {what}, {len(self)} episodes: already complete in "
                        f"{self.output} (nothing to run; --overwrite reruns it)")
        elif self.resumed_episodes:
            lines.append(f"  {self.resumed_episodes} episodes resumed from the journal")
        lines.append(f"  diverged: {int(np.sum(self.table['diverged']))}")
        best = self.best()
        if best is not None:
            where = ", ".join(f"{n} = {best[n]:.6g}" for n in d.parameter_columns)
            lines.append(f"  best cost J = {best['cost']:.6g} rad" + (f" at {where}" if where else "")
                         + f" (seed {best['seed']})")
        if self.output is not None and not self.already_complete:
            lines.append(f"  wrote {self.output}")
        return "\n".join(lines)


def _version() -> str:
    from . import __version__

    return __version__


# ------------------------------------------------------------------ files
def output_format(path: Path, fmt: str | None) -> str:
    """The format of ``path``: ``fmt`` if given, else from its suffix (``.parquet``/``.pq``, ``.csv``)."""
    by_suffix = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        if by_suffix is None:
            raise ConfigError(f"cannot tell the format of {str(path)!r} from its suffix; "
                              "name it .parquet or .csv, or give --format")
        return by_suffix
    if fmt not in FORMATS:
        raise ConfigError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if by_suffix is not None and by_suffix != fmt:
        raise ConfigError(f"--format {fmt} does not match the suffix of {str(path)!r}")
    return fmt


def _replace_atomically(path: Path, write: Any) -> None:
    """``write(tmp)`` to a temporary file beside ``path``, flush it to disk, then rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _write_csv(table: Mapping[str, NDArray[Any]], path: Path) -> None:
    cols = list(table)
    data = [table[c].tolist() for c in cols]
    floats = [table[c].dtype.kind == "f" for c in cols]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(cols)
        for row in zip(*data, strict=True):
            writer.writerow([repr(v) if f else v for v, f in zip(row, floats, strict=True)])


def write_table(result: SweepResult, path: Path, fmt: str) -> None:
    """Write ``result`` to ``path`` atomically in ``fmt``."""
    if fmt == "parquet":
        table = result.to_arrow()
        import pyarrow.parquet as pq

        _replace_atomically(path, lambda tmp: pq.write_table(table, tmp))
    else:
        _replace_atomically(path, lambda tmp: _write_csv(result.table, tmp))


def _read_parquet_definition(path: Path) -> str | None:
    """The sweep definition stored in a Parquet file, or None if it is not a sweep file."""
    try:
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
    except Exception:
        return None
    raw = meta.get(METADATA_KEY.encode())
    return None if raw is None else raw.decode("utf-8")


def load_sweep(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a sweep output (Parquet or CSV) as columns of NumPy arrays, in file order."""
    p = Path(path)
    fmt = output_format(p, None)
    if fmt == "parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise ConfigError(_PARQUET_HINT) from None
        table = pq.read_table(p)
        return {name: table.column(name).to_numpy() for name in table.column_names}
    with p.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out: dict[str, NDArray[Any]] = {}
    for i, name in enumerate(header):
        col = [r[i] for r in body]
        if name == "diverged":
            out[name] = np.array([v == "True" for v in col], dtype=bool)
        elif name == "seed":
            out[name] = np.array([int(v) for v in col], dtype=np.int64)
        else:
            out[name] = np.array([float(v) for v in col], dtype=np.float64)
    return out


class _Journal:
    """Finished chunks of an unfinished sweep, in ``OUTPUT.journal/`` (one writer: an flock)."""

    def __init__(self, output: Path, identity: str, overwrite: bool) -> None:
        self.dir = output.with_name(output.name + ".journal")
        self.identity = identity
        self._fd: int | None = None
        shown = str(self.dir)
        if self.dir.is_symlink() or (self.dir.exists() and not self.dir.is_dir()):
            raise ConfigError(f"{shown!r} exists and is not a sweep journal directory; "
                              "remove it or choose another --output")
        try:
            self.dir.mkdir(exist_ok=True)
            self._lock()
        except OSError as exc:
            raise ConfigError(f"cannot use the sweep journal {shown!r}: {exc.strerror or exc}") from None
        ident = self.dir / "sweep.json"
        stored = ident.read_text(encoding="utf-8") if ident.is_file() else None
        if stored is not None and stored != identity:
            if not overwrite:
                self.close()
                raise ConfigError(
                    f"{shown!r} holds an unfinished sweep with other settings (or another flexjoint); "
                    "rerun the command that started it to finish it, or pass --overwrite to discard it"
                )
            self._clear()
            stored = None
        if stored is None:
            self._clear()
            _replace_atomically(ident, lambda tmp: tmp.write_text(identity, encoding="utf-8"))
        for tmp in self.dir.glob(".*.tmp-*"):
            with contextlib.suppress(OSError):
                tmp.unlink()

    def _lock(self) -> None:
        import fcntl

        fd = os.open(self.dir / "lock", os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ConfigError(
                f"another flexjoint sweep is writing {str(self.dir.with_suffix(''))!r} "
                f"(its journal {str(self.dir)!r} is locked); wait for it or choose another --output"
            ) from None
        self._fd = fd

    def _clear(self) -> None:
        for f in self.dir.glob("chunk-*.npz"):
            f.unlink()

    def chunks(self, n: int) -> Iterator[tuple[int, int, dict[str, NDArray[Any]]]]:
        """Stored chunks (non-overlapping, complete, inside ``0 … n``); others are deleted."""
        taken = np.zeros(n, dtype=bool)
        for f in sorted(self.dir.glob("chunk-*.npz")):
            try:
                _, a_text, b_text = f.stem.split("-")
                a, b = int(a_text), int(b_text)
                with np.load(f, allow_pickle=False) as data:
                    arrays = {k: data[k] for k in _OUTPUTS}
                ok = 0 <= a < b <= n and all(len(v) == b - a for v in arrays.values()) and not taken[a:b].any()
            except Exception:  # unreadable in any way (cut short, not an npz): run those episodes again
                ok = False
            if not ok:
                f.unlink()
                continue
            taken[a:b] = True
            yield a, b, arrays

    def add(self, start: int, stop: int, outputs: Mapping[str, NDArray[Any]]) -> None:
        """Store one finished chunk (atomically)."""
        path = self.dir / f"chunk-{start:012d}-{stop:012d}.npz"

        arrays: dict[str, Any] = {k: outputs[k] for k in _OUTPUTS}

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.savez(fh, **arrays)

        try:
            _replace_atomically(path, write)
        except OSError as exc:
            raise ConfigError(f"cannot write the sweep journal {str(self.dir)!r}: {exc.strerror or exc}") from None

    def is_empty(self) -> bool:
        """Whether no chunk is stored."""
        return not any(self.dir.glob("chunk-*.npz"))

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def remove(self) -> None:
        """Delete the journal (the output is in place)."""
        self._clear()
        for name in ("sweep.json", "lock"):
            with contextlib.suppress(FileNotFoundError):
                (self.dir / name).unlink()
        self.close()
        with contextlib.suppress(OSError):
            self.dir.rmdir()


def _journal_identity(definition: SweepDefinition) -> str:
    env = dict(environment_signature())
    return json.dumps({"definition": json.loads(definition.to_json()),
                       "flexjoint": env["flexjoint"], "source": env["flexjoint source"]},
                      sort_keys=True, separators=(",", ":"))


def _check_output(path: Path, definition: SweepDefinition, fmt: str, overwrite: bool) -> bool:
    """True if ``path`` already holds this very sweep (finished); refuse other existing files."""
    try:
        exists = path.exists() or path.is_symlink()
        is_dir = path.is_dir()
    except (OSError, ValueError) as exc:
        raise ConfigError(f"invalid --output {str(path)!r}: {exc}") from None
    if is_dir:
        raise ConfigError(f"--output {str(path)!r} is a directory; give a file path")
    if not path.parent.is_dir():
        raise ConfigError(f"--output {str(path)!r}: directory {str(path.parent)!r} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise ConfigError(f"--output {str(path)!r}: cannot write in {str(path.parent)!r}")
    if not exists:
        return False
    if overwrite:
        return False
    if fmt == "parquet" and not path.is_symlink() and _read_parquet_definition(path) == definition.to_json():
        return True
    raise ConfigError(f"--output {str(path)!r} exists; pass --overwrite to replace it, or choose another path")


# ------------------------------------------------------------------ running
def run_sweep(
    definition: SweepDefinition,
    output: str | Path | None = None,
    *,
    scheduler: str | Executor | Any = None,
    chunk_size: int | None = None,
    fmt: str | None = None,
    overwrite: bool = False,
    progress: bool = False,
) -> SweepResult:
    """Run a sweep (resuming an interrupted one) and write its table.

    Parameters
    ----------
    definition : SweepDefinition
    output : str or Path, optional
        ``FILE.parquet`` or ``FILE.csv``; ``None`` keeps the result in memory only
        (nothing to resume).
    scheduler : str, Executor or distributed.Client, optional
        Where the episodes run (:func:`flexjoint.execution.parse_scheduler`).
    chunk_size : int, optional
        Episodes per task (default: chosen from measured costs).
    fmt : {"parquet", "csv"}, optional
        Output format (default from the suffix).
    overwrite : bool
        Replace an existing output, or discard a journal of another sweep.
    progress : bool
        Show a progress bar.

    Returns
    -------
    SweepResult
    """
    if not isinstance(definition, SweepDefinition):
        raise ConfigError(f"run_sweep needs a SweepDefinition, got {type(definition).__name__}")
    t0 = time.perf_counter()
    source = SweepSource(definition)
    n = len(source)
    path = None if output is None else Path(output)
    form = None
    if path is not None:
        form = output_format(path, fmt)
        if form == "parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ConfigError(_PARQUET_HINT) from None
        if _check_output(path, definition, form, overwrite):
            stale = path.with_name(path.name + ".journal")
            if stale.is_dir() and not stale.is_symlink():
                with contextlib.suppress(ConfigError):
                    _Journal(path, _journal_identity(definition), False).remove()
            return SweepResult(definition, load_sweep(path), path, "none (already complete)", None, 0,
                               time.perf_counter() - t0, already_complete=True)
    outputs: dict[str, NDArray[Any]] = {k: np.empty(n, dtype=np.bool_ if k == "diverged" else np.float64)
                                        for k in _OUTPUTS}
    seen = np.zeros(n, dtype=np.int8)
    journal = None if path is None else _Journal(path, _journal_identity(definition), overwrite)
    resumed = 0
    sizing = None
    where = str(scheduler) if isinstance(scheduler, Executor) else None
    try:
        if journal is not None:
            for a, b, arrays in journal.chunks(n):
                for k, v in arrays.items():
                    outputs[k][a:b] = v
                seen[a:b] = 1
                resumed += b - a
        todo = _missing_ranges(seen)
        from tqdm.auto import tqdm

        bar = tqdm(total=n, initial=resumed, unit="episode", desc="sweep", disable=not progress,
                   dynamic_ncols=True)
        try:
            if todo:
                executor = scheduler if isinstance(scheduler, Executor) else Executor(scheduler)
                own = executor is not scheduler
                try:
                    executor.start()
                    where = str(executor)
                    stream = executor.stream(source, source.shared, outputs=_OUTPUTS, chunk_size=chunk_size,
                                             ranges=todo)
                    try:
                        for chunk in stream:
                            if journal is not None:
                                journal.add(chunk.start, chunk.stop, chunk.outputs)
                            for k in _OUTPUTS:
                                outputs[k][chunk.start:chunk.stop] = chunk.outputs[k]
                            seen[chunk.start:chunk.stop] += 1
                            bar.update(len(chunk))
                    finally:
                        stream.close()
                    sizing = stream.sizing
                finally:
                    if own:
                        executor.close()
        finally:
            bar.close()
        if not np.all(seen == 1):
            raise ExecutionError(f"{int(np.sum(seen != 1))} episodes were not run exactly once")
        table: dict[str, NDArray[Any]] = dict(source.parameter_table())
        table["seed"] = source.seeds(0, n)
        for k in _OUTPUTS:
            table[k] = outputs[k]
        table = {k: table[k] for k in definition.columns}
        where = where or ("in-process" if todo else "none (every episode from the journal)")
        result = SweepResult(definition, table, path, where, sizing, resumed,
                             time.perf_counter() - t0)
        if path is not None and form is not None:
            try:
                write_table(result, path, form)
            except OSError as exc:
                raise ConfigError(f"cannot write --output {str(path)!r}: {exc.strerror or exc}") from None
            if journal is not None:
                journal.remove()
                journal = None
        return result
    except BaseException:
        if journal is not None and journal.is_empty():
            journal.remove()  # nothing finished: leave nothing behind
            journal = None
        raise
    finally:
        if journal is not None:
            journal.close()


def _missing_ranges(seen: NDArray[np.int8]) -> list[tuple[int, int]]:
    """Contiguous ranges of episodes not yet done."""
    missing = np.flatnonzero(seen == 0)
    if missing.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(missing) != 1)
    starts = np.concatenate([[missing[0]], missing[breaks + 1]])
    stops = np.concatenate([missing[breaks] + 1, [missing[-1] + 1]])
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


# ------------------------------------------------------------------ figure
def _grid_2d(d: SweepDefinition) -> tuple[GridAxis, GridAxis]:
    if len(d.grid) != 2 or any(a.count < 2 for a in d.grid):
        raise ConfigError("a sweep figure needs a 2-D grid: exactly two --grid parameters, each with COUNT >= 2")
    return d.grid[0], d.grid[1]


def stability_grid(result: SweepResult) -> NDArray[np.float64]:
    """Spectral radius of the fast local-stability check at every point of a 2-D grid sweep.

    :func:`flexjoint.analysis.spectral_radius_batch` of each point's gains on its nominal
    plant (before any randomization), at the reference amplitude as set point, with the
    sweep's control period, ``dt`` and FLR domains: the larger radius of the sweep's own
    map (its discretization) and the exact zero-order-hold map, the verdict the safe tuner
    and the benchmark use.

    Returns
    -------
    ndarray, shape (n0, n1)
        ``ρ(M)``; below 1 the equilibrium is locally asymptotically stable in the simulated
        loop and in the sampled-data loop of the continuous plant.
    """
    from .analysis import spectral_radius_batch, stability_methods

    d = result.definition
    ax0, ax1 = _grid_2d(d)
    gains, plants = SweepSource(d).point_rows()
    rho = np.empty(gains.shape[0])
    unique, inverse = np.unique(plants, axis=0, return_inverse=True)
    for k, row in enumerate(unique):
        mask = inverse.reshape(-1) == k
        rho[mask] = spectral_radius_batch(
            d.controller, gains[mask], plant=PlantParams(**dict(zip(PLANT_FIELDS, row.tolist(), strict=True))),
            set_point=d.reference.amplitude, method=stability_methods(d.config.discretization),
            control_period=d.config.control_period, dt=d.config.dt,
            e_domain=d.config.e_domain, de_domain=d.config.de_domain,
        )
    return rho.reshape(ax0.count, ax1.count)


def _has_delay(d: SweepDefinition) -> bool:
    """Whether some episode of the sweep has an input delay (which the fast check does not model)."""
    return (d.scenario.delay > 0 or any(a.name == "delay" and a.stop + a.start > 0 for a in d.grid)
            or any(n == "delay" and v > 0 for n, v in d.fixed))


def plot_sweep(result: SweepResult, path: str | Path | None = None) -> Any:
    """Cost map of a 2-D grid sweep with the stability boundary of the fast check.

    The colour is the cost ``J`` (mean over a point's samples, log scale); points where
    any sample diverged are grey. The line is ``ρ(M) = 1`` of
    :func:`flexjoint.analysis.spectral_radius_batch` on the nominal plant (the local
    stability of the equilibrium at the reference amplitude, the simulator's
    discretization), evaluated at every grid point. The check is that of the loop without
    real-machine effects; with an input delay in any episode no line is drawn (a note says
    so), since a delay changes the loop's stability.

    Parameters
    ----------
    result : SweepResult
        A sweep with exactly two ``--grid`` parameters, each with ``COUNT >= 2``.
    path : str or Path, optional
        Save there (format from the suffix; written atomically).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    d = result.definition
    ax0, ax1 = _grid_2d(d)
    n0, n1, s = ax0.count, ax1.count, d.samples
    cost = np.asarray(result.table["cost"], dtype=np.float64).reshape(n0, n1, s)
    div = np.asarray(result.table["diverged"], dtype=bool).reshape(n0, n1, s)
    bad = div.any(axis=2) | ~np.all(np.isfinite(cost), axis=2)
    mean = np.where(bad, np.nan, np.where(bad[..., None], 0.0, cost).mean(axis=2))
    rho = stability_grid(result)
    fig = Figure(figsize=(6.4, 4.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    v0, v1 = ax0.values, ax1.values
    finite = mean[np.isfinite(mean)]
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        mesh = ax.pcolormesh(v0, v1, mean.T, shading="nearest", cmap="viridis",
                             norm=LogNorm(vmin=lo, vmax=hi if hi > lo else lo * 1.0001))
        fig.colorbar(mesh, ax=ax, label="cost J (rad)" + (f", mean of {s} samples" if s > 1 else ""))
    if bad.any():
        ax.pcolormesh(v0, v1, np.where(bad, 1.0, np.nan).T, shading="nearest",
                      cmap=ListedColormap(["#9e9e9e"]), vmin=0.0, vmax=1.0)
    handles = [Line2D([], [], color="#9e9e9e", marker="s", ls="", label="diverged")] if bad.any() else []
    stable = rho < 1.0
    if _has_delay(d):
        ax.text(0.02, 0.02, "no stability boundary: the fast check has no input delay", transform=ax.transAxes,
                fontsize=8, color="red")
    elif stable.any() and (~stable).any():
        ax.contour(v0, v1, np.where(np.isfinite(rho), rho, 1e3).T, levels=[1.0], colors="red", linewidths=1.5)
        handles.append(Line2D([], [], color="red", label="ρ(M) = 1: local stability boundary"))
    else:
        note = "locally stable everywhere (ρ < 1)" if stable.all() else "locally unstable everywhere (ρ ≥ 1)"
        ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize=8, color="red")
    best = result.best()
    if best is not None:
        ax.plot(best[ax0.name], best[ax1.name], marker="*", color="white", mec="k", ms=13, ls="")
        handles.append(Line2D([], [], marker="*", color="white", mec="k", ms=11, ls="",
                              label=f"lowest cost {best['cost']:.4g} rad"))
    known = parameters_for(d.controller)
    p0, p1 = known[ax0.name], known[ax1.name]
    ax.set_xlabel(f"{ax0.name} ({p0.unit})")
    ax.set_ylabel(f"{ax1.name} ({p1.unit})")
    rz = _randomize_label(d.randomize)
    dist = d.disturbance.kind + (f", {rz}" if rz else "")
    ax.set_title(f"{d.controller}, {d.reference.kind} reference, disturbance {dist}", fontsize=9)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
    if path is not None:
        target = Path(path)
        suffix = target.suffix.lstrip(".").lower() or "png"
        _replace_atomically(target, lambda tmp: fig.savefig(tmp, format=suffix, dpi=120))
    return fig


# ------------------------------------------------------------------ command line
def _assignment(text: str, option: str, parts: int) -> tuple[str, list[str]]:
    name, sep, rest = text.partition("=")
    fields = rest.split(":") if sep else []
    if not sep or not name.strip() or len(fields) != parts:
        shape = {1: "NAME=VALUE", 2: "NAME=LO:HI", 3: "NAME=START:STOP:COUNT"}[parts]
        raise ConfigError(f"{option} needs {shape}, got {text!r}")
    return name.strip(), fields


def _number(text: str, option: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"{option}: {text!r} is not a number") from None


def _count(text: str, option: str) -> int:
    if not text.strip().isdigit():
        raise ConfigError(f"{option}: COUNT must be a whole number >= 1, got {text!r}")
    return int(text)


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``sweep`` options to ``parser`` (the simulation options are ``simulate``'s)."""
    from ._cliargs import add_disturbance_arguments, add_reference_arguments, add_scenario_arguments
    from .families import controller_names
    from .kernel import INTEGRATORS

    p = parser
    names = ", ".join(PARAMETERS)
    p.add_argument("--output", type=path_arg, required=True, metavar="FILE.parquet|FILE.csv",
                   help="the table, one row per episode (format from the suffix, or --format)")
    p.add_argument("--format", default=None, choices=FORMATS, help="output format (default: from the suffix)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --output (or discard the journal of another sweep)")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:COUNT",
                   help="sweep NAME over COUNT evenly spaced values, both ends included; repeatable "
                        f"(Cartesian product). NAME is one of {names}")
    p.add_argument("--random", type=int, default=0, metavar="N", help="N random points in the --bounds box")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="a parameter of the --random sweep and its range; repeatable")
    p.add_argument("--randomize", type=path_arg, default=None, metavar="PCT|FILE.toml",
                   help="draw each episode's plant around its nominal plant from the episode's seed: uniform "
                        "±PCT %% on m, l, I_l, I_m, k, mu, or per-parameter distributions in a TOML file "
                        "(the values simulate takes; docs/scenarios.md) (default: none)")
    p.add_argument("--samples", type=int, default=1, metavar="N",
                   help="episodes per point (sample j has seed SEED + j)")
    p.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter for every episode (a column of the output); repeatable")
    p.add_argument("--scheduler", default=None, metavar="in-process|local:N|ADDRESS", help=SCHEDULER_HELP)
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="episodes per task (default: chosen from the measured task overhead and episode cost)")
    p.add_argument("--figure", type=path_arg, default=None, metavar="FILE.png",
                   help="cost map of a 2-D grid sweep with the stability boundary (PNG, SVG or PDF by suffix) "
                        "(default: no figure)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object (summary)")
    # The simulation options of ``flexjoint simulate`` (same names, defaults and choices).
    p.add_argument("--controller", default="fuzzy-fuzzy", choices=controller_names(),
                   help="controller (the parameters of a family other than the paper's cascade are its packed "
                        "names, docs/baselines.md)")
    p.add_argument("--gains", type=path_arg, default="paper", metavar="paper|default|FILE.toml",
                   help="base gains (parameters neither swept nor fixed): 'paper' (the paper's tuned values; "
                        "for a classical baseline its documented defaults, as 'default') or a TOML gains file")
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu")
    add_reference_arguments(p, switch_follows_duration=True)
    add_disturbance_arguments(p)
    add_scenario_arguments(p, randomize=False,
                           what=" They apply to every episode of the sweep; a setting swept or fixed by name "
                                "(torque_limit, slew_limit, quantization, delay, sensor_noise_x1 … x4) replaces "
                                "it per episode (--randomize is the sweep's own).")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed, 0 … 2**63-1: sample j has disturbance seed SEED + j")
    p.add_argument("--integrator", default="euler", choices=INTEGRATORS,
                   help="euler (the paper's forward Euler), rk4, or exact (exact zero-order hold)")
    p.add_argument("--dt", type=float, default=0.005, help="Euler (integration) step, s")
    p.add_argument("--control-period", type=float, default=0.05, help="control period Tc, s")
    p.add_argument("--duration", type=float, default=10.0, help="episode length, s")
    p.add_argument("--x0", type=float, nargs=4, default=None, metavar=("X1", "X2", "X3", "X4"),
                   help="initial state of every episode (rad, rad/s, rad, rad/s) (default: zero)")


def definition_from_args(args: argparse.Namespace) -> SweepDefinition:
    """The :class:`SweepDefinition` of parsed ``sweep`` options."""
    from .controllers import load_gains
    from .plant import load_plant

    grid = []
    for text in args.grid:
        name, (a, b, c) = _assignment(text, "--grid", 3)
        option = f"--grid {text}"
        grid.append(GridAxis(name, _number(a, option), _number(b, option), _count(c, option)))
    bounds = []
    for text in args.bounds:
        name, (a, b) = _assignment(text, "--bounds", 2)
        bounds.append(Bound(name, _number(a, f"--bounds {text}"), _number(b, f"--bounds {text}")))
    fixed = []
    for text in args.fixed:
        name, (v,) = _assignment(text, "--fixed", 1)
        fixed.append((name, _number(v, f"--fixed {text}")))
    if args.random < 0:
        raise ConfigError(f"--random must be a whole number >= 1, got {args.random}")
    if args.samples < 1:
        raise ConfigError(f"--samples must be a whole number >= 1, got {args.samples}")
    if not 0 <= args.seed <= MAX_SEED:
        raise ParameterError(f"--seed must lie in [0, 2**63 - 1], got {args.seed}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ConfigError(f"--chunk-size must be a whole number >= 1, got {args.chunk_size}")
    from ._cliargs import disturbance_from_args, reference_from_args, scenario_from_args

    _check_scenario_options(args, [a.name for a in grid] + [b.name for b in bounds] + [n for n, _ in fixed])
    cfg = SimConfig(dt=args.dt, control_period=args.control_period, duration=args.duration,
                    integrator=args.integrator)
    return SweepDefinition(
        controller=args.controller, gains=load_gains(args.gains, args.controller), plant=load_plant(args.plant),
        reference=reference_from_args(args, duration=cfg.duration), disturbance=disturbance_from_args(args),
        config=cfg,
        x0=None if args.x0 is None else tuple(args.x0), seed=args.seed, grid=tuple(grid),
        random=args.random, bounds=tuple(bounds), randomize=_randomize_arg(args.randomize), samples=args.samples,
        scenario=scenario_from_args(argparse.Namespace(**{**vars(args), "randomize": None}), cfg),
        fixed=tuple(fixed),
    )


#: The scenario option that sets each real-machine sweep parameter.
_EFFECT_OPTIONS: dict[str, str] = {
    **{n: "--" + n.replace("_", "-") for n in ("torque_limit", "slew_limit", "quantization", "delay")},
    **{f"sensor_noise_x{k}": "--sensor-noise" for k in range(1, 5)},
}


def _check_scenario_options(args: argparse.Namespace, names: list[str]) -> None:
    """Refuse a real-machine setting given both as a scenario option and swept or fixed."""
    for name in names:
        option = _EFFECT_OPTIONS.get(name)
        if option is not None and getattr(args, option.lstrip("-").replace("-", "_"), None) is not None:
            raise ConfigError(f"{name} is given twice ({option} and as a swept or fixed parameter); give it once "
                              "(--fixed NAME=VALUE sets one value for every episode)")


def _randomize_arg(value: str | None) -> float | Randomization:
    """``--randomize PCT|FILE.toml`` (``None``: off), with the option named in any error."""
    if value is None:
        return 0.0
    try:
        return _randomization(value)
    except (ConfigError, ParameterError) as exc:
        text = " ".join(str(exc).split())
        if text.startswith("randomize "):
            text = "--" + text
        raise type(exc)(text if "randomiz" in text else f"--randomize: {text}") from None


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``flexjoint sweep``; return the exit status."""
    from .cli import strict_json

    definition = definition_from_args(args)
    out = Path(args.output)
    fmt = output_format(out, args.format)
    if args.figure is not None:
        fig_path = Path(args.figure)
        if len(definition.grid) != 2 or any(a.count < 2 for a in definition.grid):
            raise ConfigError("--figure needs a 2-D grid: exactly two --grid parameters, each with COUNT >= 2")
        if fig_path.suffix.lower() not in (".png", ".svg", ".pdf"):
            raise ConfigError(f"--figure {args.figure!r}: name it .png, .svg or .pdf")
        if _same_path(fig_path, out):
            raise ConfigError("--figure and --output are the same file; give two different paths")
        if fig_path.exists() and not args.overwrite:
            raise ConfigError(f"--figure {args.figure!r} exists; pass --overwrite to replace it, "
                              "or choose another path")
        if not fig_path.parent.is_dir():
            raise ConfigError(f"--figure {args.figure!r}: directory {str(fig_path.parent)!r} does not exist")
    result = run_sweep(definition, out, scheduler=args.scheduler, chunk_size=args.chunk_size, fmt=fmt,
                       overwrite=args.overwrite, progress=not args.no_progress)
    summary = result.to_dict()
    if args.figure is not None:
        plot_sweep(result, args.figure)
        summary["figure"] = str(args.figure)
    if args.json:
        print(strict_json(summary))
    else:
        print(result.summary())
        if args.figure is not None:
            print(f"  wrote {args.figure}")
    return 0


def _same_path(a: Path, b: Path) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)

