"""Tuning framework (docs/method.md §5): search spaces, objective, ask/tell tuners, studies, pipelines.

* :class:`SearchSpace`, :func:`default_space`, :func:`flr_space` — what is tuned.
* :class:`Objective` — cost ``J`` of an episode (or the mean of ``R``) with a finite
  penalty for divergence; :func:`episode_seeds` — the documented seed rule.
* :class:`Tuner` and the registry (:func:`make_tuner`, :func:`register_tuner`):
  ``safe-bo`` (the default: stability-certified, noise-aware Bayesian optimization on
  log J, :mod:`.safe`),
  ``paper`` (bayes_opt GP-UCB, κ = 2.576, 5 random points), ``random``, ``tpe`` and
  ``cmaes`` (Optuna, optional), ``de`` (SciPy differential evolution, global reference).
* :class:`Study` / :func:`run_study` — the loop with SQLite storage, resume, progress,
  Ctrl-C; :class:`StudyResult` with its :class:`Recommendation` (the best estimated mean);
  :func:`load_study`, :func:`export_csv`.
* :func:`tune_paper_protocol` — stage 1 → stage 2 and the ablations;
  :func:`tune_protocols` — the same for several tuners in one pool of workers.
* :func:`convergence_data`, :func:`plot_convergence` — best cost so far vs episode.

See ``docs/tuning.md``.
"""

from __future__ import annotations

from .convergence import ConvergenceData, convergence_data, plot_convergence
from .objective import (
    DEFAULT_PENALTY_PER_SAMPLE,
    NOISE_MODES,
    EpisodeOutcome,
    Objective,
    episode_seeds,
    tuner_seed,
)
from .pipelines import PROTOCOL_STUDIES, ProtocolResult, tune_paper_protocol, tune_protocols
from .safe import NoCertifiedGainsError, SafeBOTuner
from .space import DEFAULT_BOUNDS, STAGE1_GAINS, SearchSpace, controller_parameters, default_space, flr_space
from .study import (
    SCHEMA_VERSION,
    Recommendation,
    Study,
    StudyResult,
    StudyVersionWarning,
    export_csv,
    load_study,
    run_study,
)
from .tuners import (
    DEFAULT_TUNER,
    TUNERS,
    DETuner,
    OptunaTuner,
    PaperTuner,
    RandomTuner,
    Tuner,
    available_tuners,
    make_tuner,
    register_tuner,
)

__all__ = [
    "DEFAULT_BOUNDS",
    "DEFAULT_PENALTY_PER_SAMPLE",
    "DEFAULT_TUNER",
    "NOISE_MODES",
    "PROTOCOL_STUDIES",
    "SCHEMA_VERSION",
    "STAGE1_GAINS",
    "TUNERS",
    "ConvergenceData",
    "DETuner",
    "EpisodeOutcome",
    "NoCertifiedGainsError",
    "Objective",
    "OptunaTuner",
    "PaperTuner",
    "ProtocolResult",
    "RandomTuner",
    "Recommendation",
    "SafeBOTuner",
    "SearchSpace",
    "Study",
    "StudyResult",
    "StudyVersionWarning",
    "Tuner",
    "available_tuners",
    "controller_parameters",
    "convergence_data",
    "default_space",
    "episode_seeds",
    "export_csv",
    "flr_space",
    "load_study",
    "make_tuner",
    "plot_convergence",
    "register_tuner",
    "run_study",
    "tune_paper_protocol",
    "tune_protocols",
    "tuner_seed",
]
