"""Stability analysis of the cascaded (fuzzy) PD loop (docs/method.md §6).

Everything is derived from the model: a symbolic copy of docs/method.md §1/§4
(:mod:`flexjoint.analysis._symbolic`) is differentiated by SymPy, and every
result is checked numerically against the compiled plant and control law.

* :func:`transfer_function` — closed-loop ``X1/X1d`` of the linear nominal loop.
* :func:`paper_jacobian`, :func:`theorem1_conditions`, :func:`worst_case_gains` —
  the paper's block-triangular error Jacobian and Theorem 1, and the true error
  Jacobian without the paper's ``x3d' = 0``.
* :func:`equilibrium`, :func:`linearize`, :func:`discretize` — the true closed loop
  about its equilibrium: continuous, exact zero-order hold, and the simulator's
  10-step Euler map; :meth:`Linearization.to_ss` as a python-control ``StateSpace`` and
  :func:`step_response` (python-control's ``TimeResponseData``).
* :func:`fuzzy_corners` — frozen-gain corners of the FLR output box.
* :func:`region_of_attraction` — grid of initial states by batch simulation.
* :func:`spectral_radius_batch`, :func:`is_stable_batch` — the fast vectorized check
  (by default against both the simulator's map and the exact ZOH map,
  :func:`stability_methods`).
* :func:`analyze` → :class:`StabilityReport`; :func:`analyze_to_json` for the CLI.
* The classical baselines (:mod:`flexjoint.baselines`): :func:`linearize_baseline`,
  :func:`analyze_baseline` → :class:`BaselineReport`; for every controller
  :func:`family_spectral_radius_batch` / :func:`family_is_stable_batch` (the one batch
  stability check) and :func:`loop_margins` (gain and phase margins, python-control).
* :func:`certify` → :class:`Certificate` — Lyapunov LMIs over the FLR gain box
  (continuous, ZOH and Euler loops; optional extra ``flexjoint[certify]``);
  :func:`certify_batch` for many gain sets;
  :func:`flexjoint.analysis.conservatism.conservatism_study` — how conservative each
  certificate is on random FLR bound sets (docs/certificate.md §7).

See ``docs/stability.md`` for the derivation and the numbers.
"""

from __future__ import annotations

from .baselines import (
    BaselineReport,
    LoopMargins,
    analyze_baseline,
    family_is_stable_batch,
    family_spectral_radius_batch,
    linearize_baseline,
    loop_margins,
    margins_of,
)
from .certificate import (
    CERTIFY_DISCRETIZATIONS,
    BatchCertificate,
    Certificate,
    CertificateConstraint,
    CertificateResult,
    GainBox,
    RegionEstimate,
    certify,
    certify_batch,
    compare_region,
    gain_box,
)
from .fast import (
    STABILITY_MAPS,
    effective_gains_batch,
    is_stable_batch,
    spectral_radius_batch,
    stability_methods,
)
from .linear import (
    DISCRETIZATIONS,
    THEOREM1_NAMES,
    CornerResult,
    DiscreteMap,
    Equilibrium,
    Linearization,
    PaperJacobian,
    TransferFunctionResult,
    discretize,
    equilibrium,
    exact_jacobians,
    finite_difference_jacobians,
    fuzzy_corners,
    linearize,
    paper_jacobian,
    period_matrices,
    step_response,
    theorem1_conditions,
    transfer_function,
    worst_case_gains,
    zero_error_adjustments,
)
from .report import JSON_KEYS, StabilityReport, analyze, analyze_to_json, jsonable
from .roa import STATE_NAMES, RegionOfAttraction, default_range, plot_regions, region_of_attraction

__all__ = [
    "CERTIFY_DISCRETIZATIONS",
    "DISCRETIZATIONS",
    "JSON_KEYS",
    "STABILITY_MAPS",
    "STATE_NAMES",
    "THEOREM1_NAMES",
    "BaselineReport",
    "BatchCertificate",
    "Certificate",
    "CertificateConstraint",
    "CertificateResult",
    "CornerResult",
    "DiscreteMap",
    "Equilibrium",
    "GainBox",
    "Linearization",
    "LoopMargins",
    "PaperJacobian",
    "RegionEstimate",
    "RegionOfAttraction",
    "StabilityReport",
    "TransferFunctionResult",
    "analyze",
    "analyze_baseline",
    "analyze_to_json",
    "certify",
    "certify_batch",
    "compare_region",
    "default_range",
    "discretize",
    "effective_gains_batch",
    "equilibrium",
    "exact_jacobians",
    "family_is_stable_batch",
    "family_spectral_radius_batch",
    "finite_difference_jacobians",
    "fuzzy_corners",
    "gain_box",
    "is_stable_batch",
    "jsonable",
    "linearize",
    "linearize_baseline",
    "loop_margins",
    "margins_of",
    "paper_jacobian",
    "period_matrices",
    "plot_regions",
    "region_of_attraction",
    "spectral_radius_batch",
    "stability_methods",
    "step_response",
    "theorem1_conditions",
    "transfer_function",
    "worst_case_gains",
    "zero_error_adjustments",
]
