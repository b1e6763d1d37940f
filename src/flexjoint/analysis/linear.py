"""Linear analyses of the controlled manipulator (docs/method.md §6 items 1–3).

* :func:`transfer_function` — closed-loop ``X1/X1d`` of the linear nominal model.
* :func:`paper_jacobian` — the paper's block-triangular error-dynamics Jacobian,
  Theorem 1's conditions, the fuzzy worst case, and the true error Jacobian.
* :func:`equilibrium`, :func:`linearize` — the true closed loop linearized about
  its equilibrium, exact (SymPy) and checked against finite differences of the
  compiled plant and control law.
* :func:`discretize` — the sampled-data map of one control period: exact
  zero-order hold, the exact 10-step forward-Euler map the simulator applies, or
  the RK4 map.
* :func:`fuzzy_corners` — frozen-gain linearizations at the corners of the FLR
  output box.

All derivatives come from :mod:`flexjoint.analysis._symbolic`; numeric checks call
:func:`flexjoint.plant.plant_rhs` and :func:`flexjoint.controllers.control_law`.
"""

from __future__ import annotations

import cmath
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from .._validate import as_real
from ..controllers import USES_FLR, ControllerSpec, control_law, fuzzy_domain_array
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from ..plant import PlantParams, plant_rhs
from ._symbolic import (
    closed_loop_tf_coeffs,
    equilibrium_jacobian_functions,
    error_jacobians,
    symbolic_model,
)

__all__ = [
    "DISCRETIZATIONS",
    "THEOREM1_NAMES",
    "CornerResult",
    "DiscreteMap",
    "Equilibrium",
    "Linearization",
    "PaperJacobian",
    "TransferFunctionResult",
    "discretize",
    "equilibrium",
    "fuzzy_corners",
    "linearize",
    "paper_jacobian",
    "step_response",
    "transfer_function",
    "zero_error_adjustments",
]

#: Sampled-data maps offered by :func:`discretize`.
DISCRETIZATIONS: tuple[str, ...] = ("zoh", "euler", "rk4")
#: Names of Theorem 1's conditions, in the order (kd1, kp1, motor damping, motor stiffness).
THEOREM1_NAMES: tuple[str, str, str, str] = (
    "kd1>L12", "kp1>L11", "(mu+kd2)/I_m>L22", "(k+kp2)/I_m>L21",
)


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _sorted_eigs(values: ArrayLike) -> tuple[complex, ...]:
    """Eigenvalues as Python complex numbers, sorted by (real part, imaginary part)."""
    out = [complex(v) for v in np.asarray(values).ravel()]
    return tuple(sorted(out, key=lambda z: (round(z.real, 12), round(z.imag, 12))))


def _plant(plant: PlantParams | None) -> PlantParams:
    if plant is None:
        return PlantParams()
    if not isinstance(plant, PlantParams):
        raise ConfigError(f"plant must be PlantParams or None, got {type(plant).__name__}")
    return plant


def _spec(spec: Any) -> ControllerSpec:
    if not isinstance(spec, ControllerSpec):
        name = getattr(spec, "name", None)
        if isinstance(name, str):
            raise ConfigError(f"{name} has no linearized loop to analyze: the analysis covers the paper's "
                              "controllers and the classical baselines")
        raise ConfigError(f"expected a ControllerSpec, got {type(spec).__name__}")
    return spec


def _domains(
    e_domain: tuple[float, float], de_domain: tuple[float, float]
) -> NDArray[np.float64]:
    lo, hi = as_real("e_domain[0]", e_domain[0]), as_real("e_domain[1]", e_domain[1])
    dlo, dhi = as_real("de_domain[0]", de_domain[0]), as_real("de_domain[1]", de_domain[1])
    if not (lo < hi and dlo < dhi):
        raise ParameterError("FLR domains must have lower < upper")
    return fuzzy_domain_array((lo, hi), (dlo, dhi))


# --------------------------------------------------------------------------- gains


