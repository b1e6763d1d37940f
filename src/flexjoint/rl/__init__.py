"""Reinforcement learning on flexjoint: a learned controller, evaluated like the others.

* :class:`MLPPolicy` — a trained actor network as plain NumPy (loading and running it
  needs neither PyTorch nor Stable-Baselines3), :func:`load_policy`, and
  :data:`LEARNED_POLICY`, the packaged policy trained by ``benchmarks/bench_rl.py``.
* :func:`evaluate_policy` — any batch policy over ``B`` seeded episodes of one scenario
  (plant, reference, disturbance, …) in the native vector environment, scored with the
  paper's cost ``J``; :class:`PolicyEvaluation` holds the per-episode results and the
  summary statistics; :func:`evaluate_learned` does it for the packaged policy.
* :mod:`flexjoint.rl.sb3` — :class:`~flexjoint.rl.sb3.SB3VecEnv`, the native vector
  environment as a Stable-Baselines3 ``VecEnv`` (needs ``pip install 'flexjoint[rl]'``).

See ``docs/env.md`` ("Reinforcement learning").
"""

from __future__ import annotations

from .evaluate import PolicyEvaluation, evaluate_learned, evaluate_policy
from .policy import LEARNED_POLICY, MLPPolicy, load_policy

__all__ = [
    "LEARNED_POLICY",
    "MLPPolicy",
    "PolicyEvaluation",
    "evaluate_learned",
    "evaluate_policy",
    "load_policy",
]
