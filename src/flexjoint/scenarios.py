"""Real-machine scenarios: actuator limits, imperfect sensors, delay, model error, plant spread.

The paper simulates an ideal machine: unlimited torque, perfect and instantaneous sensors,
and a controller that knows the plant exactly. A :class:`Scenario` adds what a real
machine has, each effect off by default (docs/scenarios.md has the full description):

* **actuator saturation** ``|u| ≤ torque_limit`` (N·m) and a **slew-rate limit**
  ``|u_n − u_{n−1}| ≤ slew_limit · Tc`` (N·m/s) on the applied torque;
* **sensor noise**: Gaussian noise of standard deviation ``sensor_noise[i]`` on each
  measured state component (rad, rad/s, rad, rad/s), from the episode's own noise stream;
  **encoder quantization** of the measured angles ``x1, x3`` to multiples of
  ``quantization`` rad (rounded to the nearest, halves up), applied after the noise;
* **input delay** of ``delay`` control periods: the torque computed at ``t_n`` is applied
  from ``t_{n+delay}``, zero torque before;
* **model mismatch**: the controller's own plant model (``model_plant``, absolute, or
  ``model_scale``, factors on the simulated plant's nominal parameters) enters every
  model term of the control law, while the plant integrates the true parameters;
* **plant randomization**: each episode's true plant drawn around the nominal one
  (:class:`Randomization`), from a stream derived from the episode seed; the controller
  keeps the nominal model.

The controller sees measured states; the cost uses the true link angle. The named tiers of
:data:`SCENARIOS` (``nominal``, ``easy``, ``medium``, ``hard`` and one effect at a time) are
defined in one place, :func:`scenario_table`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._rng import RANDOMIZE_KEY, normal, pcg64_draw, pcg64_seed_key
from ._validate import as_real, check_keys, read_toml_file
from .arm.params import ArmParams
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .kernel import EFFECT_FIELDS
from .plant import PLANT_FIELDS, PlantParams

__all__ = [
    "RANDOMIZABLE",
    "SCENARIOS",
    "Randomization",
    "Scenario",
    "check_effects",
    "draw_plants",
    "scenario_table",
]

#: Plant parameters that :meth:`Randomization.percent` spreads (``g`` stays fixed).
RANDOMIZABLE: tuple[str, ...] = ("m", "l", "I_l", "I_m", "k", "mu")
#: Distribution codes of a packed randomization row.
_FIXED, _UNIFORM, _NORMAL = 0, 1, 2
#: Redraws of a normal parameter before giving up on a positive value.
_MAX_REDRAWS = 1000
#: Encoder resolutions of the tiers: 14, 12 and 10 bits per revolution.
_ENC = {bits: 2.0 * math.pi / 2**bits for bits in (14, 12, 10)}


@dataclass(frozen=True)
class Randomization:
    """How each episode's true plant is drawn around the nominal plant.

    Parameters
    ----------
    spec : mapping of str to tuple
        Per plant parameter (:data:`flexjoint.plant.PLANT_FIELDS` names), one of
        ``("pct", p)`` (uniform in ``nominal · [1 − p/100, 1 + p/100]``), ``("uniform", lo,
        hi)`` (uniform in ``[lo, hi]``) or ``("normal", mean, std)`` (normal, redrawn until
        the value is a valid parameter). Parameters not listed keep their nominal value.

    Notes
    -----
    Episode ``b`` draws from ``Generator(PCG64(SeedSequence(seeds[b], spawn_key=(2,))))``,
    parameter by parameter in ``PLANT_FIELDS`` order (``g, m, l, I_l, I_m, k, mu``),
    skipping fixed ones: a uniform value is ``lo + (hi − lo) r`` with ``r`` the next
    ``random()`` double (as ``Generator.uniform``); a normal value is ``mean + std z`` with
    ``z`` the next ziggurat normal of the stream (:func:`flexjoint._rng.normal`).
    """

    spec: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_keys("randomization", self.spec, PLANT_FIELDS)
        clean: dict[str, tuple[Any, ...]] = {}
        for name, entry in self.spec.items():
            if not isinstance(entry, tuple) or not entry or entry[0] not in ("pct", "uniform", "normal"):
                raise ConfigError(f"randomization of {name}: give ('pct', p), ('uniform', lo, hi) or "
                                  f"('normal', mean, std), got {entry!r}")
            kind = entry[0]
            values = [as_real(f"randomization of {name}", v) for v in entry[1:]]
            if kind == "pct":
                if len(values) != 1 or not 0.0 <= values[0] < 100.0:
                    raise ParameterError(f"randomization of {name}: the percentage must lie in [0, 100), "
                                         f"got {entry[1:]}")
            elif len(values) != 2:
                raise ConfigError(f"randomization of {name}: {kind} needs two numbers, got {entry[1:]}")
            elif kind == "uniform" and not values[0] <= values[1]:
                raise ParameterError(f"randomization of {name}: uniform needs low <= high, got {values}")
            elif kind == "normal" and values[1] < 0:
                raise ParameterError(f"randomization of {name}: the standard deviation must be >= 0")
            clean[name] = (kind, *values)
        object.__setattr__(self, "spec", clean)

    @classmethod
    def percent(cls, pct: float, names: tuple[str, ...] = RANDOMIZABLE) -> Randomization:
        """Uniform ``±pct`` % on each of ``names`` (by default ``m, l, I_l, I_m, k, mu``)."""
        p = as_real("--randomize", pct)
        if not 0.0 <= p < 100.0:
            raise ParameterError(f"--randomize must lie in [0, 100) percent, got {pct}")
        return cls(dict.fromkeys(names, ("pct", p)))

    @classmethod
    def from_toml(cls, source: str | Path) -> Randomization:
        """Read a randomization file: one table per parameter.

        Each table holds ``pct = P`` (uniform ±P %), ``low``/``high`` (uniform) or
        ``mean``/``std`` (normal)::

            [m]
            pct = 20
            [k]
            low = 80.0
            high = 120.0
            [I_m]
            mean = 0.3
            std = 0.03
        """
        path = Path(source)
        data = read_toml_file(path, "randomization file", "give a percentage or a .toml path")
        where = f"randomization file {str(path)!r}"
        check_keys(where, data, PLANT_FIELDS)
        spec: dict[str, tuple[Any, ...]] = {}
        for name, table in data.items():
            if not isinstance(table, Mapping):
                raise ConfigError(f"{where}: [{name}] must be a table with pct, low/high or mean/std")
            check_keys(f"{where} [{name}]", table, ("pct", "low", "high", "mean", "std"))
            keys = set(table)
            if keys == {"pct"}:
                spec[name] = ("pct", table["pct"])
            elif keys == {"low", "high"}:
                spec[name] = ("uniform", table["low"], table["high"])
            elif keys == {"mean", "std"}:
                spec[name] = ("normal", table["mean"], table["std"])
            else:
                raise ConfigError(f"{where}: [{name}] needs exactly one of pct, low + high, mean + std")
        try:
            return cls(spec)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None

    @classmethod
    def from_name(cls, value: Any) -> Randomization | None:
        """``None``, a Randomization, a percentage, or a TOML file path (``--randomize``)."""
        if value is None or isinstance(value, Randomization):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return cls.percent(value)
        if isinstance(value, (str, Path)):
            text = str(value)
            try:
                pct = float(text)
            except ValueError:
                return cls.from_toml(text)
            return cls.percent(pct)
        raise ConfigError(f"randomization must be a percentage or a .toml path, got {type(value).__name__}")

    def packed(self, nominal: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows ``(kind, a, b)`` per plant parameter (absolute bounds) for each nominal row."""
        rows = np.zeros((nominal.shape[0], len(PLANT_FIELDS), 3))
        for i, name in enumerate(PLANT_FIELDS):
            entry = self.spec.get(name)
            if entry is None:
                continue
            if entry[0] == "pct":
                f = entry[1] / 100.0
                rows[:, i] = np.stack([np.full(nominal.shape[0], _UNIFORM), nominal[:, i] * (1.0 - f),
                                       nominal[:, i] * (1.0 + f)], axis=1)
            elif entry[0] == "uniform":
                rows[:, i] = (_UNIFORM, entry[1], entry[2])
            else:
                rows[:, i] = (_NORMAL, entry[1], entry[2])
        return rows

    def draw(self, nominal: ArrayLike, seeds: ArrayLike) -> NDArray[np.float64]:
        """The true plant of each episode: shape ``(B, 7)`` for ``B`` seeds.

        ``nominal`` is one packed plant row (7,) or one per episode (B, 7).
        """
        nom = np.atleast_2d(np.asarray(nominal, dtype=np.float64))
        sd = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
        B = sd.shape[0]
        if nom.shape[0] not in (1, B):
            raise ParameterError(f"nominal plants ({nom.shape[0]}) and seeds ({B}) differ in number")
        nom_b = np.ascontiguousarray(np.broadcast_to(nom, (B, nom.shape[1])))
        out = draw_plants(nom_b, self.packed(nom_b), sd.astype(np.uint64))
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise ParameterError(f"randomization found no valid plant for seed {int(sd[b])} within "
                                 f"{_MAX_REDRAWS} redraws; narrow the distribution")
        _check_plants(out, "a randomized plant")
        return out

    def to_dict(self) -> dict[str, list[Any]]:
        """``{name: [kind, values…]}``."""
        return {k: list(v) for k, v in self.spec.items()}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def draw_plants(
    nominal: NDArray[np.float64], rows: NDArray[np.float64], seeds: NDArray[np.uint64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Draw each episode's plant (see :class:`Randomization`); NaN rows where no draw was valid."""
    B, Q = nominal.shape
    out = nominal.copy()
    for b in range(B):
        sh, sl, ih, il = pcg64_seed_key(seeds[b], np.uint64(RANDOMIZE_KEY), True)
        for i in range(Q):
            kind = int(rows[b, i, 0])
            lo = rows[b, i, 1]
            hi = rows[b, i, 2]
            if kind == _UNIFORM:
                sh, sl, r = pcg64_draw(sh, sl, ih, il)
                out[b, i] = lo + (hi - lo) * r
            elif kind == _NORMAL:
                ok = False
                for _ in range(_MAX_REDRAWS):
                    sh, sl, z = normal(sh, sl, ih, il)
                    v = lo + hi * z
                    # g (index 0) and mu (6) may be zero; every other parameter must be > 0.
                    if v > 0.0 or (v == 0.0 and (i == 0 or i == Q - 1)):
                        ok = True
                        break
                out[b, i] = v if ok else math.nan
    return out


def _check_plants(rows: NDArray[np.float64], what: str) -> None:
    for i, name in enumerate(PLANT_FIELDS):
        col = rows[:, i]
        allow_zero = name in ("g", "mu")
        if not np.all(np.isfinite(col)) or np.any(col < 0) or (not allow_zero and np.any(col == 0)):
            raise ParameterError(f"{what} has a non-physical {name}; narrow the distribution")


def _noise(value: Any) -> tuple[float, float, float, float]:
    if value is None:
        return (0.0, 0.0, 0.0, 0.0)
    vals = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if vals is None or len(vals) != 4:
        raise ConfigError(f"--sensor-noise takes four standard deviations S1 S2 S3 S4, got {value!r}")
    out = tuple(as_real("--sensor-noise", v) for v in vals)
    if any(v < 0 for v in out):
        raise ParameterError(f"--sensor-noise standard deviations must be >= 0, got {list(out)}")
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class Scenario:
    """Real-machine effects of a batch of episodes (all off by default).

    Parameters
    ----------
    name : str
        Label (a preset's name, or ``"custom"``).
    torque_limit : float
        Saturation of the applied torque ``|u| ≤ torque_limit``, N·m (``inf``: none).
    slew_limit : float
        Slew-rate limit of the applied torque, N·m/s (``inf``: none).
    sensor_noise : (float, float, float, float)
        Standard deviations of the noise on the measured ``x1, x2, x3, x4`` (rad, rad/s,
        rad, rad/s).
    quantization : float
        Encoder resolution of the measured angles ``x1, x3``, rad (0: none).
    delay : int
        Input delay, control periods (0: none).
    model_plant : PlantParams or ArmParams, optional
        The controller's plant model; ``None``: the simulated plant's nominal parameters.
        An n-link arm takes an :class:`~flexjoint.arm.ArmParams` of ``n`` links (see
        ``docs/arm.md``, "Real-machine effects").
    model_scale : mapping of str to float, optional
        Factors on the nominal parameters giving the controller's model (used when
        ``model_plant`` is ``None``).
    randomize : Randomization, optional
        Per-episode spread of the true plant around the nominal one.
    disturbance : Disturbance, optional
        The disturbance a tier brings along; used when the caller gives none.
    """

    name: str = "custom"
    torque_limit: float = math.inf
    slew_limit: float = math.inf
    sensor_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    quantization: float = 0.0
    delay: int = 0
    model_plant: PlantParams | ArmParams | None = None
    model_scale: Mapping[str, float] | None = None
    randomize: Randomization | None = None
    disturbance: Disturbance | None = None

    def __post_init__(self) -> None:
        for opt, attr in (("--torque-limit", "torque_limit"), ("--slew-limit", "slew_limit")):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or math.isnan(v) or v <= 0:
                raise ParameterError(f"{opt} must be a positive number of N·m{'/s' if 'slew' in attr else ''}, "
                                     f"got {v!r}")
            object.__setattr__(self, attr, float(v))
        object.__setattr__(self, "sensor_noise", _noise(self.sensor_noise))
        q = as_real("--quantization", self.quantization)
        if q < 0:
            raise ParameterError(f"--quantization must be >= 0 rad, got {q}")
        object.__setattr__(self, "quantization", q)
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
            raise ParameterError(f"--delay must be a whole number of control periods >= 0, got {self.delay!r}")
        object.__setattr__(self, "delay", int(self.delay))
        if self.model_plant is not None and not isinstance(self.model_plant, (PlantParams, ArmParams)):
            raise ConfigError(f"model_plant must be PlantParams (or ArmParams for an arm), "
                              f"got {type(self.model_plant).__name__}")
        if self.model_scale is not None:
            check_keys("model_scale", self.model_scale, PLANT_FIELDS)
            scale = {k: as_real(f"model_scale {k}", v) for k, v in self.model_scale.items()}
            if any(v <= 0 for v in scale.values()):
                raise ParameterError("model_scale factors must be positive")
            object.__setattr__(self, "model_scale", scale)
        if self.randomize is not None and not isinstance(self.randomize, Randomization):
            object.__setattr__(self, "randomize", Randomization.from_name(self.randomize))

    @classmethod
    def preset(cls, name: str) -> Scenario:
        """A named scenario of :data:`SCENARIOS`."""
        table = scenario_table()
        if name not in table:
            raise ConfigError(f"unknown scenario {name!r}; choose one of {', '.join(table)}")
        return table[name]

    @classmethod
    def from_name(cls, value: Any) -> Scenario:
        """``None`` (the ideal machine), a Scenario or a preset name."""
        if value is None:
            return IDEAL
        if isinstance(value, Scenario):
            return value
        if isinstance(value, str):
            return cls.preset(value)
        raise ConfigError(f"scenario must be a name or a Scenario, got {type(value).__name__}")

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated); the name becomes ``custom`` unless given."""
        fields = {f: getattr(self, f) for f in self.__dataclass_fields__}
        fields.update(changes)
        if "name" not in changes and changes:
            fields["name"] = "custom" if self.name == "nominal" else f"{self.name}+custom"
        return Scenario(**fields)

    @property
    def is_ideal(self) -> bool:
        """Whether every effect is off (the paper's machine)."""
        return (self.torque_limit == math.inf and self.slew_limit == math.inf and not any(self.sensor_noise)
                and self.quantization == 0.0 and self.delay == 0 and self.model_plant is None
                and not self.model_scale and self.randomize is None)

    def effects_row(self) -> NDArray[np.float64]:
        """The kernel's packed ``effects`` row (:func:`flexjoint.kernel.effect_names`)."""
        values = {"torque_limit": self.torque_limit, "slew_limit": self.slew_limit,
                  "quantization": self.quantization, "delay": float(self.delay)}
        return np.array([values[n] for n in EFFECT_FIELDS] + list(self.sensor_noise), dtype=np.float64)

    def pack(
        self, plants: NDArray[np.float64], seeds: NDArray[np.int64], config: Any,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(true plants, controller models, effects)`` for the kernel.

        ``plants`` are the nominal packed plants (1 or B rows), ``seeds`` the B episode seeds.
        """
        if self.delay >= config.n_control:
            raise ParameterError(f"--delay {self.delay} is not shorter than the episode "
                                 f"({config.n_control} control periods)")
        if isinstance(self.model_plant, ArmParams):
            raise ConfigError("model_plant is an ArmParams, but the simulated plant is the single link; "
                              "give a PlantParams model")
        if self.model_plant is not None:
            model = self.model_plant.to_array()[None, :]
        elif self.model_scale:
            factors = np.array([self.model_scale.get(n, 1.0) for n in PLANT_FIELDS])
            model = plants * factors
            _check_plants(model, "the controller's model")
        else:
            model = plants
        true = plants if self.randomize is None else self.randomize.draw(plants, seeds)
        return true, model, self.effects_row()[None, :]

    def to_dict(self) -> dict[str, Any]:
        """A strict-JSON-safe description (``null`` for an absent limit)."""
        def lim(v: float) -> float | None:
            return None if v == math.inf else v
        return {
            "name": self.name,
            "torque_limit": lim(self.torque_limit),
            "slew_limit": lim(self.slew_limit),
            "sensor_noise": list(self.sensor_noise),
            "quantization": self.quantization,
            "delay": self.delay,
            "model_plant": None if self.model_plant is None else self.model_plant.to_dict(),
            "model_scale": None if not self.model_scale else dict(self.model_scale),
            "randomize": None if self.randomize is None else self.randomize.to_dict(),
            "disturbance": None if self.disturbance is None else self.disturbance.to_dict(),
        }


def check_effects(effects: ArrayLike, n_state: int, n_control: int) -> NDArray[np.float64]:
    """Per-episode ``effects`` rows (:func:`flexjoint.kernel.effect_names` order), validated.

    Parameters
    ----------
    effects : array_like, shape (4 + n_state,) or (B, 4 + n_state)
        ``torque_limit`` (N·m, > 0, ``inf``: none), ``slew_limit`` (N·m/s, > 0, ``inf``:
        none), ``quantization`` (rad, >= 0), ``delay`` (whole control periods, >= 0, below
        ``n_control``), then one sensor-noise standard deviation per state component (>= 0).
    n_state : int
        State components of the plant.
    n_control : int
        Control steps per episode.

    Returns
    -------
    ndarray, shape (B, 4 + n_state)
        A float64 copy (``B = 1`` for one row).

    Raises
    ------
    ParameterError
        A wrong shape or a value out of range, naming the setting and the episode.
    """
    from .kernel import effect_names

    names = effect_names(tuple(f"x{k + 1}" for k in range(n_state)))
    try:
        rows = np.array(effects, dtype=np.float64, ndmin=2)
    except (TypeError, ValueError):
        raise ParameterError(f"effects must be an array of numbers ({', '.join(names)})") from None
    if rows.ndim != 2 or rows.shape[1] != len(names) or rows.shape[0] == 0:
        raise ParameterError(f"effects must have shape ({len(names)},) or (B, {len(names)}) "
                             f"({', '.join(names)}), got {np.shape(effects)}")
    nf = len(EFFECT_FIELDS)
    col = dict(zip(names, rows.T, strict=True))
    bad: list[tuple[str, NDArray[np.bool_], str]] = [
        ("torque_limit", ~(col["torque_limit"] > 0), "> 0 N·m (inf: none)"),
        ("slew_limit", ~(col["slew_limit"] > 0), "> 0 N·m/s (inf: none)"),
        ("quantization", ~(np.isfinite(col["quantization"]) & (col["quantization"] >= 0)), "a finite >= 0 rad"),
        ("delay", ~((col["delay"] >= 0) & (col["delay"] < n_control) & (col["delay"] == np.floor(col["delay"]))),
         f"a whole number of control periods in 0 … {n_control - 1} (shorter than the episode)"),
    ]
    noise = rows[:, nf:]
    bad += [(n, ~(np.isfinite(noise[:, k]) & (noise[:, k] >= 0)), "a finite standard deviation >= 0")
            for k, n in enumerate(names[nf:])]
    for name, mask, need in bad:
        if mask.any():
            b = int(np.flatnonzero(mask)[0])
            raise ParameterError(f"effects: {name} must be {need}, got {float(rows[b, names.index(name)])!r} "
                                 f"(episode {b})")
    return rows


#: The ideal machine (every effect off).
IDEAL = Scenario(name="nominal")


def scenario_table() -> dict[str, Scenario]:
    """The named scenarios, in :data:`SCENARIOS` order (the one place their values live).

    ``easy``, ``medium`` and ``hard`` rise together in plant spread (±10/20/30 % on
    ``m, l, I_l, I_m, k, mu``), sensor noise (1/2/5 mrad on the angles, 10/20/50 mrad/s on
    the velocities), encoder resolution (14/12/10 bits per revolution) and torque limit
    (100/50/30 N·m), all with the paper's uniform ±10 rad/s² disturbance. They carry no
    input delay: the smallest delay the loop can have, one 50 ms control period,
    destabilizes every controller of the paper tuned on the ideal machine, so a tier with it
    would only repeat the ``delay`` scenario. The single-effect scenarios isolate one
    effect each, without disturbance: ``torque-limit`` (50 N·m), ``noise`` (the ``medium``
    noise and encoder), ``delay`` (one control period), ``mismatch`` (a controller model
    with the link mass and motor inertia 20 % high, the link inertia and stiffness 20 %
    low) and ``randomized`` (±20 % plant spread). docs/scenarios.md tabulates every value.
    """
    uniform = Disturbance("uniform")
    noise = {"easy": (1e-3, 1e-2, 1e-3, 1e-2), "medium": (2e-3, 2e-2, 2e-3, 2e-2),
             "hard": (5e-3, 5e-2, 5e-3, 5e-2)}
    limit = {"easy": 100.0, "medium": 50.0, "hard": 30.0}
    mismatch = {"m": 1.2, "I_l": 0.8, "I_m": 1.2, "k": 0.8}
    return {
        "nominal": IDEAL,
        "uniform": Scenario(name="uniform", disturbance=uniform),
        "easy": Scenario(name="easy", randomize=Randomization.percent(10), sensor_noise=noise["easy"],
                         quantization=_ENC[14], torque_limit=limit["easy"], disturbance=uniform),
        "medium": Scenario(name="medium", randomize=Randomization.percent(20), sensor_noise=noise["medium"],
                           quantization=_ENC[12], torque_limit=limit["medium"], disturbance=uniform),
        "hard": Scenario(name="hard", randomize=Randomization.percent(30), sensor_noise=noise["hard"],
                         quantization=_ENC[10], torque_limit=limit["hard"], disturbance=uniform),
        "torque-limit": Scenario(name="torque-limit", torque_limit=limit["medium"]),
        "noise": Scenario(name="noise", sensor_noise=noise["medium"], quantization=_ENC[12]),
        "delay": Scenario(name="delay", delay=1),
        "mismatch": Scenario(name="mismatch", model_scale=mismatch),
        "randomized": Scenario(name="randomized", randomize=Randomization.percent(20)),
    }


#: Names of the preset scenarios.
SCENARIOS: tuple[str, ...] = tuple(scenario_table())
