"""Tuning the arm's cascade: search spaces, the objective and an in-memory study.

* :class:`ArmSearchSpace` — a :class:`~flexjoint.tuning.SearchSpace` over per-joint gain
  names (:func:`~flexjoint.arm.control.arm_gain_names`: ``kp1_j1``, …, ``flr2_kd_u_j2``) that
  brings its own batch stability check (:meth:`ArmSearchSpace.stability_check`), which the
  default tuner ``safe-bo`` uses to run only gains whose linearized sampled-data loop is
  stable.
* :func:`arm_default_space` — every gain a controller uses on every joint, each in the
  single link's default box (``docs/tuning.md``): ``kp1, kp2 ∈ [0, 150]``,
  ``kd1, kd2 ∈ [0, 30]``, the FLR bounds in their boxes. pd-pd on two links is 8-D.
* :func:`arm_flr_space` — the FLR bounds of every joint free, the PD gains fixed (16-D for
  fuzzy-fuzzy on two links): the paper's second stage, per joint.
* :class:`ArmObjective` — the study objective for an arm (:class:`~flexjoint.tuning.Objective`
  with per-joint references; the same seed rule and penalty).
* :func:`run_arm_study` — the study loop in memory: the tuner asks (in batches when it can,
  e.g. ``de``'s generations), the episodes run in one kernel call, the tuner is told the
  penalized costs; every episode's loop is also checked with the arm's spectral-radius test
  so that :attr:`ArmStudyResult.unstable_episodes` counts the episodes that diverged or
  whose linearized loop is unstable.
* Resumable arm studies: :class:`flexjoint.tuning.Study` takes an :class:`ArmSearchSpace` and
  an :class:`~flexjoint.arm.ArmParams` plant (``flexjoint tune --plant two-link``); it builds its
  objective through :meth:`ArmSearchSpace.make_objective` and checks the stored episodes with
  :meth:`ArmSearchSpace.study_stability`, so it runs the same episodes as :func:`run_arm_study`
  and writes them to its SQLite file.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_real, check_keys
from ..controllers import ControllerSpec
from ..disturbances import Disturbance
from ..errors import ConfigError, StudyError
from ..simulate import SimConfig
from ..tuning.objective import EpisodeOutcome, Objective, check_study_seed, episode_seeds, tuner_seed
from ..tuning.space import DEFAULT_BOUNDS, STAGE1_GAINS, SearchSpace
from .control import JOINT_GAIN_FIELDS, N_JOINT_GAINS, ArmGains, arm_controller_mode, arm_gain_names
from .params import ArmParams

__all__ = [
    "ARM_SAFE_BO_HORIZON",
    "ArmObjective",
    "ArmSearchSpace",
    "ArmStudyResult",
    "arm_default_space",
    "arm_flr_space",
    "arm_parameters",
    "run_arm_study",
    "sweep_configurations",
]


def arm_parameters(controller: str, n: int) -> tuple[str, ...]:
    """The per-joint gain names ``controller`` uses on ``n`` joints, in :func:`arm_gain_names` order.

    Examples
    --------
    >>> arm_parameters("pd-pd", 2)
    ('kp1_j1', 'kd1_j1', 'kp2_j1', 'kd2_j1', 'kp1_j2', 'kd1_j2', 'kp2_j2', 'kd2_j2')
    """
    arm_controller_mode(controller)
    used = set(ControllerSpec.flat_fields(controller))
    return tuple(f"{f}_j{i + 1}" for i in range(n) for f in JOINT_GAIN_FIELDS if f in used)


def _base_name(name: str) -> str:
    """``kp1_j2`` -> ``kp1``."""
    return name.rsplit("_j", 1)[0]


def _ordered(names: Sequence[str] | Mapping[str, Any], n: int) -> list[str]:
    return [k for k in arm_gain_names(n) if k in names]


#: ``safe-bo``'s horizon on arm search spaces of more than four free parameters
#: (:attr:`ArmSearchSpace.safe_bo_horizon`).
ARM_SAFE_BO_HORIZON: int = 500
#: ``safe-bo``'s default horizon (the single link's, kept by arm spaces of at most four free parameters).
_SINGLE_LINK_SAFE_BO_HORIZON: int = 150


@dataclass(frozen=True)
class ArmSearchSpace(SearchSpace):
    """A search box over an n-joint arm's gains (per-joint names ``kp1_j1`` … ``flr2_kd_u_jn``).

    Parameters
    ----------
    controller : str
        One of :data:`~flexjoint.arm.control.ARM_CONTROLLERS`.
    bounds : mapping of str to (float, float)
        Free parameters and their boxes.
    fixed : mapping of str to float, optional
        Parameters held at a value.
    n : int
        Number of joints (default 2).

    Raises
    ------
    ConfigError
        As :class:`~flexjoint.tuning.SearchSpace`: unknown, unused, missing or doubly given
        names, bad bounds, nothing free.
    """

    n: int = 2

    def __post_init__(self) -> None:
        arm_controller_mode(self.controller)
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ConfigError(f"an arm search space needs a number of joints n >= 1, got {self.n!r}")
        object.__setattr__(self, "n", int(self.n))
        if not isinstance(self.bounds, Mapping) or not isinstance(self.fixed, Mapping):
            raise ConfigError("search space bounds and fixed values must be mappings of names")
        used = arm_parameters(self.controller, self.n)
        every = arm_gain_names(self.n)
        for where, names in (("bounds", self.bounds), ("fixed parameters", self.fixed)):
            unknown = [k for k in names if k not in every]
            if unknown:
                raise ConfigError(
                    f"unknown parameter(s) {', '.join(map(repr, unknown))} in arm search-space {where}; "
                    f"names are per-joint gain names such as {', '.join(used[:4])}"
                )
            unused = [k for k in names if k not in used]
            if unused:
                raise ConfigError(f"parameter(s) {', '.join(map(repr, unused))} are not used by controller "
                                  f"{self.controller!r}")
        both = [k for k in self.bounds if k in self.fixed]
        if both:
            raise ConfigError(f"parameter(s) {', '.join(map(repr, both))} are both free and fixed")
        missing = [k for k in used if k not in self.bounds and k not in self.fixed]
        if missing:
            raise ConfigError(f"controller {self.controller!r} needs bounds or fixed values for {', '.join(missing)}")
        if not self.bounds:
            raise ConfigError("the search space has no free parameter; leave at least one unfixed")
        bounds: dict[str, tuple[float, float]] = {}
        for k in _ordered(self.bounds, self.n):
            pair = self.bounds[k]
            if not isinstance(pair, (list, tuple, np.ndarray)) or len(pair) != 2:
                raise ConfigError(f"bounds of {k} must be a pair [lower, upper], got {pair!r}")
            lo, hi = as_real(f"lower bound of {k}", pair[0]), as_real(f"upper bound of {k}", pair[1])
            if not lo < hi:
                raise ConfigError(f"bounds of {k} must have lower < upper, got [{lo}, {hi}]; "
                                  "to hold a parameter at one value, fix it instead")
            bounds[k] = (lo, hi)
        fixed = {k: as_real(f"fixed value of {k}", self.fixed[k]) for k in _ordered(self.fixed, self.n)}
        object.__setattr__(self, "bounds", bounds)
        object.__setattr__(self, "fixed", fixed)

    @property
    def safe_bo_horizon(self) -> int:
        """Episodes over which ``safe-bo`` narrows its local search on this space (its ``horizon``).

        :data:`ARM_SAFE_BO_HORIZON` (500) for more than four free parameters, else the
        single link's 150 (its 4-D first stage; a one-link arm's pd-pd box is tuned as the
        single link's). On the two-link arm's 8-D pd-pd box the default 150 leaves two of
        five seeds about 20 % above the large-budget DE reference after 500 episodes, 500
        brings every seed within 5 % (docs/arm.md, "Tuning from the command line"). An
        explicit ``horizon`` tuner option wins; the value used is stored with the study.
        """
        return ARM_SAFE_BO_HORIZON if self.dim > 4 else _SINGLE_LINK_SAFE_BO_HORIZON

    def full(self, params: Mapping[str, float]) -> dict[str, float]:
        """Free and fixed parameters together, in :func:`arm_gain_names` order."""
        merged = {**self.fixed, **self.check_params(params)}
        return {k: merged[k] for k in _ordered(merged, self.n)}

    def spec(self, params: Mapping[str, float]) -> ArmGains:
        """The :class:`ArmGains` of a parameter set."""
        return ArmGains.from_flat(self.controller, self.full(params), self.n)

    def gains_array(self, params_list: Sequence[Mapping[str, float]]) -> NDArray[np.float64]:
        """Packed arm gains, shape ``(B, 12 n)`` (:meth:`ArmGains.to_array` layout), unused slots 0."""
        out = np.zeros((len(params_list), N_JOINT_GAINS * self.n), dtype=np.float64)
        index = {k: i for i, k in enumerate(arm_gain_names(self.n))}
        for b, params in enumerate(params_list):
            for k, v in self.full(params).items():
                out[b, index[k]] = v
        return out

    def fix(self, values: Mapping[str, float] | ControllerSpec | ArmGains) -> ArmSearchSpace:
        """A copy with ``values`` (arm gain names, or an :class:`ArmGains`) moved to the fixed parameters."""
        vals: dict[str, float]
        if isinstance(values, ArmGains):
            used = arm_parameters(self.controller, self.n)
            vals = {k: v for k, v in values.flat().items() if k in used}
        elif isinstance(values, ControllerSpec):
            raise ConfigError("an arm search space is fixed with ArmGains or per-joint names, not a ControllerSpec")
        else:
            vals = dict(values)
        check_keys("fixed parameters", vals, arm_parameters(self.controller, self.n))
        bounds = {k: b for k, b in self.bounds.items() if k not in vals}
        return ArmSearchSpace(self.controller, bounds, {**self.fixed, **vals}, n=self.n)

    def with_bounds(self, bounds: Mapping[str, tuple[float, float]]) -> ArmSearchSpace:
        """A copy with some bounds replaced (names may also be freed from :attr:`fixed`)."""
        fixed = {k: v for k, v in self.fixed.items() if k not in bounds}
        return ArmSearchSpace(self.controller, {**self.bounds, **dict(bounds)}, fixed, n=self.n)

    def to_dict(self) -> dict[str, Any]:
        """``{"controller", "n", "bounds", "fixed"}``."""
        return {"controller": self.controller, "n": self.n, **{k: v for k, v in super().to_dict().items()
                                                               if k != "controller"}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ArmSearchSpace:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        check_keys("arm search space", data, ("controller", "n", "bounds", "fixed"))
        if "controller" not in data or "bounds" not in data or "n" not in data:
            raise ConfigError("an arm search space needs 'controller', 'n' and 'bounds'")
        bounds = data["bounds"]
        if not isinstance(bounds, Mapping):
            raise ConfigError("search space 'bounds' must be a table of name = [lower, upper]")
        return cls(str(data["controller"]),
                   {str(k): tuple(v) if isinstance(v, list) else v for k, v in bounds.items()},
                   dict(data.get("fixed", {})), n=data["n"])

    @classmethod
    def from_toml(cls, path: Any, controller: str, n: int = 2) -> ArmSearchSpace:
        """Read ``[bounds] name = [lo, hi]`` and ``[fixed] name = v`` (arm gain names).

        Parameters not named keep their :func:`arm_default_space` box.
        """
        from .._validate import read_toml_file

        data = read_toml_file(path, "search-space file")
        where = f"search-space file {str(path)!r}"
        check_keys(where, data, ("bounds", "fixed"))
        bounds, fixed = data.get("bounds", {}), data.get("fixed", {})
        if not isinstance(bounds, Mapping) or not isinstance(fixed, Mapping):
            raise ConfigError(f"{where}: [bounds] and [fixed] must be tables")
        both = [k for k in bounds if k in fixed]
        if both:
            raise ConfigError(f"{where}: {', '.join(map(repr, both))} in both [bounds] and [fixed]; keep one")
        space = arm_default_space(controller, n)
        space = space.with_bounds(bounds) if bounds else space
        return space.fix(fixed) if fixed else space

    def stability_check(
        self, x: NDArray[np.float64], margin: float = 0.0, *, plant: Any = None, set_point: Any = None,
        method: str = "euler", control_period: float = 0.05, dt: float = 0.005,
        e_domain: tuple[float, float] | None = None, de_domain: tuple[float, float] | None = None,
        sweep: bool = True,
    ) -> NDArray[np.bool_]:
        """Which rows of free parameters give a stable linearized sampled-data loop (``ρ < 1 − margin``).

        The arm's fast batch check (:func:`flexjoint.arm.analysis.arm_is_stable_batch`) at
        the set point and, with ``sweep`` (the default), at the configurations
        :func:`sweep_configurations` (each relative joint angle ``q_i``, ``i ≥ 2``, through
        the circle): the arm's linearization changes with its configuration (``D(q)``
        depends on ``q_2 … q_n``), and a step's transient passes through configurations
        other than the set point. A gain set passes if every configuration's loop does.
        The tuner ``safe-bo`` calls it (with the plant, set point and time grid its study
        binds) before running any candidate.

        Parameters
        ----------
        x : ndarray, shape (B, dim)
            Free parameters in :attr:`names` order.
        margin : float
            Stability margin.
        plant : ArmParams, optional
            The arm (default: the ``two-link`` preset, which needs ``n = 2``).
        set_point : sequence of float, optional
            Joint-space set point, rad (default :func:`~flexjoint.arm.simulate.arm_default_targets`).
        method, control_period, dt, e_domain, de_domain
            The sampled-data map (``"euler"``: the simulator's) and the FLR input domains.
        """
        from ..fuzzy import DE_DOMAIN, E_DOMAIN
        from .analysis import arm_is_stable_batch
        from .simulate import arm_default_targets

        arm = ArmParams.preset("two-link") if plant is None else plant
        if not isinstance(arm, ArmParams) or arm.n != self.n:
            raise ConfigError(f"the stability check of a {self.n}-joint space needs an ArmParams of {self.n} links")
        sp = arm_default_targets(self.n) if set_point is None or np.ndim(set_point) == 0 else set_point
        rows = np.atleast_2d(np.asarray(x, dtype=np.float64))
        gains = self.gains_array([self.from_vector(r) for r in rows])
        ok = np.ones(rows.shape[0], dtype=np.bool_)
        for q in (sweep_configurations(sp) if sweep else np.atleast_2d(np.asarray(sp, dtype=np.float64))):
            todo = np.flatnonzero(ok)
            if todo.size == 0:
                break
            ok[todo] = arm_is_stable_batch(
                self.controller, gains[todo], arm, q, method, margin, control_period=control_period, dt=dt,
                e_domain=E_DOMAIN if e_domain is None else e_domain,
                de_domain=DE_DOMAIN if de_domain is None else de_domain,
            )
        return ok


    # ------------------------------------------------- study hooks (flexjoint.tuning.study)
    def make_objective(self, *, plant: Any = None, reference: Any = "step", **kwargs: Any) -> ArmObjective:
        """The study objective of this space: an :class:`ArmObjective` (``plant`` an :class:`ArmParams`).

        :class:`flexjoint.tuning.Study` builds its objective through this hook, so a study of an
        arm space simulates the arm; ``kwargs`` are the other :class:`ArmObjective` arguments.
        """
        if not isinstance(plant, ArmParams):
            raise ConfigError(
                f"a study of an arm search space needs an ArmParams plant of {self.n} links, got "
                f"{type(plant).__name__} (flexjoint tune: --plant two-link or a file with an [arm] table)"
            )
        return ArmObjective(self, plant=plant, reference=reference, **kwargs)

    def study_stability(self, gains: NDArray[np.float64], config: Mapping[str, Any]) -> NDArray[np.bool_]:
        """Per stored episode of a study, whether its linearized loop is stable.

        ``config`` is the study's stored objective settings (:meth:`ArmObjective.to_dict`):
        the arm's batch spectral-radius test (:func:`~flexjoint.arm.analysis.arm_is_stable_batch`)
        of the simulator's map at the set point of the stored references, for the stored arm
        and time grid (as :func:`run_arm_study`).
        """
        from ..references import Reference
        from .analysis import arm_is_stable_batch
        from .simulate import arm_default_targets

        rows = np.atleast_2d(np.asarray(gains, dtype=np.float64))
        if rows.shape[0] == 0:
            return np.zeros(0, dtype=np.bool_)
        arm = ArmParams.from_mapping(config["plant"]["arm"], where="the study's arm")
        refs = [Reference.from_mapping(r) for r in config["reference"]]
        sp = (tuple(r.amplitude for r in refs) if all(r.kind == "step" for r in refs)
              else arm_default_targets(arm.n))
        sim_kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in config["sim"].items()}
        cfg = SimConfig(**sim_kw)
        return np.asarray(arm_is_stable_batch(
            self.controller, rows, arm, sp, cfg.discretization, control_period=cfg.control_period, dt=cfg.dt,
            e_domain=cfg.e_domain, de_domain=cfg.de_domain,
        ), dtype=np.bool_)


#: Angles (rad) each relative joint takes in :func:`sweep_configurations`: every 45°.
SWEEP_ANGLES: tuple[float, ...] = tuple(k * math.pi / 4 for k in range(-4, 4))


def sweep_configurations(set_point: Any) -> NDArray[np.float64]:
    """The set point, then the set point with one relative angle ``q_i`` (``i ≥ 2``) at each of :data:`SWEEP_ANGLES`.

    Shape ``(1 + 8 (n − 1), n)``: the configurations of the arm's swept stability check.
    """
    sp = np.asarray(set_point, dtype=np.float64).ravel()
    rows = [sp]
    for i in range(1, sp.size):
        for a in SWEEP_ANGLES:
            q = sp.copy()
            q[i] = a
            rows.append(q)
    return np.array(rows)


def arm_default_space(
    controller: str, n: int = 2, *, fixed: Mapping[str, float] | ArmGains | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> ArmSearchSpace:
    """Every gain ``controller`` uses on ``n`` joints, each in the single link's default box.

    ``arm_default_space("pd-pd", 2)`` is the 8-D box ``kp1_ji, kp2_ji ∈ [0, 150]``,
    ``kd1_ji, kd2_ji ∈ [0, 30]``.
    """
    names = arm_parameters(controller, n)
    space = ArmSearchSpace(controller, {k: DEFAULT_BOUNDS[_base_name(k)] for k in names}, n=n)
    if bounds:
        space = space.with_bounds(bounds)
    if fixed is not None:
        space = space.fix(fixed)
    return space


def arm_flr_space(
    controller: str, gains: ArmGains | Mapping[str, float], n: int | None = None, *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> ArmSearchSpace:
    """The FLR bounds of every joint free, ``kp1, kd1, kp2, kd2`` of every joint fixed to ``gains``.

    fuzzy-fuzzy on two links: 16 free bounds (8 per joint); fuzzy-pd, pd-fuzzy: 8.
    """
    if controller not in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"):
        raise ConfigError(f"arm_flr_space needs a fuzzy variant, got {controller!r}")
    if isinstance(gains, ArmGains):
        joints = gains.n if n is None else n
        flat = gains.flat()
    else:
        flat = dict(gains)
        joints = 2 if n is None else n
    base = [f"{g}_j{i + 1}" for i in range(joints) for g in STAGE1_GAINS]
    missing = [k for k in base if k not in flat]
    if missing:
        raise ConfigError(f"stage-1 arm gains are missing {', '.join(missing)}")
    return arm_default_space(controller, joints, bounds=bounds,
                             fixed={k: as_real(f"stage-1 gain {k}", flat[k]) for k in base})


class ArmObjective(Objective):
    """The cost of parameter sets of an :class:`ArmSearchSpace` (seed rule and penalty of :class:`Objective`).

    Parameters
    ----------
    space : ArmSearchSpace
    plant : ArmParams
        The arm (``n`` links, as the space).
    disturbance : str, Disturbance or None
        ``None``: the scenario's, else none.
    reference : str, Reference or one per joint
        As for the arm's :func:`~flexjoint.simulate.simulate_batch` (``"step"``: joint 1 to
        1.0 rad, the others to 0.5 rad).
    config : SimConfig, optional
    penalty : float, optional
        Finite value told for a diverged episode, rad (default ``50 rad × n_control``).
    scenario, statistic, cvar_level
        As for :class:`~flexjoint.tuning.Objective`: real-machine effects per joint
        (``docs/arm.md``, "Real-machine effects"; plant randomization draws each repeat's arm
        from its seed), and how the repeats are scored.
    """

    def __init__(
        self, space: ArmSearchSpace, *, plant: ArmParams, disturbance: str | Disturbance | None = "none",
        reference: Any = "step", config: SimConfig | None = None, penalty: float | None = None,
        scenario: Any = None, statistic: str = "mean", cvar_level: float = 0.95,
    ) -> None:
        from .simulate import arm_references

        if not isinstance(space, ArmSearchSpace):
            raise ConfigError(f"an arm objective needs an ArmSearchSpace, got {type(space).__name__}")
        if not isinstance(plant, ArmParams) or plant.n != space.n:
            raise ConfigError(f"the objective of a {space.n}-joint space needs an ArmParams of {space.n} links")
        super().__init__(space, disturbance=disturbance, config=config, penalty=penalty, scenario=scenario,
                         statistic=statistic, cvar_level=cvar_level)
        model = self.scenario.model_plant
        if model is not None and not (isinstance(model, ArmParams) and model.n == plant.n):
            raise ConfigError(f"the controller's model of a {plant.n}-link arm must be an arm of {plant.n} links "
                              "(--model-plant two-link or a file with an [arm] table)")
        self.plant = plant  # type: ignore[assignment]
        self.reference = arm_references(reference, plant.n)  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """Everything that changes the costs, as JSON-safe data (the plant as ``{"arm": …}``)."""
        from .simulate import _reference_dict

        out: dict[str, Any] = {
            "disturbance": self.disturbance.to_dict(),
            "reference": [_reference_dict(r) for r in self.reference],  # type: ignore[attr-defined]
            "sim": self.config.to_dict(),
            "plant": {"arm": self.plant.to_dict()},
            "penalty": self.penalty,
        }
        if not self._ideal:  # as Objective.to_dict: only when they differ from the ideal machine and the mean
            out["scenario"] = self.scenario.to_dict()
        if self.statistic != "mean":
            out["statistic"] = self.statistic
            out["cvar_level"] = self.cvar_level
        return out

    @property
    def set_point(self) -> tuple[float, ...]:
        """The joint-space set point of the stability check: the step targets (else the default targets)."""
        from .simulate import arm_default_targets

        refs = self.reference
        if all(r.kind == "step" for r in refs):  # type: ignore[attr-defined]
            return tuple(r.amplitude for r in refs)  # type: ignore[attr-defined]
        return arm_default_targets(self.plant.n)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ArmStudyResult:
    """The record of an arm study (:func:`run_arm_study`).

    Attributes
    ----------
    controller, tuner : str
    seed, budget : int
    space : ArmSearchSpace
    params : tuple of dict
        Free parameters of every episode.
    cost : ndarray, shape (N,)
        Raw cost ``J`` (rad; ``inf`` where diverged).
    objective : ndarray, shape (N,)
        Penalized value the tuner was told.
    diverged, stable : ndarray of bool, shape (N,)
        Episode diverged; linearized loop stable (spectral radius of the simulator's map < 1
        at the set point).
    seeds : ndarray of int64
        First disturbance seed of every episode.
    sim_time, tuner_time : ndarray, shape (N,)
        Simulation and tuner time per episode, s.
    config : dict
        :meth:`ArmObjective.to_dict`, repeats and noise mode.
    """

    controller: str
    tuner: str
    seed: int
    budget: int
    space: ArmSearchSpace
    params: tuple[dict[str, float], ...]
    cost: NDArray[np.float64]
    objective: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    stable: NDArray[np.bool_]
    seeds: NDArray[np.int64]
    sim_time: NDArray[np.float64]
    tuner_time: NDArray[np.float64]
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def episodes(self) -> int:
        """Number of episodes run."""
        return len(self.params)

    @property
    def best_index(self) -> int | None:
        """Episode with the lowest raw cost among those that did not diverge."""
        ok = np.flatnonzero(~self.diverged & np.isfinite(self.cost))
        return None if ok.size == 0 else int(ok[np.argmin(self.cost[ok])])

    @property
    def best_cost(self) -> float:
        """Lowest raw cost (rad); ``inf`` if every episode diverged."""
        i = self.best_index
        return math.inf if i is None else float(self.cost[i])

    @property
    def best_params(self) -> dict[str, float] | None:
        """Best free and fixed parameters (arm gain names), or ``None``."""
        i = self.best_index
        return None if i is None else self.space.full(self.params[i])

    @property
    def best_gains(self) -> ArmGains | None:
        """The best parameters as :class:`ArmGains`, or ``None``."""
        i = self.best_index
        return None if i is None else self.space.spec(self.params[i])

    @property
    def best_so_far(self) -> NDArray[np.float64]:
        """Running minimum of the raw cost."""
        c = np.where(self.diverged, np.inf, self.cost)
        return np.minimum.accumulate(c) if c.size else c

    @property
    def unstable_episodes(self) -> int:
        """Episodes that diverged or whose linearized loop is unstable."""
        return int((self.diverged | ~self.stable).sum())

    def to_dict(self, history: bool = False) -> dict[str, Any]:
        """Strict-JSON-safe summary (``null`` for non-finite numbers); ``history`` adds per-episode lists."""
        def fin(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        out: dict[str, Any] = {
            "controller": self.controller, "tuner": self.tuner, "seed": self.seed, "budget": self.budget,
            "episodes": self.episodes, "best_cost": fin(self.best_cost), "best_params": self.best_params,
            "best_episode": self.best_index, "unstable_episodes": self.unstable_episodes,
            "diverged_episodes": int(self.diverged.sum()), "sim_time_s": float(self.sim_time.sum()),
            "tuner_time_s": float(self.tuner_time.sum()), "space": self.space.to_dict(), "config": self.config,
        }
        if history:
            out["history"] = {
                "params": [dict(p) for p in self.params], "cost": [fin(float(c)) for c in self.cost],
                "objective": [float(v) for v in self.objective], "diverged": [bool(v) for v in self.diverged],
                "stable": [bool(v) for v in self.stable], "seed": [int(s) for s in self.seeds],
                "best_so_far": [fin(float(c)) for c in self.best_so_far],
            }
        return out

    def summary(self) -> str:
        """A few readable lines."""
        lines = [f"arm study: {self.controller} on {self.space.n} joints ({self.space.dim}-D), tuner {self.tuner}, "
                 f"seed {self.seed} — {self.episodes}/{self.budget} episodes"]
        if self.best_index is None:
            lines.append("  no episode finished without diverging")
        else:
            lines.append(f"  best cost J = {self.best_cost:.6g} rad at episode {self.best_index}")
        lines.append(f"  unstable episodes {self.unstable_episodes} (diverged {int(self.diverged.sum())})")
        return "\n".join(lines)


def run_arm_study(
    space: ArmSearchSpace,
    *,
    plant: ArmParams | None = None,
    tuner: str = "safe-bo",
    budget: int = 150,
    seed: int = 0,
    tuner_options: Mapping[str, Any] | None = None,
    disturbance: str | Disturbance = "none",
    reference: Any = "step",
    config: SimConfig | None = None,
    repeats: int = 1,
    noise: str = "fresh",
    batch: int = 64,
) -> ArmStudyResult:
    """Tune an arm's gains with a registered tuner (``safe-bo`` by default), in memory.

    The loop of :class:`flexjoint.tuning.Study` without the study file: episode ``i`` draws
    its disturbance seeds by :func:`~flexjoint.tuning.objective.episode_seeds`, the tuner its
    seed by :func:`~flexjoint.tuning.objective.tuner_seed`; tuners that certify stability
    (``safe-bo``) are bound to the arm, the time grid and the set point of the reference.

    Parameters
    ----------
    space : ArmSearchSpace
    plant : ArmParams, optional
        The arm (default: the ``two-link`` preset).
    tuner : str
        A registered tuner (``safe-bo``, ``paper``, ``random``, ``de``, …).
    budget, seed, tuner_options, disturbance, reference, config, repeats, noise
        As for :class:`flexjoint.tuning.Study` (``reference`` per joint).
    batch : int
        Most proposals a batch-capable tuner (``de``, ``random``) evaluates per kernel call.

    Returns
    -------
    ArmStudyResult
    """
    from threadpoolctl import threadpool_limits

    from ..tuning.tuners import make_tuner
    from .analysis import arm_is_stable_batch

    arm = ArmParams.preset("two-link") if plant is None else plant
    objective = ArmObjective(space, plant=arm, disturbance=disturbance, reference=reference, config=config)
    s = check_study_seed(seed)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ConfigError(f"budget must be a positive integer, got {budget!r}")
    tun = make_tuner(tuner, space, tuner_seed(s), budget, tuner_options)
    bind = getattr(tun, "bind", None)
    cfg = objective.config
    if callable(bind):
        bind(plant=arm, config=cfg, set_point=objective.set_point)
    params: list[dict[str, float]] = []
    outs: list[EpisodeOutcome] = []
    sim_t: list[float] = []
    tun_t: list[float] = []
    try:
        with threadpool_limits(1):
            while len(params) < budget:
                t0 = time.perf_counter()
                asked = tun.ask_batch(min(batch, budget - len(params)))
                t1 = time.perf_counter()
                seeds = [episode_seeds(s, len(params) + k, repeats, noise) for k in range(len(asked))]
                got = objective.evaluate_many(asked, seeds)
                t2 = time.perf_counter()
                for p, o in zip(asked, got, strict=True):
                    a = time.perf_counter()
                    tun.tell(p, o.objective)
                    tun_t.append((t1 - t0) / len(asked) + time.perf_counter() - a)
                    sim_t.append((t2 - t1) / len(asked))
                params.extend(asked)
                outs.extend(got)
    finally:
        tun.close()
    if not params:  # pragma: no cover - budget >= 1
        raise StudyError("the study ran no episode")
    stable = arm_is_stable_batch(space.controller, space.gains_array(params), arm, objective.set_point,
                                 cfg.discretization, control_period=cfg.control_period, dt=cfg.dt,
                                 e_domain=cfg.e_domain, de_domain=cfg.de_domain)
    return ArmStudyResult(
        controller=space.controller, tuner=tuner, seed=s, budget=budget, space=space, params=tuple(params),
        cost=np.array([o.cost for o in outs]), objective=np.array([o.objective for o in outs]),
        diverged=np.array([o.diverged for o in outs], dtype=np.bool_), stable=np.asarray(stable, dtype=np.bool_),
        seeds=np.array([o.seeds[0] for o in outs], dtype=np.int64), sim_time=np.array(sim_t),
        tuner_time=np.array(tun_t),
        config={**objective.to_dict(), "repeats": int(repeats), "noise": noise, "tuner_options": dict(tun.options)},
    )
