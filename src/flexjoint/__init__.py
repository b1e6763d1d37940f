"""flexjoint: fuzzy cascaded PD control of under-actuated flexible-joint manipulators.

Importing the package registers the Gymnasium environments
``flexjoint/FlexibleJoint-v0`` and ``flexjoint/FlexibleJointArm-v0`` and the controller
families (the paper's controllers, the classical baselines of :mod:`flexjoint.baselines`
and the learned controller of :mod:`flexjoint.rl.law`), and nothing more.
"""

from __future__ import annotations

from . import baselines as _baselines  # noqa: F401  (registers lqr, feedback-linearization, composite)
from .controllers import (
    CONTROLLERS,
    GAIN_FIELDS,
    ControllerSpec,
    ControlOutput,
    FLRBounds,
    control,
    load_gains,
    paper_preset,
)
from .disturbances import Disturbance
from .errors import ConfigError, FlexjointError, ParameterError, StudyError
from .plant import PlantParams, dynamics, load_plant
from .references import Reference
from .rl import law as _learned  # noqa: F401  (registers the learned controller)
from .scenarios import Randomization, Scenario
from .simulate import BatchResult, SimConfig, Trajectory, simulate, simulate_batch
from .userlaw import UserLaw, UserSpec

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS",
    "GAIN_FIELDS",
    "BatchResult",
    "ConfigError",
    "ControlOutput",
    "ControllerSpec",
    "Disturbance",
    "FLRBounds",
    "FlexjointError",
    "ParameterError",
    "PlantParams",
    "Randomization",
    "Reference",
    "Scenario",
    "SimConfig",
    "StudyError",
    "Trajectory",
    "UserLaw",
    "UserSpec",
    "__version__",
    "control",
    "dynamics",
    "load_gains",
    "load_plant",
    "paper_preset",
    "simulate",
    "simulate_batch",
]

# Gymnasium environment: importing flexjoint registers flexjoint/FlexibleJoint-v0.
from .env import FlexibleJointEnv
from .env import register_envs as _register_envs

__all__ += ["FlexibleJointEnv"]
_register_envs()

# The n-link arm's environment (flexjoint.arm.env): flexjoint/FlexibleJointArm-v0.
from .arm.env import register_arm_env as _register_arm_env  # noqa: E402

_register_arm_env()