def zero_error_adjustments(
    spec: ControllerSpec,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[float, float, float, float]:
    """FLR outputs ``(Δkp1, Δkd1, Δkp2, Δkd2)`` at zero error (the equilibrium).

    Evaluated with the compiled :func:`flexjoint.fuzzy.flr_scalar` at
    ``e = de = 0`` (:func:`flexjoint.fuzzy_it2.flr_it2_scalar` for an interval type-2
    regulator). With the symmetric default domains zero is the ZE peak and
    each output is its ZE singleton ``(l + u) / 2``. Regulators the controller
    does not use contribute 0.
    """
    from ..fuzzy_it2 import flr_it2_scalar

    spec = _spec(spec)
    dom = _domains(e_domain, de_domain)
    use1, use2 = USES_FLR[spec.name]
    out = [0.0, 0.0, 0.0, 0.0]
    for use, bounds, at in ((use1, spec.flr1, 0), (use2, spec.flr2, 2)):
        if use and bounds is not None and bounds.fou is not None:
            f = bounds.fou
            dkp, dkd = flr_it2_scalar(0.0, 0.0, dom[0], dom[1], dom[2], dom[3],
                                      bounds.kp[0], bounds.kp[1], bounds.kd[0], bounds.kd[1],
                                      f.blur_e, f.blur_de, f.height_e, f.height_de, f.method)
            out[at], out[at + 1] = float(dkp), float(dkd)
        elif use and bounds is not None:
            dkp, dkd = flr_scalar(0.0, 0.0, dom[0], dom[1], dom[2], dom[3],
                                  bounds.kp[0], bounds.kp[1], bounds.kd[0], bounds.kd[1])
            out[at], out[at + 1] = float(dkp), float(dkd)
    return out[0], out[1], out[2], out[3]


def _base_gains(spec: ControllerSpec) -> tuple[float, float, float, float]:
    vals = (spec.kp1, spec.kd1, spec.kp2, spec.kd2)
    if any(v is None for v in vals):
        raise ConfigError(f"controller {spec.name!r} needs kp1, kd1, kp2, kd2 for this analysis")
    return tuple(float(v) for v in vals)  # type: ignore[arg-type,return-value]


def _worst_adjustments(spec: ControllerSpec) -> tuple[tuple[float, float, float, float], tuple[bool, bool]]:
    """``min(l, u)`` of each FLR output the worst case applies, and which FLRs apply.

    The FLRs the controller uses apply; for ``pd-pd`` (no FLR in use) any bounds the
    spec carries apply, so that ``pd-pd`` with the paper preset reports the paper's
    "with FLR" Jacobian.
    """
    use1, use2 = USES_FLR[spec.name]
    if not (use1 or use2):
        use1, use2 = spec.flr1 is not None, spec.flr2 is not None
    out = [0.0, 0.0, 0.0, 0.0]
    applied = [False, False]
    for i, (use, bounds) in enumerate(((use1, spec.flr1), (use2, spec.flr2))):
        if use and bounds is not None:
            out[2 * i], out[2 * i + 1] = bounds.worst_case
            applied[i] = True
    return (out[0], out[1], out[2], out[3]), (applied[0], applied[1])


# --------------------------------------------------------------------------- TF


@dataclass(frozen=True, eq=False)
class TransferFunctionResult:
    """Closed-loop ``X1/X1d`` of the linear nominal model (``g = 0``, ``d = 0``).

    Attributes
    ----------
    controller : str
        ``"cascaded"`` (base gains ``kp1 … kd2``) or ``"single-pd"`` (``kp, kd``).
    num, den : tuple of float
        Coefficients in ``s``, highest power first; ``den`` is monic. ``num`` is
        the law as written (``e2 = x1d' - x2``, so ``x1d'`` is fed: ``L{x1d'} = s X1d``).
    num_step : tuple of float
        Numerator when ``x1d'`` is not fed (``x1d' ≡ 0``: the simulator's step
        reference); same denominator.
    tf, tf_step : control.TransferFunction
        The two transfer functions.
    poles : tuple of complex
        Roots of ``den``, rad/s.
    zeros : tuple of complex
        Roots of ``num``.
    dc_gain : float
        ``num(0) / den(0)``.
    damping : tuple of float
        ``ζ = -Re(p) / |p|`` for each pole.
    natural_frequencies : tuple of float
        ``ω_n = |p|``, rad/s.
    num_symbolic, den_symbolic : tuple of str
        The coefficients as symbolic expressions (SymPy ``str``).
    """

    controller: str
    num: tuple[float, ...]
    den: tuple[float, ...]
    num_step: tuple[float, ...]
    tf: Any
    tf_step: Any
    poles: tuple[complex, ...]
    zeros: tuple[complex, ...]
    dc_gain: float
    damping: tuple[float, ...]
    natural_frequencies: tuple[float, ...]
    num_symbolic: tuple[str, ...]
    den_symbolic: tuple[str, ...]


@lru_cache(maxsize=4)
def _tf_functions(single: bool) -> tuple[Any, Any, Any, tuple[str, ...], tuple[str, ...]]:
    import sympy as sp

    sm = symbolic_model()
    num, den, num_step = closed_loop_tf_coeffs(single)
    args = (*sm.law_gains(single), *sm.params)
    fn = sp.lambdify(args, [list(num), list(den), list(num_step)], modules="math")
    return fn, num, den, tuple(str(c) for c in num), tuple(str(c) for c in den)


def transfer_function(spec: ControllerSpec, plant: PlantParams | None = None) -> TransferFunctionResult:
    """Closed-loop transfer function ``X1/X1d`` of the linear nominal loop.

    Derived symbolically (see :func:`flexjoint.analysis._symbolic.closed_loop_tf_coeffs`)
    with ``g = 0``, no disturbance, continuous time and ``x3d' = 0`` (the
    cascaded law's ``e4 = -x4``), then evaluated at the plant parameters and gains.
    For the cascaded variants the base gains ``kp1 … kd2`` are used (fuzzy
    adjustments are not part of this linear model); for ``single-pd`` the single
    PD loop's transfer function with ``kp, kd``.

    Parameters
    ----------
    spec : ControllerSpec
        Controller and gains.
    plant : PlantParams, optional
        Plant parameters (the paper's by default); ``g`` is ignored (set to 0).

    Returns
    -------
    TransferFunctionResult
    """
    import control

    spec = _spec(spec)
    p = _plant(plant)
    single = spec.name == "single-pd"
    gains = (float(spec.kp), float(spec.kd)) if single else _base_gains(spec)  # type: ignore[arg-type]
    fn, _, _, num_sym, den_sym = _tf_functions(single)
    num, den, num_step = (tuple(float(c) for c in row) for row in fn(*gains, *p.to_array()))
    poles = _sorted_eigs(np.roots(den))
    zeros = _sorted_eigs(np.roots(num)) if len(num) > 1 else ()
    dc = num[-1] / den[-1] if den[-1] != 0 else math.nan
    wn = tuple(abs(z) for z in poles)
    zeta = tuple((-z.real / abs(z)) if abs(z) > 0 else math.nan for z in poles)
    return TransferFunctionResult(
        controller="single-pd" if single else "cascaded",
        num=num, den=den, num_step=num_step,
        tf=control.tf(list(num), list(den)), tf_step=control.tf(list(num_step), list(den)),
        poles=poles, zeros=zeros, dc_gain=float(dc), damping=zeta, natural_frequencies=wn,
        num_symbolic=num_sym, den_symbolic=den_sym,
    )


# --------------------------------------------------------------------------- paper Jacobian


@dataclass(frozen=True, eq=False)
class PaperJacobian:
    """The paper's Jacobian argument (docs/method.md §6 item 2) and what it misses.

    Attributes
    ----------
    gains : tuple of float
        ``(kp1, kd1, kp2, kd2)`` used.
    matrix : ndarray, shape (4, 4)
        Error-dynamics Jacobian with the paper's ``e3' = e4`` (``x3d' = 0``):
        ``[[0, 1, 0, 0], [-kp1, -kd1, k/I_l, 0], [0, 0, 0, 1],
        [0, 0, -(k+kp2)/I_m, -(mu+kd2)/I_m]]``, block upper-triangular.
    block_triangular : bool
        Whether the lower-left 2×2 block is zero (it is, symbolically).
    eigs : tuple of complex
        ``numpy.linalg.eigvals(matrix)``.
    eigs_closed_form : tuple of complex
        Roots of ``s² + kd1 s + kp1`` and ``I_m s² + (mu+kd2) s + (k+kp2)`` by the
        quadratic formula.
    theorem1 : dict of str to bool
        Theorem 1's conditions for the given ``L = (L11, L12, L21, L22)``.
    L : tuple of float
        Disturbance Lipschitz bounds used.
    true_matrix : ndarray, shape (4, 4)
        The same coordinates with the true ``e3' = e4 + x3d'`` (row 3 replaced).
    x3d_dot_row : ndarray, shape (4,)
        ``∂x3d'/∂e`` at the equilibrium: the term the paper drops.
    true_eigs : tuple of complex
        Eigenvalues of ``true_matrix`` (equal to those of the continuous closed loop
        ``A + B K`` with these gains).
    """

    gains: tuple[float, float, float, float]
    matrix: NDArray[np.float64]
    block_triangular: bool
    eigs: tuple[complex, ...]
    eigs_closed_form: tuple[complex, ...]
    theorem1: dict[str, bool]
    L: tuple[float, float, float, float]
    true_matrix: NDArray[np.float64]
    x3d_dot_row: NDArray[np.float64]
    true_eigs: tuple[complex, ...]


@lru_cache(maxsize=1)
def _paper_functions() -> tuple[Any, Any, Any, Any, bool]:
    import sympy as sp

    sm = symbolic_model()
    j_paper, j_true, row = error_jacobians()
    args = (sm.x1e, *sm.gains, *sm.params)
    s = sp.Symbol("s")
    roots: list[Any] = []
    for blk in (j_paper[0:2, 0:2], j_paper[2:4, 2:4]):
        poly = sp.Poly(blk.charpoly(s).as_expr(), s)
        a, b, c = poly.all_coeffs()
        disc = b**2 - 4 * a * c
        roots += [(-b + sp.sqrt(disc)) / (2 * a), (-b - sp.sqrt(disc)) / (2 * a)]
    cmath_mod = [{"sqrt": cmath.sqrt}, "math"]
    triangular = bool(all(sp.cancel(v) == 0 for v in j_paper[2:4, 0:2]))
    return (
        sp.lambdify(args, j_paper.tolist(), modules="math"),
        sp.lambdify(args, j_true.tolist(), modules="math"),
        sp.lambdify(args, row.tolist()[0], modules="math"),
        sp.lambdify(args, roots, modules=cmath_mod),
        triangular,
    )


def _check_L(L: Sequence[float]) -> tuple[float, float, float, float]:
    if isinstance(L, (str, bytes)) or len(L) != 4:
        raise ParameterError(f"L must be (L11, L12, L21, L22), got {L!r}")
    vals = tuple(as_real(f"L{n}", v) for n, v in zip(("11", "12", "21", "22"), L, strict=True))
    if any(v < 0 for v in vals):
        raise ParameterError(f"disturbance bounds L must be non-negative, got {vals}")
    return vals  # type: ignore[return-value]


def theorem1_conditions(
    gains: Sequence[float], plant: PlantParams | None = None,
    L: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
) -> dict[str, bool]:
    """Theorem 1's four sufficient conditions as named booleans.

    ``kd1 > L12``, ``kp1 > L11``, ``(mu + kd2)/I_m > L22``, ``(k + kp2)/I_m > L21``.

    Parameters
    ----------
    gains : sequence of float
        ``(kp1, kd1, kp2, kd2)``.
    plant : PlantParams, optional
    L : sequence of float
        ``(L11, L12, L21, L22)``: bounds on the disturbances' partial derivatives
        (0 for the random disturbances, which do not depend on the state).
    """
    p = _plant(plant)
    l11, l12, l21, l22 = _check_L(L)
    kp1, kd1, kp2, kd2 = (float(v) for v in gains)
    checks = (kd1 > l12, kp1 > l11, (p.mu + kd2) / p.I_m > l22, (p.k + kp2) / p.I_m > l21)
    return dict(zip(THEOREM1_NAMES, (bool(c) for c in checks), strict=True))


def paper_jacobian(
    spec: ControllerSpec | Sequence[float],
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    L: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    *,
    fuzzy_worst: bool = False,
) -> PaperJacobian:
    """The paper's error-dynamics Jacobian and Theorem 1 (docs/method.md §6 item 2).

    Parameters
    ----------
    spec : ControllerSpec or sequence of float
        A cascaded controller (its base gains), or ``(kp1, kd1, kp2, kd2)``.
    plant : PlantParams, optional
    set_point : float
        Link set point ``x1d``, rad (enters only the true row through ``sin``).
    L : sequence of float
        ``(L11, L12, L21, L22)``.
    fuzzy_worst : bool
        Replace each gain by ``gain + min(Δk^l, Δk^u)`` of its FLR (see
        :func:`worst_case_gains`).

    Returns
    -------
    PaperJacobian

    Raises
    ------
    ConfigError
        For ``single-pd`` (the argument is about the cascade).
    """
    p = _plant(plant)
    r = as_real("set_point", set_point)
    if isinstance(spec, ControllerSpec):
        if spec.name == "single-pd":
            raise ConfigError("the paper's Jacobian argument applies to the cascaded controllers")
        gains = worst_case_gains(spec) if fuzzy_worst else _base_gains(spec)
    else:
        if fuzzy_worst:
            raise ConfigError("fuzzy_worst needs a ControllerSpec with FLR bounds")
        if isinstance(spec, (str, bytes)) or len(spec) != 4:
            raise ParameterError("gains must be (kp1, kd1, kp2, kd2)")
        gains = tuple(as_real(n, v) for n, v in zip(("kp1", "kd1", "kp2", "kd2"), spec, strict=True))  # type: ignore[assignment]
    f_paper, f_true, f_row, f_roots, tri = _paper_functions()
    args = (r, *gains, *p.to_array().tolist())
    jp = np.array(f_paper(*args), dtype=np.float64)
    jt = np.array(f_true(*args), dtype=np.float64)
    row = np.array(f_row(*args), dtype=np.float64)
    closed = _sorted_eigs(np.array([complex(z) for z in f_roots(*args)]))
    return PaperJacobian(
        gains=gains,
        matrix=_readonly(jp), block_triangular=tri,
        eigs=_sorted_eigs(np.linalg.eigvals(jp)), eigs_closed_form=closed,
        theorem1=theorem1_conditions(gains, p, L), L=_check_L(L),
        true_matrix=_readonly(jt), x3d_dot_row=_readonly(row),
        true_eigs=_sorted_eigs(np.linalg.eigvals(jt)),
    )


def worst_case_gains(spec: ControllerSpec) -> tuple[float, float, float, float]:
    """The paper's fuzzy worst case: each gain plus ``min(Δk^l, Δk^u)`` of its FLR.

    The FLRs the controller uses apply; for ``pd-pd`` any FLR bounds the spec
    carries apply (so the paper preset reports the paper's "with FLR" case).
    Gains without an applicable FLR are unchanged.
    """
    spec = _spec(spec)
    base = _base_gains(spec)
    adj, _ = _worst_adjustments(spec)
    return (base[0] + adj[0], base[1] + adj[1], base[2] + adj[2], base[3] + adj[3])


# --------------------------------------------------------------------------- equilibrium


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """Closed-loop equilibrium.

    Attributes
    ----------
    x : ndarray, shape (4,)
        ``(x1*, 0, x1* + m g l cos(x1*)/k, 0)``: rad, rad/s, rad, rad/s.
    u : float
        Holding torque ``m g l cos(x1*)``, N·m.
    set_point : float
        ``x1d``, rad. For the cascades ``x1* = x1d``; for ``single-pd``
        ``x1*`` solves ``kp (x1d - x1*) = m g l cos(x1*)`` (a steady-state offset).
    residual : float
        ``max |f(x*, u(x*))|`` evaluated with the compiled plant and law.
    """

    x: NDArray[np.float64]
    u: float
    set_point: float
    residual: float


def _closed_loop_rhs(
    mode: int, x: NDArray[np.float64], x1d: float, gains: NDArray[np.float64],
    p: NDArray[np.float64], dom: NDArray[np.float64],
) -> tuple[NDArray[np.float64], float]:
    u = float(control_law(mode, x[0], x[1], x[2], x[3], x1d, 0.0, gains, p, dom)[0])
    return np.array(plant_rhs(x[0], x[1], x[2], x[3], u, 0.0, 0.0, p), dtype=np.float64), u


def _x_eq(x1e: float, p: PlantParams) -> NDArray[np.float64]:
    """State at rest at link angle ``x1e`` with the spring balancing gravity (``x2' = 0``)."""
    return np.array([x1e, 0.0, x1e + p.mgl * math.cos(x1e) / p.k, 0.0])


def equilibrium(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> Equilibrium:
    """Equilibrium of the closed loop at a constant set point.

    At rest (``x2 = x4 = 0``) ``x2' = 0`` requires ``k (x3 - x1) = m g l cos(x1)``
    and ``x4' = 0`` requires ``u = m g l cos(x1)``. For the cascaded laws
    ``x1 = x1d`` satisfies both (``e1 = e2 = 0`` gives ``uPD1 = 0``, ``x3d = x3``,
    ``e3 = e4 = 0`` and ``u`` is the gravity compensation). For ``single-pd``
    ``x1*`` is the root of ``f4(x_eq(x1), u(x_eq(x1))) = 0`` in
    ``[x1d - m g l/kp - 1, x1d + m g l/kp + 1]`` (Brent's method; unique when
    ``kp > m g l``), found with the compiled law.

    Raises
    ------
    ParameterError
        ``single-pd`` with ``kp <= 0`` (no bracketed equilibrium).
    """
    spec = _spec(spec)
    p = _plant(plant)
    r = as_real("set_point", set_point)
    pa = p.to_array()
    dom = _domains(e_domain, de_domain)
    g = spec.to_params()  # with the footprints of interval type-2 regulators
    if spec.name == "single-pd":
        kp = float(spec.kp)  # type: ignore[arg-type]
        if kp <= 0:
            raise ParameterError(f"single-pd needs kp > 0 for an equilibrium analysis, got {kp}")
        c = p.mgl / kp + 1.0

        def h(x1: float) -> float:
            return float(_closed_loop_rhs(spec.mode, _x_eq(x1, p), r, g, pa, dom)[0][3])

        x1e = float(scipy.optimize.brentq(h, r - c, r + c, xtol=1e-15, rtol=4 * np.finfo(float).eps))
    else:
        x1e = r
    x = _x_eq(x1e, p)
    rhs, u = _closed_loop_rhs(spec.mode, x, r, g, pa, dom)
    return Equilibrium(x=_readonly(x), u=u, set_point=r, residual=float(np.max(np.abs(rhs))))


# --------------------------------------------------------------------------- linearization


@dataclass(frozen=True, eq=False)
class Linearization:
    """The true closed loop linearized about its equilibrium (continuous time).

    ``δx' = A δx + B δu`` (plant), ``δu = K δx`` (control law, reference fixed);
    closed loop ``δx' = (A + B K) δx`` when the law acts continuously.

    Attributes
    ----------
    controller : str
    gains : tuple of float
        Gains in use at the equilibrium: ``(kp1 + Δkp1(0), kd1 + Δkd1(0),
        kp2 + Δkp2(0), kd2 + Δkd2(0))`` for the cascades, ``(kp, kd)`` for single-pd.
    adjustments : tuple of float
        ``Δk(0)`` of the FLRs in use (zeros for pd-pd / single-pd).
    equilibrium : Equilibrium
    A : ndarray, shape (4, 4)
        ``∂f/∂x`` at the equilibrium, 1/s and 1/s².
    B : ndarray, shape (4,)
        ``∂f/∂u``, 1/(kg·m²).
    K : ndarray, shape (4,)
        ``∂u/∂x``, N·m/rad and N·m·s/rad.
    A_cl : ndarray, shape (4, 4)
        ``A + B Kᵀ``.
    eigs : tuple of complex
        Eigenvalues of ``A_cl``, 1/s.
    fd_error : dict of str to float
        Largest absolute difference between the exact ``A``, ``B``, ``K`` and
        central finite differences (step ``h``) of the compiled
        :func:`~flexjoint.plant.plant_rhs` and
        :func:`~flexjoint.controllers.control_law` (which includes the FLRs).
    K_ref : float
        ``∂u/∂x1d`` at the equilibrium, N·m/rad (the law is affine in ``x1d``; for the
        cascades ``(kp1 + Δkp1(0)) I_l (1 + (kp2 + Δkp2(0))/k)``, for single-pd ``kp``).
    B_d : ndarray, shape (4, 2)
        ``∂f/∂(d1, d2)``: where the disturbances enter (1 in the ``x2'`` and ``x4'`` rows).

    Notes
    -----
    :meth:`to_ss` gives these matrices as a python-control ``StateSpace`` (continuous or
    sampled), :meth:`step_response` the response to a reference step.
    """

    controller: str
    gains: tuple[float, ...]
    adjustments: tuple[float, float, float, float]
    equilibrium: Equilibrium
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    K: NDArray[np.float64]
    A_cl: NDArray[np.float64]
    eigs: tuple[complex, ...]
    fd_error: dict[str, float]
    K_ref: float = math.nan
    B_d: NDArray[np.float64] = field(default_factory=lambda: _readonly(np.zeros((4, 2))))

    @property
    def max_real_eig(self) -> float:
        """Largest real part of the continuous eigenvalues, 1/s (< 0: stable)."""
        return max(z.real for z in self.eigs)

    def _io_matrices(
        self, method: str | None, control_period: float, dt: float, loop: str
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
        """``(A, B, C, D, dt)`` of :meth:`to_ss` (``dt = 0`` for continuous time)."""
        if loop not in ("closed", "open"):
            raise ConfigError(f"unknown loop {loop!r}; choose 'closed' or 'open'")
        if loop == "closed" and not math.isfinite(self.K_ref):
            raise ConfigError("this Linearization has no reference gain K_ref; make it with linearize()")
        if method is not None and method not in DISCRETIZATIONS:
            raise ConfigError(
                f"unknown discretization {method!r}; choose None (continuous) or one of {', '.join(DISCRETIZATIONS)}"
            )
        a = np.array(self.A)
        b = np.array(self.B)
        bd = np.array(self.B_d)
        k = np.array(self.K)
        if method is None:
            phi, gam, gam_d, ts = a, b, bd, 0.0
        else:
            phi, gam = period_matrices(a, b, method, control_period, dt)
            gam_d = np.column_stack([period_matrices(a, bd[:, j], method, control_period, dt)[1]
                                     for j in range(bd.shape[1])])
            ts = float(control_period)
        if loop == "open":
            return phi, np.column_stack([gam, gam_d]), np.eye(4), np.zeros((4, 3)), ts
        # δu = K δx + K_ref δx1d (held over the period when sampled)
        state = phi + np.outer(gam, k) if method is not None else a + np.outer(b, k)
        b_in = np.column_stack([gam * self.K_ref, gam_d])
        c = np.vstack([np.eye(4), k[None, :]])
        d = np.zeros((5, 3))
        d[4, 0] = self.K_ref
        return state, b_in, c, d, ts

    def to_ss(
        self, method: str | None = None, control_period: float = 0.05, dt: float = 0.005, *,
        loop: str = "closed",
    ) -> Any:
        """The linearized loop as a python-control :class:`control.StateSpace`.

        All signals are deviations from the equilibrium (``δx = x - x*``, ``δx1d = x1d -
        set_point``, ``δu = u - u*``).

        Parameters
        ----------
        method : {None, "zoh", "euler", "rk4"}
            ``None``: continuous time (the law acting continuously). Otherwise the
            sampled-data map of one control period (:func:`discretize`): the torque and
            the inputs held over each period, ``dt = control_period`` in the result.
            ``euler`` is the simulator's own map (10 forward-Euler steps).
        control_period, dt : float
            ``Tc`` and the integration step, s (sampled maps only).
        loop : {"closed", "open"}
            ``"closed"`` (default): inputs ``x1d, d1, d2`` (rad, rad/s², rad/s²), states
            and outputs ``x1 … x4`` plus the output ``u`` (N·m). ``"open"``: the plant
            alone, inputs ``u, d1, d2``, outputs ``x1 … x4``.

        Returns
        -------
        control.StateSpace
            Named states, inputs and outputs (``sys.input_labels`` …).

        Notes
        -----
        In the sampled maps ``d1, d2`` are held over the whole control period (exact for
        constant disturbances; the simulator's ``uniform`` disturbance is redrawn every
        Euler step instead).

        Examples
        --------
        >>> import control
        >>> from flexjoint import paper_preset
        >>> from flexjoint.analysis import linearize
        >>> lin = linearize(paper_preset("pd-pd"))
        >>> sys = lin.to_ss("euler")
        >>> sys.dt, sys.input_labels, sys.output_labels
        (0.05, ['x1d', 'd1', 'd2'], ['x1', 'x2', 'x3', 'x4', 'u'])
        >>> bool(max(abs(control.poles(sys))) < 1)
        True
        """
        import control

        from ..simulate import STATE_NAMES

        a, b, c, d, ts = self._io_matrices(method, control_period, dt, loop)
        inputs = ["x1d", "d1", "d2"] if loop == "closed" else ["u", "d1", "d2"]
        outputs = [*STATE_NAMES, "u"] if loop == "closed" else list(STATE_NAMES)
        where = "continuous" if method is None else method
        return control.ss(a, b, c, d, ts, inputs=inputs, outputs=outputs, states=list(STATE_NAMES),
                          name=f"flexjoint {self.controller} {loop} loop ({where})")

    def step_response(
        self, T: float | ArrayLike | None = None, method: str | None = None,
        control_period: float = 0.05, dt: float = 0.005,
    ) -> Any:
        """Response of the linearized closed loop to a unit step of the reference ``x1d``.

        The analogue of ``control.step_response(self.to_ss(method), T, input=0)``, computed
        here without python-control: in continuous time exactly, by the matrix
        exponential of ``[[A_cl, b], [0, 0]]`` over each time step; sampled, by iterating
        the one-period map.

        Parameters
        ----------
        T : float or array_like, optional
            Final time (s) or the times themselves; default 10 s (the paper's episode), on
            a grid of ``dt`` (continuous) or of ``control_period`` (sampled; given times
            must then be whole numbers of periods).
        method, control_period, dt
            As for :meth:`to_ss`.

        Returns
        -------
        control.TimeResponseData
            Outputs ``x1 … x4, u`` and states ``x1 … x4`` (deviations per unit step, rad
            per rad …), input ``x1d`` (1 from ``t = 0``).
        """
        import control

        from ..simulate import STATE_NAMES

        a, b, c, d, ts = self._io_matrices(method, control_period, dt, "closed")
        b = b[:, 0]
        step = float(control_period) if method is not None else float(dt)
        if T is None or np.ndim(T) == 0:
            t_end = 10.0 if T is None else as_real("T", T)
            if t_end <= 0:
                raise ParameterError(f"T must be positive, got {t_end}")
            times = np.arange(round(t_end / step) + 1, dtype=np.float64) * step
        else:
            times = np.asarray(T, dtype=np.float64)
            if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)) or times[0] < 0 \
                    or np.any(np.diff(times) <= 0):
                raise ParameterError("T must be increasing, finite, non-negative times")
        x = np.zeros((times.size, 4))
        if method is None:
            aug = np.zeros((5, 5))
            aug[:4, :4] = a
            aug[:4, 4] = b
            z = np.zeros(5)
            z[4] = 1.0
            if times[0] > 0:
                z = scipy.linalg.expm(aug * times[0]) @ z
            x[0] = z[:4]
            cache: dict[float, NDArray[np.float64]] = {}
            for i in range(1, times.size):
                h = float(times[i] - times[i - 1])
                if h not in cache:
                    cache[h] = scipy.linalg.expm(aug * h)
                z = cache[h] @ z
                x[i] = z[:4]
        else:
            n = np.rint(times / ts)
            if np.any(np.abs(n * ts - times) > 1e-9 * max(ts, float(times[-1]))):
                raise ParameterError(f"sampled step responses need times that are whole numbers of {ts} s")
            idx = n.astype(np.int64)
            xs = np.zeros((int(idx[-1]) + 1, 4))
            for j in range(1, xs.shape[0]):
                xs[j] = a @ xs[j - 1] + b
            x = xs[idx]
        y = x @ c.T + d[:, 0]
        where = "continuous" if method is None else method
        return control.TimeResponseData(
            times, y.T, states=x.T, inputs=np.ones((1, times.size)),
            output_labels=[*STATE_NAMES, "u"], state_labels=list(STATE_NAMES), input_labels=["x1d"],
            issiso=False, title=f"step response of the linearized {self.controller} loop ({where})",
            sysname=f"flexjoint {self.controller} closed loop ({where})",
        )


def exact_jacobians(
    x1e: float, plant: PlantParams, gains: Sequence[float], single: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact ``A`` (4×4), ``B`` (4,), ``K`` (4,) at ``x_eq(x1e)`` from the symbolic model.

    ``gains`` are the gains in use: ``(kp1, kd1, kp2, kd2)`` or ``(kp, kd)``.
    """
    fns = equilibrium_jacobian_functions()
    pa = plant.to_array()
    a = fns.A(x1e, *pa).reshape(4, 4)
    b = fns.B(x1e, *pa).reshape(4)
    kfn = fns.K_single if single else fns.K_cascade
    k = kfn(x1e, *gains, *pa).reshape(4)
    return a, b, k


def finite_difference_jacobians(
    spec: ControllerSpec, x: NDArray[np.float64], u: float, set_point: float,
    plant: PlantParams, h: float = 1e-6,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Central finite differences of the compiled plant and control law.

    Returns ``(A, B, K)`` as in :func:`exact_jacobians`. The FLRs are
    piecewise-bilinear (kinks at zero error); the torque ``(k + Δk(e)) e`` is
    nevertheless differentiable at ``e = 0`` and its central difference converges
    to ``k + Δk(0)`` with error ``O(h)``.
    """
    pa = plant.to_array()
    dom = _domains(e_domain, de_domain)
    g = spec.to_params()  # with the footprints of interval type-2 regulators
    a = np.empty((4, 4))
    k = np.empty(4)
    def rhs(xv: NDArray[np.float64], uv: float) -> NDArray[np.float64]:
        return np.array(plant_rhs(xv[0], xv[1], xv[2], xv[3], uv, 0.0, 0.0, pa), dtype=np.float64)

    def law(xv: NDArray[np.float64]) -> float:
        out = control_law(spec.mode, xv[0], xv[1], xv[2], xv[3], set_point, 0.0, g, pa, dom)
        return float(out[0])

    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        a[:, i] = (rhs(x + dx, u) - rhs(x - dx, u)) / (2 * h)
        k[i] = (law(x + dx) - law(x - dx)) / (2 * h)
    b = (rhs(x, u + h) - rhs(x, u - h)) / (2 * h)
    return a, b, k


def _gains_in_use(
    spec: ControllerSpec, e_domain: tuple[float, float], de_domain: tuple[float, float]
) -> tuple[tuple[float, ...], tuple[float, float, float, float]]:
    if spec.name == "single-pd":
        return (float(spec.kp), float(spec.kd)), (0.0, 0.0, 0.0, 0.0)  # type: ignore[arg-type]
    base = _base_gains(spec)
    adj = zero_error_adjustments(spec, e_domain, de_domain)
    return tuple(b + a for b, a in zip(base, adj, strict=True)), adj


def linearize(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    gains_override: Sequence[float] | None = None,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
    fd_step: float = 1e-6,
) -> Linearization:
    """Linearize the actual controlled plant about its equilibrium.

    Gravity, the gravity/coupling compensation, ``x3d`` and (for the fuzzy
    variants) the FLRs are all included. For a fuzzy variant the linearization
    is exact and two-sided: the torque contains ``(kp1 + Δkp1(e1, e2)) e1``, with
    ``Δkp1`` Lipschitz (piecewise bilinear), so its derivative at ``e = 0`` is
    ``kp1 + Δkp1(0, 0)``; the FLR slopes multiply ``e1 = 0`` and drop out (they only
    enter at second order). The exact Jacobian therefore is that of the cascaded PD
    with the zero-error gains.

    Parameters
    ----------
    spec : ControllerSpec
    plant : PlantParams, optional
    set_point : float
        ``x1d``, rad.
    gains_override : sequence of float, optional
        Frozen gains ``(kp1, kd1, kp2, kd2)`` to use instead (cascades only); the
        finite-difference check then uses ``pd-pd`` with these gains.
    e_domain, de_domain : (float, float)
        FLR input domains.
    fd_step : float
        Finite-difference step ``h``.

    Returns
    -------
    Linearization
    """
    spec = _spec(spec)
    p = _plant(plant)
    single = spec.name == "single-pd"
    if gains_override is not None:
        if single or len(gains_override) != 4:
            raise ConfigError("gains_override needs a cascaded controller and 4 gains")
        gains: tuple[float, ...] = tuple(
            as_real(n, v) for n, v in zip(("kp1", "kd1", "kp2", "kd2"), gains_override, strict=True)
        )
        adj = (0.0, 0.0, 0.0, 0.0)
        check_spec = ControllerSpec(name="pd-pd", kp1=gains[0], kd1=gains[1], kp2=gains[2], kd2=gains[3])
    else:
        gains, adj = _gains_in_use(spec, e_domain, de_domain)
        check_spec = spec
    eq = equilibrium(check_spec, p, set_point, e_domain, de_domain)
    a, b, k = exact_jacobians(float(eq.x[0]), p, gains, single)
    a_fd, b_fd, k_fd = finite_difference_jacobians(
        check_spec, np.array(eq.x), eq.u, eq.set_point, p, fd_step, e_domain, de_domain
    )
    a_cl = a + np.outer(b, k)
    k_ref_fn, bd_fn = _input_functions()
    return Linearization(
        controller=spec.name, gains=gains, adjustments=adj, equilibrium=eq,
        A=_readonly(a), B=_readonly(b), K=_readonly(k), A_cl=_readonly(a_cl),
        eigs=_sorted_eigs(np.linalg.eigvals(a_cl)),
        fd_error={
            "A": float(np.max(np.abs(a - a_fd))),
            "B": float(np.max(np.abs(b - b_fd))),
            "K": float(np.max(np.abs(k - k_fd))),
        },
        K_ref=float(k_ref_fn(single)(*gains, *p.to_array())),
        B_d=_readonly(np.asarray(bd_fn(*p.to_array()), dtype=np.float64).reshape(4, 2)),
    )


@lru_cache(maxsize=1)
def _input_functions() -> tuple[Any, Any]:
    """``(K_ref(single) -> f(gains..., *plant7), B_d(*plant7))`` from the symbolic model (cached).

    ``K_ref = ∂u/∂x1d`` of the law (affine in ``x1d``, so constant); ``B_d = ∂f/∂(d1, d2)``.
    """
    import sympy as sp

    from ._symbolic import symbolic_model

    sm = symbolic_model()
    fns = {single: sp.lambdify((*sm.law_gains(single), *sm.params), sm.law(single).diff(sm.x1d), "numpy")
           for single in (False, True)}
    bd = sp.lambdify(sm.params, sm.f.jacobian([sm.d1, sm.d2]), "numpy")
    return fns.__getitem__, bd


def step_response(
    spec: ControllerSpec,
    T: float | ArrayLike | None = None,
    *,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    method: str | None = None,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> Any:
    """Step response of a controller's loop, linearized at ``set_point`` (python-control style).

    ``step_response(spec, T)`` is ``linearize(spec, plant, set_point).step_response(T, method)``:
    the response of the deviations ``δx1 … δx4, δu`` to a unit step of the reference
    about the set point, as a :class:`control.TimeResponseData` — the same as
    ``control.step_response(linearize(...).to_ss(method), T)`` for the input ``x1d``.
    For the simulator's own sampled loop use ``method="euler"``; for the full nonlinear
    response simulate it (:func:`flexjoint.simulate`).

    Parameters
    ----------
    spec : ControllerSpec
    T : float or array_like, optional
        Final time (s) or times; default 10 s.
    plant : PlantParams, optional
    set_point : float
        ``x1d`` of the equilibrium, rad.
    method : {None, "zoh", "euler", "rk4"}
        Continuous (default) or a sampled-data map (see :meth:`Linearization.to_ss`).
    control_period, dt : float
        s.
    e_domain, de_domain : (float, float)
        FLR input domains.

    Returns
    -------
    control.TimeResponseData

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> from flexjoint.analysis import step_response
    >>> r = step_response(paper_preset("pd-pd"), 5.0, method="euler")
    >>> r.time[:3], round(float(r.outputs[0, -1]), 6)
    (array([0.  , 0.05, 0.1 ]), 1.0)
    """
    lin = linearize(spec, plant, set_point, e_domain=e_domain, de_domain=de_domain)
    return lin.step_response(T, method, control_period, dt)


# --------------------------------------------------------------------------- sampled data


@dataclass(frozen=True, eq=False)
class DiscreteMap:
    """Linearized sampled-data map of one control period.

    ``δx(n+1) = Φ δx(n) + Γ δu(n)``, ``δu(n) = K δx(n)`` held over the period, so
    ``δx(n+1) = M δx(n)`` with ``M = Φ + Γ Kᵀ``.

    Attributes
    ----------
    method : {"zoh", "euler", "rk4"}
        ``zoh``: exact zero-order hold, ``Φ = e^{A Tc}``, ``Γ = ∫₀^Tc e^{A s} ds B``.
        ``euler``: the simulator's ``N = Tc/dt`` forward-Euler steps with ``u``
        held, ``Φ = (I + dt A)^N``, ``Γ = Σ_{i<N} (I + dt A)^i dt B``.
        ``rk4``: ``N`` classical RK4 steps (the simulator's option).
    control_period, dt : float
        ``Tc`` and the integration step, s.
    Phi : ndarray, shape (4, 4)
    Gamma : ndarray, shape (4,)
    M : ndarray, shape (4, 4)
    eigs : tuple of complex
        Eigenvalues ``z`` of ``M``.
    spectral_radius : float
        ``max |z|``; < 1 means the equilibrium is locally asymptotically stable.
    continuous_equivalent : tuple of complex
        ``log(z) / Tc`` (principal branch), 1/s; ``-inf`` real part for ``z = 0``.
    open_loop_spectral_radius : float
        ``max |eig(Φ)|`` (the plant alone with ``u`` held at equilibrium).
    """

    method: str
    control_period: float
    dt: float
    Phi: NDArray[np.float64]
    Gamma: NDArray[np.float64]
    M: NDArray[np.float64]
    eigs: tuple[complex, ...]
    spectral_radius: float
    continuous_equivalent: tuple[complex, ...]
    open_loop_spectral_radius: float


def _steps(control_period: float, dt: float) -> int:
    tc = as_real("control_period", control_period)
    h = as_real("dt", dt)
    if tc <= 0 or h <= 0:
        raise ParameterError("control_period and dt must be positive")
    n = round(tc / h)
    if n < 1 or abs(n * h - tc) > 1e-9 * tc:
        raise ParameterError(f"control_period {tc} s is not a whole number of steps dt = {h} s")
    return n


def period_matrices(
    A: NDArray[np.float64], B: NDArray[np.float64], method: str,
    control_period: float = 0.05, dt: float = 0.005,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(Φ, Γ)`` of one control period with ``u`` held; stacked ``A`` (..., 4, 4) allowed.

    Parameters
    ----------
    A : ndarray, shape (..., 4, 4)
    B : ndarray, shape (..., 4)
    method : {"zoh", "euler", "rk4"}
    control_period, dt : float
        s.
    """
    if method not in DISCRETIZATIONS:
        raise ConfigError(f"unknown discretization {method!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    n = _steps(control_period, dt)
    a = np.asarray(A, dtype=np.float64)
    b = np.asarray(B, dtype=np.float64)[..., :, None]
    nx = a.shape[-1]
    eye = np.broadcast_to(np.eye(nx), a.shape)
    if method == "zoh":
        aug = np.zeros((*a.shape[:-2], nx + 1, nx + 1))
        aug[..., :nx, :nx] = a * control_period
        aug[..., :nx, nx:] = b * control_period
        e = scipy.linalg.expm(aug)
        return e[..., :nx, :nx], e[..., :nx, nx]
    if method == "euler":
        step_phi = eye + dt * a
        step_gam = dt * b
    else:
        ha = dt * a
        ha2 = ha @ ha
        ha3 = ha2 @ ha
        step_phi = eye + ha + ha2 / 2 + ha3 / 6 + (ha3 @ ha) / 24
        step_gam = dt * (eye + ha / 2 + ha2 / 6 + ha3 / 24) @ b
    phi = np.array(eye)
    gam = np.zeros_like(step_gam)
    for _ in range(n):  # x <- S x + g u, n times
        gam = step_phi @ gam + step_gam
        phi = step_phi @ phi
    return phi, gam[..., 0]


def _log_eigs(z: Sequence[complex], tc: float) -> tuple[complex, ...]:
    out = []
    for v in z:
        out.append(complex(-math.inf, 0.0) if v == 0 else cmath.log(v) / tc)
    return tuple(out)


def discretize(
    lin: Linearization, method: str = "zoh", control_period: float = 0.05, dt: float = 0.005
) -> DiscreteMap:
    """Sampled-data map of one control period of a linearization.

    Parameters
    ----------
    lin : Linearization
    method : {"zoh", "euler", "rk4"}
    control_period : float
        ``Tc``, s (0.05).
    dt : float
        Integration step of the ``euler``/``rk4`` maps, s (0.005); unused by ``zoh``.

    Returns
    -------
    DiscreteMap
    """
    phi, gam = period_matrices(np.array(lin.A), np.array(lin.B), method, control_period, dt)
    m = phi + np.outer(gam, lin.K)
    z = _sorted_eigs(np.linalg.eigvals(m))
    return DiscreteMap(
        method=method, control_period=float(control_period), dt=float(dt),
        Phi=_readonly(phi), Gamma=_readonly(gam), M=_readonly(m), eigs=z,
        spectral_radius=float(max(abs(v) for v in z)),
        continuous_equivalent=_log_eigs(z, float(control_period)),
        open_loop_spectral_radius=float(np.max(np.abs(np.linalg.eigvals(phi)))),
    )


# --------------------------------------------------------------------------- fuzzy corners


@dataclass(frozen=True, eq=False)
class CornerResult:
    """Frozen-gain linearization at one corner of the FLR output box.

    Attributes
    ----------
    adjustments : tuple of float
        ``(Δkp1, Δkd1, Δkp2, Δkd2)``, each at ``Δk^l`` or ``Δk^u`` (0 if unused).
    corner : str
        ``"l"``/``"u"``/``"-"`` per output, e.g. ``"uu-l"``... in the same order.
    gains : tuple of float
        Frozen gains ``kp1 + Δkp1`` … .
    paper_worst : bool
        All outputs at ``min(l, u)`` (the paper's worst case).
    eigs : tuple of complex
        Continuous closed-loop eigenvalues, 1/s.
    spectral_radius_zoh, spectral_radius_euler : float
        Of the one-period maps.
    """

    adjustments: tuple[float, float, float, float]
    corner: str
    gains: tuple[float, float, float, float]
    paper_worst: bool
    eigs: tuple[complex, ...]
    spectral_radius_zoh: float
    spectral_radius_euler: float


def fuzzy_corners(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    control_period: float = 0.05,
    dt: float = 0.005,
) -> tuple[CornerResult, ...]:
    """Linearize with the FLR outputs frozen at every corner of their output box.

    Each FLR output is a convex combination of its singletons, so it lies between
    ``min(l, u)`` and ``max(l, u)``. Freezing each in-use output at ``l`` or ``u``
    gives ``2^(2 n_FLR)`` linear loops (16 for ``fuzzy-fuzzy``). This is a
    frozen-gain study, not a proof for time-varying gains. Returns an empty tuple
    for controllers without FLRs.
    """
    spec = _spec(spec)
    if spec.name == "single-pd":
        return ()
    use1, use2 = USES_FLR[spec.name]
    choices: list[list[tuple[str, float]]] = []
    for use, bounds in ((use1, spec.flr1), (use2, spec.flr2)):
        for pair in ((bounds.kp, bounds.kd) if (use and bounds is not None) else (None, None)):
            choices.append([("l", pair[0]), ("u", pair[1])] if pair is not None else [("-", 0.0)])
    if all(len(c) == 1 for c in choices):
        return ()
    base = _base_gains(spec)
    worst = _worst_adjustments(spec)[0]
    p = _plant(plant)
    out = []
    for combo in itertools.product(*choices):
        adj = tuple(v for _, v in combo)
        gains = tuple(b + a for b, a in zip(base, adj, strict=True))
        lin = linearize(spec, p, set_point, gains_override=gains)
        out.append(CornerResult(
            adjustments=adj,  # type: ignore[arg-type]
            corner="".join(c for c, _ in combo),
            gains=gains,  # type: ignore[arg-type]
            paper_worst=all(a == w for a, w in zip(adj, worst, strict=True)),
            eigs=lin.eigs,
            spectral_radius_zoh=discretize(lin, "zoh", control_period, dt).spectral_radius,
            spectral_radius_euler=discretize(lin, "euler", control_period, dt).spectral_radius,
        ))
    return tuple(out)
