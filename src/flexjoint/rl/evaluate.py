"""Score a policy as the controllers are scored: the paper's cost ``J`` over seeded episodes.

:func:`evaluate_policy` runs ``B`` episodes of one scenario at once in the native vector
environment (one compiled call per control step for all of them, the policy evaluated on
the whole batch), and returns a :class:`PolicyEvaluation`: per-episode cost
``J = Σ_{n=0}^{N-1} |e1(t_n)|`` (``+inf`` when the episode diverged, as
:func:`flexjoint.simulate_batch` reports it), divergence and peak torque, with the
summary statistics. :meth:`PolicyEvaluation.from_batch` summarizes a
:func:`~flexjoint.simulate_batch` result the same way, so a learned policy and a
controller are compared on the same episodes (same seeds, same disturbance draws).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import positive
from ..env import _check_seed, resolve_u_max
from ..errors import ConfigError, ParameterError
from ..simulate import BatchResult, SimConfig
from ..vector_env import FlexibleJointVectorEnv
from .policy import MLPPolicy, load_policy

__all__ = ["CVAR_LEVEL", "PolicyEvaluation", "evaluate_learned", "evaluate_policy"]

#: Tail fraction of the CVaR statistic (the mean of the worst 5 % of the costs).
CVAR_LEVEL = 0.05


def _clean(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class PolicyEvaluation:
    """Per-episode results of one scenario, and their summary.

    Attributes
    ----------
    cost : ndarray, shape (B,)
        ``J`` of each episode (rad); ``+inf`` if it diverged.
    diverged : ndarray of bool, shape (B,)
    peak_torque : ndarray, shape (B,)
        ``max_n |u_n|`` over the episode's control steps (N·m), the diverging step included.
    seeds : ndarray of int, shape (B,)
        The episodes' seeds.
    scenario : mapping
        What was run (reference, disturbance, plant, …), JSON-serializable.

    Notes
    -----
    The statistics are taken over the episodes that did not diverge (``failure_rate``
    counts the others): ``mean_cost``, ``worst_cost`` (the largest ``J``) and
    ``cvar95_cost``, the mean of the ``ceil(0.05 n)`` largest of those ``n`` costs. They
    are ``None`` in :meth:`to_dict` (NaN as attributes) when every episode diverged.
    """

    cost: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    peak_torque: NDArray[np.float64]
    seeds: NDArray[np.int64]
    scenario: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_batch(cls, result: BatchResult, scenario: Mapping[str, Any] | None = None) -> PolicyEvaluation:
        """Summarize a :func:`flexjoint.simulate_batch` result (run with ``record=True``)."""
        if result.signals is None:
            raise ConfigError("the batch was not recorded; call simulate_batch(..., record=True)")
        u = result.signals[:, :, 4]
        done = np.arange(u.shape[1])[None, :] < result.n_control_done[:, None]
        peak = np.where(done, np.abs(u), 0.0).max(axis=1)
        return cls(cost=result.cost.copy(), diverged=result.diverged.copy(), peak_torque=peak,
                   seeds=result.seeds.copy(), scenario=dict(scenario or {}))

    @property
    def episodes(self) -> int:
        """Number of episodes ``B``."""
        return int(self.cost.shape[0])

    @property
    def failure_rate(self) -> float:
        """Fraction of the episodes that diverged."""
        return float(np.mean(self.diverged)) if self.episodes else math.nan

    def _finite(self) -> NDArray[np.float64]:
        return np.sort(self.cost[~self.diverged])

    @property
    def mean_cost(self) -> float:
        """Mean ``J`` of the episodes that did not diverge (rad)."""
        c = self._finite()
        return float(c.mean()) if c.size else math.nan

    @property
    def worst_cost(self) -> float:
        """Largest ``J`` of the episodes that did not diverge (rad)."""
        c = self._finite()
        return float(c[-1]) if c.size else math.nan

    @property
    def cvar95_cost(self) -> float:
        """Mean of the worst 5 % (at least one) of the non-diverged ``J`` (rad)."""
        c = self._finite()
        if not c.size:
            return math.nan
        k = max(1, math.ceil(CVAR_LEVEL * c.size))
        return float(c[-k:].mean())

    @property
    def max_peak_torque(self) -> float:
        """Largest peak torque over all episodes (N·m)."""
        return float(self.peak_torque.max()) if self.episodes else math.nan

    def to_dict(self) -> dict[str, Any]:
        """Summary as a strict-JSON-safe dictionary (non-finite values become ``None``)."""
        return {
            "scenario": dict(self.scenario), "episodes": self.episodes,
            "mean_cost": _clean(self.mean_cost), "cvar95_cost": _clean(self.cvar95_cost),
            "worst_cost": _clean(self.worst_cost), "failure_rate": _clean(self.failure_rate),
            "peak_torque": _clean(self.max_peak_torque),
        }

    def summary(self) -> str:
        """One readable line."""
        def fmt(v: float) -> str:
            return "n/a" if not math.isfinite(v) else f"{v:.4g}"
        return (f"{self.episodes} episodes: mean J {fmt(self.mean_cost)} rad, CVaR95 {fmt(self.cvar95_cost)}, "
                f"worst {fmt(self.worst_cost)}, failures {100 * self.failure_rate:.1f} %, "
                f"peak |u| {fmt(self.max_peak_torque)} N·m")


def _scenario_dict(venv: FlexibleJointVectorEnv) -> dict[str, Any]:
    tpl = venv.templates[0]
    same = all(t == tpl for t in venv.templates)
    out: dict[str, Any] = {"reference": tpl.reference.to_dict(), "disturbance": tpl.disturbance.to_dict()}
    out["plant"] = tpl.plant.to_dict() if same else "per episode"
    if tpl.spread is not None:
        out["randomize_pct"] = [100.0 * s for s in tpl.spread]
    out["integrator"] = venv.settings.config.integrator
    if venv.torque_limit is not None:
        out["torque_limit"] = venv.torque_limit
    return out


def evaluate_policy(
    policy: Callable[[NDArray[Any]], ArrayLike],
    *,
    seeds: Iterable[int] = range(100),
    reference: Any = "step",
    disturbance: Any = "none",
    plant: Any = None,
    x0: ArrayLike | None = None,
    randomize: float | Mapping[str, float] | None = None,
    integrator: str = "euler",
    u_max: float | None = None,
    torque_limit: float | None = None,
    duration: float = SimConfig().duration,
    dtype: Any = "float32",
) -> PolicyEvaluation:
    """Run one episode per seed of a scenario with ``policy`` and score it with ``J``.

    Parameters
    ----------
    policy : callable
        Maps observations of shape ``(B, 6)`` to normalized torques of shape ``(B, 1)``
        or ``(B,)`` (an :class:`~flexjoint.rl.MLPPolicy`, or any batch function).
    seeds : iterable of int
        One episode per seed (its disturbance and plant draws), as
        :func:`flexjoint.simulate_batch`'s ``seeds``. Default 0 … 99.
    reference, disturbance, plant, x0, randomize, integrator, duration, dtype
        The scenario, as the environment's keywords (``plant`` and ``reference`` may be
        one per episode).
    u_max : float, optional
        The policy's torque scale (torque of the action 1, N·m); by default the
        environment's (512 N·m).
    torque_limit : float, optional
        Actuator limit (N·m): the applied torque is ``clip(u_max · a, ±torque_limit)``.

    Returns
    -------
    PolicyEvaluation
    """
    seed_list = [_check_seed(s) for s in seeds]
    if not seed_list:
        raise ParameterError("evaluate_policy needs at least one seed")
    if any(s is None for s in seed_list):
        raise ParameterError("seeds must be integers")
    scale = 1.0
    env_u_max = u_max
    if torque_limit is not None:
        limit = positive("torque_limit", torque_limit)
        policy_scale = resolve_u_max(u_max, None)
        if policy_scale > limit:  # the env's range is the actuator's: rescale the actions to it
            scale = policy_scale / limit
            env_u_max = None
    venv = FlexibleJointVectorEnv(
        len(seed_list), reference=reference, disturbance=disturbance, plant=plant, x0=x0,
        randomize=randomize, integrator=integrator, u_max=env_u_max, torque_limit=torque_limit,
        duration=duration, dtype=dtype,
    )
    try:
        obs, _ = venv.reset(seed=seed_list)
        n = venv.num_envs
        total = np.zeros(n)
        peak = np.zeros(n)
        diverged = np.zeros(n, dtype=np.bool_)
        active = np.ones(n, dtype=np.bool_)
        while active.any():
            actions = np.asarray(policy(obs), dtype=np.float64).reshape(n, 1)
            if scale != 1.0:
                actions = actions * scale
            obs, reward, terminated, truncated, info = venv.step(actions)
            total[active] += reward[active]
            peak[active] = np.maximum(peak[active], np.abs(info["u"][active]))
            diverged |= terminated & active
            active &= ~(terminated | truncated)
    finally:
        venv.close()
    cost = np.where(diverged, np.inf, -total)
    return PolicyEvaluation(cost=cost, diverged=diverged, peak_torque=peak,
                            seeds=np.array(seed_list, dtype=np.int64), scenario=_scenario_dict(venv))


def evaluate_learned(policy: MLPPolicy | None = None, **scenario: Any) -> PolicyEvaluation:
    """:func:`evaluate_policy` for the packaged learned policy (or ``policy``).

    The torque scale and observation dtype the policy was trained with (its metadata)
    are used unless ``scenario`` sets them; every other keyword is
    :func:`evaluate_policy`'s. This is the ``learned`` row of a benchmark.
    """
    pol = policy if policy is not None else load_policy()
    trained = pol.metadata.get("env", {})
    scenario.setdefault("u_max", trained.get("u_max"))
    scenario.setdefault("dtype", trained.get("dtype", "float32"))
    return evaluate_policy(pol, **scenario)
