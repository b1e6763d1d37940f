"""The tuning objective: cost ``J`` of one episode (or the mean of ``R``) for a parameter set.

The objective knows nothing of storage, progress or how seeds are chosen: it is given
the free parameters and the disturbance seeds and returns an :class:`EpisodeOutcome`.
The study derives the seeds (:func:`episode_seeds`).

Seed rule
---------
Every number a study draws comes from its integer study seed ``s`` through
:class:`numpy.random.SeedSequence` with disjoint spawn keys:

* disturbance seeds of episode ``i`` (``noise="fresh"``, the default)::

      SeedSequence(s, spawn_key=(0, i)).generate_state(R, dtype=uint64) >> 1

  one 63-bit seed per repeat ``r = 0 … R-1``; episode ``i`` repeat ``r`` is simulated
  with ``numpy.random.default_rng(seed)`` (see :mod:`flexjoint.disturbances`);
* ``noise="common"`` (common random numbers): every episode uses episode 0's seeds;
* the tuner's seed (an unsigned 32-bit integer, as bayes_opt and Optuna want)::

      SeedSequence(s, spawn_key=(1,)).generate_state(1, dtype=uint32)[0]

Penalty
-------
An episode that diverges (docs/method.md §2) has cost ``+inf``. The tuner is told a finite
value instead, the **penalty** ``P = 50 rad × n_control`` (``1e4`` rad for the default
200 control steps: a mean link error of 50 rad at every sample; applying no torque at all,
``u ≡ 0``, costs J = 809.5 rad, and pd-pd with all gains zero, whose gravity feed-forward
still acts, 2087 rad). Finite costs above ``P`` are clipped to
``P`` too, so a diverged episode is never ranked better than a finite one, and the
tuner's targets stay within ``[0, P]``. With ``R`` repeats the tuner sees the mean of
the per-repeat values ``min(J_r, P)``. The raw cost (mean of ``J_r``; ``inf`` if any
repeat diverged) is stored next to it.

Robust objective
----------------
With a real-machine ``scenario`` (:class:`flexjoint.scenarios.Scenario`) every repeat
simulates that machine; with plant randomization each repeat's true plant is drawn from
its seed, so ``R`` repeats score a gain set over an ensemble of ``R`` plants (and sensor
noise, and disturbances). With ``noise="common"`` every candidate sees the same ``R``
seeds, hence the same plants and noise (common random numbers): the tuner compares gain
sets, not luck. ``statistic="cvar"`` scores the conditional value at risk of the
per-repeat values at ``cvar_level`` (the mean of the worst ``1 - level`` of them,
:func:`flexjoint.robustness.cvar`) instead of their mean; the raw cost is then the CVaR
of the raw costs (``inf`` if any repeat diverged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_real, positive
from ..disturbances import Disturbance
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams
from ..references import Reference
from ..robustness import CVAR_LEVEL, cvar
from ..simulate import MAX_SEED, SimConfig, simulate_batch
from .space import SearchSpace

__all__ = [
    "DEFAULT_PENALTY_PER_SAMPLE",
    "MAX_BUDGET",
    "MAX_REPEATS",
    "NOISE_MODES",
    "STATISTICS",
    "EpisodeOutcome",
    "Objective",
    "check_study_seed",
    "episode_seeds",
    "tuner_seed",
]

#: Penalty per control sample, rad: ``P = DEFAULT_PENALTY_PER_SAMPLE × n_control``.
DEFAULT_PENALTY_PER_SAMPLE = 50.0

#: How episodes draw their disturbance seeds.
NOISE_MODES: tuple[str, ...] = ("fresh", "common")
#: How the repeats of one parameter set are combined into the objective.
STATISTICS: tuple[str, ...] = ("mean", "cvar")


#: Largest study budget (episodes) and repeats per parameter set accepted. Far above any
#: practical study (10**7 episodes take hours), low enough to refuse typos such as
#: ``--budget 1e20`` with a clear message instead of an overflow deep in SQLite or NumPy.
MAX_BUDGET = 10**7
MAX_REPEATS = 10**4


def check_study_seed(seed: Any) -> int:
    """Return ``seed`` as an int in ``[0, 2**63 - 1]`` or raise :class:`ParameterError`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"study seed must be an integer, got {seed!r}")
    s = int(seed)
    if not 0 <= s <= MAX_SEED:
        raise ParameterError(f"study seed must lie in [0, 2**63 - 1], got {s}")
    return s


