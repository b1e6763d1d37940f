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
An episode that diverges (SPEC.md §2) has cost ``+inf``. The tuner is told a finite
value instead, the **penalty** ``P = 50 rad × n_control`` (``1e4`` rad for the default
200 control steps: a mean link error of 50 rad at every sample; applying no torque at all,
``u ≡ 0``, costs J = 809.5 rad, and pd-pd with all gains zero, whose gravity feed-forward
still acts, 2087 rad). Finite costs above ``P`` are clipped to
``P`` too, so a diverged episode is never ranked better than a finite one, and the
tuner's targets stay within ``[0, P]``. With ``R`` repeats the tuner sees the mean of
the per-repeat values ``min(J_r, P)``. The raw cost (mean of ``J_r``; ``inf`` if any
repeat diverged) is stored next to it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import positive
from ..disturbances import Disturbance
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams
from ..references import Reference
from ..simulate import MAX_SEED, SimConfig, simulate_batch
from .space import SearchSpace

__all__ = [
    "DEFAULT_PENALTY_PER_SAMPLE",
    "MAX_BUDGET",
    "MAX_REPEATS",
    "NOISE_MODES",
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
    disturbance : str or Disturbance
        Disturbance model (``"none"``, ``"uniform"``, … or a :class:`Disturbance`).
    reference : str or Reference
        Reference signal (``"step"`` as in the paper).
    config : SimConfig, optional
        Time grid and integrator.
    plant : PlantParams, optional
        Plant parameters (the paper's by default).
    penalty : float, optional
        Finite value told for a diverged episode, rad; default
        ``DEFAULT_PENALTY_PER_SAMPLE × n_control``.
    """

    def __init__(
        self,
        space: SearchSpace,
        *,
        disturbance: str | Disturbance = "none",
        reference: str | Reference = "step",
        config: SimConfig | None = None,
        plant: PlantParams | None = None,
        penalty: float | None = None,
    ) -> None:
        if not isinstance(space, SearchSpace):
            raise ConfigError(f"objective needs a SearchSpace, got {type(space).__name__}")
        self.space = space
        self.disturbance = Disturbance.from_name(disturbance)
        self.reference = Reference.from_name(reference)
        self.config = config or SimConfig()
        self.plant = plant or PlantParams()
        self.penalty = (
            DEFAULT_PENALTY_PER_SAMPLE * self.config.n_control if penalty is None
            else positive("penalty", penalty)
        )

    def to_dict(self) -> dict[str, Any]:
        """Everything that changes the costs, as JSON-safe data (stored by studies)."""
        return {
            "disturbance": self.disturbance.to_dict(),
            "reference": self.reference.to_dict(),
            "sim": self.config.to_dict(),
            "plant": self.plant.to_dict(),
            "penalty": self.penalty,
        }

    def _penalized(self, costs: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.where(np.isfinite(costs), costs, self.penalty)
        return np.minimum(out, self.penalty)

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
            parallel=False,
        )
        cost = res.cost.reshape(-1, r)
        div = res.diverged.reshape(-1, r)
        told = self._penalized(cost).mean(axis=1)
        out: list[EpisodeOutcome] = []
        for b in range(len(params_list)):
            any_div = bool(div[b].any()) or not bool(np.all(np.isfinite(cost[b])))
            raw = math.inf if any_div else float(cost[b].mean())
            out.append(EpisodeOutcome(
                cost=raw, objective=float(told[b]), diverged=any_div,
                costs=tuple(float(c) for c in cost[b]), seeds=tuple(int(s) for s in seeds_list[b]),
            ))
        return out

    def evaluate(self, params: Mapping[str, float], seeds: Sequence[int] = (0,)) -> EpisodeOutcome:
        """Evaluate one parameter set with one seed per repeat."""
        return self.evaluate_many([params], [seeds])[0]

    def __call__(self, params: Mapping[str, float], seeds: Sequence[int] = (0,)) -> float:
        """The penalized objective of one parameter set (for use with any optimizer)."""
        return self.evaluate(params, seeds).objective
