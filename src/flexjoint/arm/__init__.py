"""The n-link planar flexible-joint arm: plant, per-joint cascade, analysis (``docs/arm.md``).

* :class:`ArmParams` — per-link ``m, l, lc, I, J, K, B`` and ``g``; presets
  (:data:`ARM_PRESETS`), :meth:`ArmParams.from_single_link` (the paper's plant as
  ``n = 1``), :func:`load_arm` (``[arm]`` TOML files).
* :func:`arm_rhs` (compiled, allocation-free) and :func:`arm_dynamics` — Spong's reduced
  model ``D(q) q̈ + C(q, q̇) q̇ + g(q) + K (q − θ) = 0``, ``J θ̈ + B θ̇ − K (q − θ) = u``.
* :func:`arm_cascade_law` (compiled) and :func:`arm_control` — the paper's cascaded
  (fuzzy) PD on every joint, the coupling compensated through the controller's model;
  :class:`ArmGains` and :func:`load_arm_gains`.
* :mod:`flexjoint.arm.symbolic` — the SymPy Lagrangian derivation.
* :mod:`flexjoint.arm.analysis` — linearization, sampled-data maps, batch stability check.
* :mod:`flexjoint.arm.kernel` — the arm's plant and controller families of the one batch
  kernel (compile-time specializations for ``n = 1``, ``2`` and any ``n``).
* :mod:`flexjoint.arm.simulate` — what :func:`flexjoint.simulate` and
  :func:`flexjoint.simulate_batch` return for an :class:`ArmParams` plant
  (:class:`~flexjoint.arm.simulate.ArmTrajectory`, per-joint references, names and metrics).
* :mod:`flexjoint.arm.env` — the Gymnasium environment ``flexjoint/FlexibleJointArm-v0``.
* :mod:`flexjoint.arm.tuning` — search spaces with the arm's stability check for ``safe-bo``,
  the objective and the in-memory study; :mod:`flexjoint.arm.report` — ``flexjoint arm``.
"""

from __future__ import annotations

from .control import (
    ARM_CONTROLLERS,
    ARM_REFERENCE_COLUMNS,
    ARM_SIGNALS,
    JOINT_GAIN_FIELDS,
    N_JOINT_GAINS,
    ArmControlOutput,
    ArmGains,
    arm_cascade_law,
    arm_cascade_law_1,
    arm_cascade_law_2,
    arm_cascade_law_for,
    arm_cascade_law_n,
    arm_control,
    arm_controller_mode,
    arm_gain_names,
    load_arm_gains,
)
from .dynamics import (
    ARM_WORK_LAYOUT,
    ArmTerms,
    arm_dynamics,
    arm_energy,
    arm_model_terms,
    arm_model_terms_1,
    arm_model_terms_2,
    arm_model_terms_for,
    arm_model_terms_n,
    arm_potential,
    arm_rhs,
    arm_rhs_1,
    arm_rhs_2,
    arm_rhs_for,
    arm_rhs_n,
    arm_terms,
    arm_work_size,
)
from .params import ARM_FIELDS, ARM_HEADER, ARM_PRESETS, ArmParams, arm_offset, arm_param_size, load_arm

__all__ = [
    "ARM_CONTROLLERS",
    "ARM_FIELDS",
    "ARM_HEADER",
    "ARM_PRESETS",
    "ARM_REFERENCE_COLUMNS",
    "ARM_SIGNALS",
    "ARM_WORK_LAYOUT",
    "JOINT_GAIN_FIELDS",
    "N_JOINT_GAINS",
    "ArmControlOutput",
    "ArmGains",
    "ArmParams",
    "ArmTerms",
    "arm_cascade_law",
    "arm_cascade_law_1",
    "arm_cascade_law_2",
    "arm_cascade_law_for",
    "arm_cascade_law_n",
    "arm_control",
    "arm_controller_mode",
    "arm_dynamics",
    "arm_energy",
    "arm_gain_names",
    "arm_model_terms",
    "arm_model_terms_1",
    "arm_model_terms_2",
    "arm_model_terms_for",
    "arm_model_terms_n",
    "arm_offset",
    "arm_param_size",
    "arm_potential",
    "arm_rhs",
    "arm_rhs_1",
    "arm_rhs_2",
    "arm_rhs_for",
    "arm_rhs_n",
    "arm_terms",
    "arm_work_size",
    "load_arm",
    "load_arm_gains",
]