def episode_seeds(study_seed: int, episode: int, repeats: int = 1, noise: str = "fresh") -> list[int]:
    """Disturbance seeds of episode ``episode``, one per repeat (see the module's seed rule).

    Examples
    --------
    >>> episode_seeds(0, 3) == episode_seeds(0, 3)
    True
    >>> episode_seeds(0, 3, noise="common") == episode_seeds(0, 0)
    True
    """
    s = check_study_seed(study_seed)
    if noise not in NOISE_MODES:
        raise ConfigError(f"unknown noise mode {noise!r}; choose one of {', '.join(NOISE_MODES)}")
    if isinstance(episode, bool) or not isinstance(episode, (int, np.integer)) or episode < 0:
        raise ParameterError(f"episode index must be a non-negative integer, got {episode!r}")
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise ParameterError(f"repeats must be a positive integer, got {repeats!r}")
    index = 0 if noise == "common" else int(episode)
    state = np.random.SeedSequence(s, spawn_key=(0, index)).generate_state(int(repeats), dtype=np.uint64)
    return [int(v) for v in (state >> np.uint64(1))]


def tuner_seed(study_seed: int) -> int:
    """The tuner's 32-bit seed derived from the study seed (see the module's seed rule)."""
    s = check_study_seed(study_seed)
    return int(np.random.SeedSequence(s, spawn_key=(1,)).generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class EpisodeOutcome:
    """Result of evaluating one parameter set.

    Attributes
    ----------
    cost : float
        Raw cost ``J`` (rad), the mean over repeats; ``inf`` if any repeat diverged.
    objective : float
        The finite, penalized value a tuner minimizes (see the module notes).
    diverged : bool
        Whether any repeat diverged.
    costs : tuple of float
        Raw cost of every repeat (``inf`` where diverged).
    seeds : tuple of int
        Disturbance seed of every repeat.
    """

    cost: float
    objective: float
    diverged: bool
    costs: tuple[float, ...]
    seeds: tuple[int, ...]


class Objective:
    """Cost of parameter sets of one search space.

    Parameters
    ----------
    space : SearchSpace
        Controller and fixed gains; the free parameters are given per call.
    disturbance : str, Disturbance or None
        Disturbance model (``"none"``, ``"uniform"``, … or a :class:`Disturbance`);
        ``None`` (default): the scenario's (a tier brings the paper's uniform
        disturbance), else ``"none"``.
    reference : str or Reference
        Reference signal (``"step"`` as in the paper).
    config : SimConfig, optional
        Time grid and integrator.
    plant : PlantParams, optional
        Plant parameters (the paper's by default): the nominal plant a scenario's
        randomization draws around.
    penalty : float, optional
        Finite value told for a diverged episode, rad; default
        ``DEFAULT_PENALTY_PER_SAMPLE × n_control``.
    scenario : Scenario or str, optional
        Real-machine effects of every episode (:mod:`flexjoint.scenarios`); ``None``:
        the ideal machine.
    statistic : {"mean", "cvar"}
        How the repeats of a parameter set are combined (see the module's notes).
    cvar_level : float
        Level of the CVaR statistic, in ``[0, 1)`` (default 0.95).
    """

    def __init__(
        self,
        space: SearchSpace,
        *,
        disturbance: str | Disturbance | None = None,
        reference: str | Reference = "step",
        config: SimConfig | None = None,
        plant: PlantParams | None = None,
        penalty: float | None = None,
        scenario: Any = None,
        statistic: str = "mean",
        cvar_level: float = CVAR_LEVEL,
    ) -> None:
        from ..scenarios import Scenario

        if not isinstance(space, SearchSpace):
            raise ConfigError(f"objective needs a SearchSpace, got {type(space).__name__}")
        self.space = space
        self.scenario = Scenario.from_name(scenario)
        if disturbance is None:
            disturbance = self.scenario.disturbance if self.scenario.disturbance is not None else "none"
        self.disturbance = Disturbance.from_name(disturbance)
        self.reference = Reference.from_name(reference)
        self.config = config or SimConfig()
        self.plant = plant or PlantParams()
        self.penalty = (
            DEFAULT_PENALTY_PER_SAMPLE * self.config.n_control if penalty is None
            else positive("penalty", penalty)
        )
        if statistic not in STATISTICS:
            raise ConfigError(f"unknown statistic {statistic!r}; choose one of {', '.join(STATISTICS)}")
        self.statistic = statistic
        level = as_real("cvar_level (--cvar-level)", cvar_level)
        if not 0.0 <= level < 1.0:
            raise ParameterError(f"cvar_level (--cvar-level) must lie in [0, 1), got {level!r}")
        self.cvar_level = level
        if self.scenario.delay >= self.config.n_control:
            raise ParameterError(f"--delay {self.scenario.delay} is not shorter than the episode "
                                 f"({self.config.n_control} control periods)")

    @property
    def set_point(self) -> float | tuple[float, ...]:
        """The set point a stability check linearizes at: the step's amplitude (else 1 rad).

        An arm's objective gives one angle per joint (:class:`flexjoint.arm.tuning.ArmObjective`).
        """
        ref = self.reference
        return float(ref.amplitude) if ref.kind == "step" else 1.0

    @property
    def robust(self) -> bool:
        """Whether episodes run a real-machine scenario or a statistic other than the mean."""
        return not (self._ideal and self.statistic == "mean")

    @property
    def _ideal(self) -> bool:
        return bool(self.scenario.is_ideal and self.scenario.disturbance is None)

    def to_dict(self) -> dict[str, Any]:
        """Everything that changes the costs, as JSON-safe data (stored by studies).

        ``scenario`` and ``statistic`` appear only when they differ from the ideal machine
        and the mean, so that studies made before they existed resume unchanged.
        """
        out: dict[str, Any] = {
            "disturbance": self.disturbance.to_dict(),
            "reference": self.reference.to_dict(),
            "sim": self.config.to_dict(),
            "plant": self.plant.to_dict(),
            "penalty": self.penalty,
        }
        if not self._ideal:
            out["scenario"] = self.scenario.to_dict()
        if self.statistic != "mean":
            out["statistic"] = self.statistic
            out["cvar_level"] = self.cvar_level
        return out

    def _penalized(self, costs: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.where(np.isfinite(costs), costs, self.penalty)
        return np.minimum(out, self.penalty)

    def _combine(self, values: NDArray[np.float64]) -> float:
        if self.statistic == "mean":
            return float(values.mean())
        return cvar(values, self.cvar_level)

    def evaluate_many(
        self, params_list: Sequence[Mapping[str, float]], seeds_list: Sequence[Sequence[int]]
    ) -> list[EpisodeOutcome]:
        """Evaluate ``B`` parameter sets, each with its own ``R`` seeds, in one kernel call."""
        if len(params_list) != len(seeds_list):
            raise ConfigError("give one seed list per parameter set")
        if not params_list:
            return []
        reps = {len(s) for s in seeds_list}
        if len(reps) != 1 or 0 in reps:
            raise ConfigError("every parameter set needs the same, positive number of seeds")
        r = reps.pop()
        gains = np.repeat(self.space.gains_array(params_list), r, axis=0)
        seeds = np.array([int(v) for s in seeds_list for v in s], dtype=np.int64)
        res = simulate_batch(
            self.space.controller, gains, plant=self.plant, seeds=seeds,
            reference=self.reference, disturbance=self.disturbance, config=self.config,
            parallel=False, scenario=self.scenario,
        )
        cost = res.cost.reshape(-1, r)
        div = res.diverged.reshape(-1, r)
        told = self._penalized(cost)
        out: list[EpisodeOutcome] = []
        for b in range(len(params_list)):
            any_div = bool(div[b].any()) or not bool(np.all(np.isfinite(cost[b])))
            raw = math.inf if any_div else self._combine(cost[b])
            out.append(EpisodeOutcome(
                cost=raw, objective=self._combine(told[b]), diverged=any_div,
                costs=tuple(float(c) for c in cost[b]), seeds=tuple(int(s) for s in seeds_list[b]),
            ))
        return out

    def evaluate(self, params: Mapping[str, float], seeds: Sequence[int] = (0,)) -> EpisodeOutcome:
        """Evaluate one parameter set with one seed per repeat."""
        return self.evaluate_many([params], [seeds])[0]

    def __call__(self, params: Mapping[str, float], seeds: Sequence[int] = (0,)) -> float:
        """The penalized objective of one parameter set (for use with any optimizer)."""
        return self.evaluate(params, seeds).objective
