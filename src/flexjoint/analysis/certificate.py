"""Stability certificate of the fuzzy loop: Lyapunov LMIs over the FLR gain box.

Whatever the state, each fuzzy regulator's output is a convex combination of its
singletons, so the gains in use always lie in the box

    G = Π [k + min(Δk^l, Δk^u), k + max(Δk^l, Δk^u)]      (one interval per FLR output)

Around the set point the fuzzy loop is therefore a linear system whose matrix moves
inside ``{F(κ) : κ ∈ G}``, arbitrarily fast: ``F(κ) = A + B K(κ)ᵀ`` in continuous
time, ``M(κ) = Φ + Γ K(κ)ᵀ`` for one control period (exact zero-order hold, the
simulator's 10 Euler steps, or RK4), where ``K(κ)`` is the exact gradient of the
cascaded law (gravity and its compensation included) at the equilibrium with the
gains frozen at ``κ``. ``K`` is multi-affine in the four gains (each of degree one;
``kp2 kp1`` and ``kp2 kd1`` products appear through ``x3d``), hence so are ``F`` and
``M``, and so are the Lyapunov LMIs written in Schur form: they hold on the whole
box as soon as they hold at its vertices (``docs/certificate.md``).

* :func:`certify` → :class:`Certificate`: per discretization, a common quadratic
  Lyapunov function with the best decay rate, re-verified with NumPy eigenvalues; a
  brute-force bound from switching sequences; an independent grid check of the
  whole box by a Lipschitz bound; a parameter-dependent (poly-quadratic) Lyapunov
  function for the discrete maps; and, for the simulator's Euler map, a region of
  attraction from the certificate's level sets with the gravity nonlinearity
  bounded (:class:`RegionEstimate`, compared with simulation by
  :func:`compare_region`).
* :func:`certify_batch` — the yes/no test for many gain sets (conservatism study,
  tuners); :class:`CertificateConstraint` / :func:`tuner_constraint` for the safe tuner.
* :func:`certificate_section`, :func:`certificate_markdown` — the section of the
  ``flexjoint reproduce`` report.

Solving needs the optional extra ``flexjoint[certify]`` (CVXPY with Clarabel; SCS is
the fallback).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_real
from ..controllers import GAIN_FIELDS, USES_FLR, ControllerSpec, controller_mode
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams
from ._lmi import (
    INSTALL_HINT,
    LyapunovSolution,
    common_lyapunov,
    continuous_rates,
    discrete_rates,
    necessary_condition,
    parameter_dependent_lyapunov,
    solver_label,
    solver_order,
    switching_lower_bound,
)
from ._symbolic import equilibrium_jacobian_functions, symbolic_model
from .fast import _cascade_period
from .linear import _plant, _spec, _steps

__all__ = [
    "CERTIFY_DISCRETIZATIONS",
    "DEFAULT_DISCRETIZATIONS",
    "INSTALL_HINT",
    "LOCAL_SCALES",
    "BatchCertificate",
    "Certificate",
    "CertificateConstraint",
    "CertificateResult",
    "CertificateSection",
    "GainBox",
    "GridCheck",
    "LocalCertificate",
    "ParameterDependentResult",
    "RegionComparison",
    "RegionEstimate",
    "certificate_markdown",
    "certificate_section",
    "certify",
    "certify_batch",
    "certify_local",
    "compare_region",
    "family_matrices",
    "flr_output_range",
    "gain_box",
    "multiaffine_degrees",
    "tuner_constraint",
]

#: Maps a certificate can be computed for.
CERTIFY_DISCRETIZATIONS: tuple[str, ...] = ("continuous", "zoh", "euler", "rk4")
#: What ``discretization="all"`` means.
DEFAULT_DISCRETIZATIONS: tuple[str, ...] = ("continuous", "zoh", "euler")
#: The four FLR outputs, in gain order.
OUTPUTS: tuple[str, str, str, str] = ("dkp1", "dkd1", "dkp2", "dkd2")
_GAINS = ("kp1", "kd1", "kp2", "kd2")
#: Relative tolerance for calling a vertex binding.
_BINDING_TOL = 1e-3


def _discretizations(value: str | Sequence[str]) -> tuple[str, ...]:
    if isinstance(value, str):
        if value == "all":
            return DEFAULT_DISCRETIZATIONS
        items: Sequence[str] = (value,)
    else:
        items = tuple(value)
    out: list[str] = []
    for v in items:
        if v == "all":
            out.extend(d for d in DEFAULT_DISCRETIZATIONS if d not in out)
            continue
        if v not in CERTIFY_DISCRETIZATIONS:
            raise ConfigError(
                f"unknown discretization {v!r}; choose one of {', '.join(CERTIFY_DISCRETIZATIONS)} or all"
            )
        if v not in out:
            out.append(v)
    if not out:
        raise ConfigError("give at least one discretization")
    return tuple(out)


def _kind(disc: str) -> str:
    return "continuous" if disc == "continuous" else "discrete"


# --------------------------------------------------------------------------- the gain box


@dataclass(frozen=True, eq=False)
class GainBox:
    """The box of gains a fuzzy cascade can use, and its vertices.

    Attributes
    ----------
    controller : str
    base : (float, float, float, float)
        ``kp1, kd1, kp2, kd2``.
    bounds : tuple of ((float, float) or None)
        ``(Δk^l, Δk^u)`` of each output ``Δkp1, Δkd1, Δkp2, Δkd2``; None where the
        controller uses no regulator.
    lower, upper : (float, float, float, float)
        ``base + min(l, u)`` and ``base + max(l, u)`` (``base`` where unused).
    vertices : ndarray, shape (V, 4)
        The distinct vertices (``V = 2^d`` for ``d`` non-degenerate intervals).
    labels : tuple of str
        One per vertex: ``l``/``u`` for each output at its ``Δk^l``/``Δk^u`` bound,
        ``-`` for a fixed gain (e.g. ``"ulul"``, ``"ul--"``).
    """

    controller: str
    base: tuple[float, float, float, float]
    bounds: tuple[tuple[float, float] | None, ...]
    lower: tuple[float, float, float, float]
    upper: tuple[float, float, float, float]
    vertices: NDArray[np.float64]
    labels: tuple[str, ...]

    @property
    def centre(self) -> NDArray[np.float64]:
        """Midpoint of the box (the zero-error gains with the default symmetric FLR domains)."""
        return 0.5 * (np.array(self.lower) + np.array(self.upper))

    @property
    def free(self) -> NDArray[np.bool_]:
        """Which of the four gains vary."""
        return np.array(self.upper) > np.array(self.lower)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {
            "controller": self.controller, "base": list(self.base),
            "lower": list(self.lower), "upper": list(self.upper),
            "vertices": {lab: v.tolist() for lab, v in zip(self.labels, self.vertices, strict=True)},
        }


def _output_bounds(spec: ControllerSpec) -> tuple[tuple[float, float] | None, ...]:
    use1, use2 = USES_FLR[spec.name]
    out: list[tuple[float, float] | None] = []
    for use, b in ((use1, spec.flr1), (use2, spec.flr2)):
        if use and b is not None:
            out += [b.kp, b.kd]
        else:
            out += [None, None]
    return tuple(out)


def gain_box(spec: ControllerSpec) -> GainBox:
    """The gain box ``G`` of a cascaded controller (a single point for ``pd-pd``).

    Raises
    ------
    ConfigError
        For ``single-pd`` (the certificate is about the cascade) or missing gains.
    """
    spec = _spec(spec)
    if spec.name == "single-pd":
        raise ConfigError("the stability certificate is for the cascaded controllers (pd-pd and the fuzzy ones), "
                          "not single-pd")
    base = tuple(float(getattr(spec, g)) for g in _GAINS)
    bounds = _output_bounds(spec)
    choices: list[list[tuple[str, float]]] = []
    for b in bounds:
        if b is None:
            choices.append([("-", 0.0)])
        elif b[0] == b[1]:
            choices.append([("-", b[0])])
        else:
            choices.append([("l", b[0]), ("u", b[1])])
    labels, verts = [], []
    for combo in itertools.product(*choices):
        labels.append("".join(c for c, _ in combo))
        verts.append([g + d for g, (_, d) in zip(base, combo, strict=True)])
    v = np.array(verts, dtype=np.float64)
    v.setflags(write=False)
    lo = tuple(float(x) for x in v.min(axis=0))
    hi = tuple(float(x) for x in v.max(axis=0))
    return GainBox(controller=spec.name, base=base, bounds=bounds,  # type: ignore[arg-type]
                   lower=lo, upper=hi, vertices=v, labels=tuple(labels))  # type: ignore[arg-type]


def _batch_vertices(controller: str, gains: NDArray[np.float64]) -> tuple[NDArray[np.float64], tuple[str, ...]]:
    """Vertex gains ``(B, V, 4)`` of packed gain rows; ``V = 4^(FLRs in use)``, labels in :func:`gain_box` order."""
    use1, use2 = USES_FLR[controller]
    cols: list[tuple[int, int] | None] = []
    for use, at in ((use1, 4), (use2, 8)):
        cols += [(at, at + 1), (at + 2, at + 3)] if use else [None, None]
    choices = [[("l", c[0]), ("u", c[1])] if c is not None else [("-", -1)] for c in cols]
    combos = list(itertools.product(*choices))
    out = np.repeat(gains[:, None, 0:4], len(combos), axis=1).copy()
    for k, combo in enumerate(combos):
        for i, (_, col) in enumerate(combo):
            if col >= 0:
                out[:, k, i] += gains[:, col]
    return out, tuple("".join(c for c, _ in combo) for combo in combos)


# --------------------------------------------------------------------------- the matrices


@lru_cache(maxsize=1)
def multiaffine_degrees() -> dict[str, dict[str, int]]:
    """Degree of the closed-loop gradient ``K`` in each gain, from the symbolic model.

    Returns ``{"K1": {"kp1": 1, …}, …}`` (``K_j = ∂u/∂x_j`` at the equilibrium). The
    certificate's vertex argument needs every degree ``≤ 1`` and ``A``, ``B`` free of
    the gains; :func:`certify` checks this before it uses the vertices.
    """
    import sympy as sp

    sm = symbolic_model()
    sub = sm.equilibrium_subs()
    out: dict[str, dict[str, int]] = {}
    for j, v in enumerate(sm.x):
        expr = sp.expand(sm.u_cascade.diff(v).subs(sub).subs(sm.x1d, sm.x1e))
        out[f"K{j + 1}"] = {str(g): int(sp.degree(expr, g)) for g in sm.gains}
    plant_free = not any(
        e.has(g) for e in (*sm.f.jacobian(list(sm.x)), *sm.f.diff(sm.u)) for g in sm.gains
    )
    out["A,B"] = {str(g): 0 if plant_free else 1 for g in sm.gains}
    return out


def _check_multiaffine() -> None:
    bad = [f"{k}: {g}" for k, row in multiaffine_degrees().items() for g, d in row.items()
           if d > (0 if k == "A,B" else 1)]
    if bad:  # pragma: no cover - structural guarantee of the control law
        raise RuntimeError(f"the closed loop is not multi-affine in the gains ({', '.join(bad)}); "
                           "the vertex certificate does not apply")


@lru_cache(maxsize=1)
def _gain_jacobian() -> Any:
    """``∂K_j/∂κ_i`` as a function ``(x1e, kp1, kd1, kp2, kd2, *plant) -> (..., 16)``, ``[i, j]`` row-major."""
    from ._symbolic import _vector_function

    sm = symbolic_model()
    sub = sm.equilibrium_subs()
    k = [sm.u_cascade.diff(v).subs(sub).subs(sm.x1d, sm.x1e) for v in sm.x]
    exprs = [kj.diff(g) for g in sm.gains for kj in k]
    return _vector_function(exprs, (sm.x1e, *sm.gains, *sm.params))


def _plant_pair(
    p: PlantParams, x1e: float, disc: str, control_period: float, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(A, B)`` (continuous) or ``(Φ, Γ)`` (one control period) at the equilibrium."""
    pa = tuple(float(v) for v in p.to_array())
    if disc == "continuous":
        fns = equilibrium_jacobian_functions()
        return fns.A(x1e, *pa).reshape(4, 4), fns.B(x1e, *pa).reshape(4)
    _steps(control_period, dt)
    return _cascade_period(pa, float(x1e), disc, float(control_period), float(dt))


def _k_rows(p: PlantParams, x1e: float, gains: NDArray[np.float64]) -> NDArray[np.float64]:
    fns = equilibrium_jacobian_functions()
    pa = p.to_array()
    return fns.K_cascade(x1e, gains[..., 0], gains[..., 1], gains[..., 2], gains[..., 3], *pa)


def family_matrices(
    gains: ArrayLike,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    discretization: str = "euler",
    *,
    control_period: float = 0.05,
    dt: float = 0.005,
) -> NDArray[np.float64]:
    """Closed-loop matrices of the cascade with the gains frozen, ``(..., 4, 4)``.

    ``A + B K(κ)ᵀ`` (``continuous``) or ``Φ + Γ K(κ)ᵀ`` (one control period: ``zoh``,
    ``euler``, ``rk4``) at the equilibrium of ``set_point``, for gains ``κ = (kp1, kd1,
    kp2, kd2)`` of shape ``(..., 4)``. The same matrices as
    :func:`flexjoint.analysis.linearize` / :func:`flexjoint.analysis.discretize` with
    ``gains_override``.
    """
    (disc,) = _discretizations(discretization)
    p = _plant(plant)
    x1e = as_real("set_point", set_point)
    g = np.asarray(gains, dtype=np.float64)
    if g.shape[-1:] != (4,) or not np.all(np.isfinite(g)):
        raise ParameterError(f"gains must be finite with last dimension 4 (kp1, kd1, kp2, kd2), got {g.shape}")
    f0, b = _plant_pair(p, x1e, disc, control_period, dt)
    k = _k_rows(p, x1e, g)
    return f0 + b[:, None] * k[..., None, :]


# --------------------------------------------------------------------------- result objects


@dataclass(frozen=True, eq=False)
class GridCheck:
    """An independent check of the whole box: a grid of cells with a Lipschitz bound.

    For a cell with centre ``c`` and half-widths ``h``, ``F(κ) - F(c) = b (K(κ) - K(c))ᵀ``
    and ``|K_j(κ) - K_j(c)| ≤ Σ_i max_cell |∂K_j/∂κ_i| h_i`` (the partial derivatives are
    affine in the other gains, so their maxima over the cell sit at its corners). In
    the ``P``-norm, with ``P = L Lᵀ``:

    * discrete: ``‖M(κ)‖_P ≤ ‖M(c)‖_P + ‖Lᵀ Γ‖ ‖|L⁻¹| Δ‖``;
    * continuous: ``α(κ) ≥ α(c) - ‖Lᵀ B‖ ‖|L⁻¹| Δ‖`` (Weyl's inequality).

    Cells whose bound does not prove the level are split in two along every free
    axis, until every cell proves it or the budget is spent. This does not use the
    multi-affine vertex argument, so it confirms it.

    Attributes
    ----------
    covered : bool
        Every cell of the final partition proves the level: the whole box is
        certified by this bound alone.
    bound : float
        The weakest cell bound of the final partition: an upper bound of
        ``sup_G ‖M(κ)‖_P`` (discrete) or a lower bound of ``inf_G α(κ)`` (continuous,
        1/s) when ``covered``.
    cells : int
        Cells evaluated.
    leaves : int
        Cells of the final partition.
    depth : int
        Deepest refinement (a cell of depth ``k`` is ``2^-k`` of the box per free axis).
    centres_verified : bool
        Every cell centre satisfies the LMI (NumPy eigenvalues).
    """

    covered: bool
    bound: float
    cells: int
    leaves: int
    depth: int
    centres_verified: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {"covered": self.covered, "bound": _num(self.bound), "cells": self.cells,
                "leaves": self.leaves, "depth": self.depth, "centres_verified": self.centres_verified}


@dataclass(frozen=True, eq=False)
class ParameterDependentResult:
    """A parameter-dependent Lyapunov function ``V(x, κ) = xᵀ P(κ) x`` (discrete maps).

    ``P(κ) = Σ_v w_v(κ) P_v`` with the multilinear weights of ``κ`` in the box
    (multi-affine in the gains). It contracts by ``contraction`` per control period
    whatever the gains do from one period to the next (see
    :func:`flexjoint.analysis._lmi.parameter_dependent_lyapunov`).

    Attributes
    ----------
    certified : bool
    contraction : float or None
        ``max_{i,j} r_ij`` (NumPy-verified); None when none was found.
    decay_rate : float or None
        ``-ln(contraction) / Tc``, 1/s.
    binding_pair : (str, str) or None
        The vertex pair ``(from, to)`` where it is attained.
    P : ndarray, shape (V, 4, 4) or None
    solver : str or None
    solves : int
    """

    certified: bool
    contraction: float | None
    decay_rate: float | None
    binding_pair: tuple[str, str] | None
    P: NDArray[np.float64] | None
    solver: str | None
    solves: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form (``P`` keyed by vertex label is left to the caller)."""
        return {"certified": self.certified, "contraction": _num(self.contraction),
                "decay_rate": _num(self.decay_rate),
                "binding_pair": None if self.binding_pair is None else list(self.binding_pair),
                "solver": self.solver}


@dataclass(frozen=True, eq=False)
class RegionEstimate:
    """Region of attraction of the simulated (Euler) sampled-data loop, from the certificate.

    The ellipsoid ``{x : ‖x - x*‖_P < level}`` of the quadratic certificate, with the
    gravity nonlinearity bounded (see ``docs/certificate.md`` §5): from every state in
    it, the state at the next control instant is again in it and closer in the
    ``P``-norm by at least the factor ``contraction``, for *any* gains in the box
    (whatever the regulators do inside their bounds), so the loop converges to ``x*``.

    Attributes
    ----------
    level : float
        Radius in the ``P``-norm (``inf``: the whole state space).
    is_global : bool
    contraction : float
        Guaranteed contraction per control period inside the region (< 1).
    P : ndarray, shape (4, 4)
    equilibrium : ndarray, shape (4,)
    extents : ndarray, shape (4,)
        Largest ``|x_i - x*_i|`` in the region (rad, rad/s).
    """

    level: float
    is_global: bool
    contraction: float
    P: NDArray[np.float64]
    equilibrium: NDArray[np.float64]
    extents: NDArray[np.float64]

    def contains(self, x: ArrayLike) -> NDArray[np.bool_]:
        """Whether states ``x`` (shape (..., 4)) lie in the region."""
        d = np.asarray(x, dtype=np.float64) - self.equilibrium
        return np.asarray(np.einsum("...i,ij,...j->...", d, self.P, d) < self.level**2)

    def slice_extents(self, axes: Sequence[str] = ("x1", "x2")) -> NDArray[np.float64]:
        """Half-widths of the region's slice through ``x*`` in two state components."""
        from .roa import STATE_NAMES

        idx = [STATE_NAMES.index(a) for a in axes]
        sub = self.P[np.ix_(idx, idx)]
        return np.asarray(self.level * np.sqrt(np.diag(np.linalg.inv(sub))))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {"level": _num(self.level), "global": self.is_global, "contraction": _num(self.contraction),
                "equilibrium": self.equilibrium.tolist(), "extents": [_num(v) for v in self.extents],
                "slice_x1_x2_extents": [_num(v) for v in self.slice_extents()]}


@dataclass(frozen=True, eq=False)
class CertificateResult:
    """The certificate for one discretization.

    Attributes
    ----------
    discretization : {"continuous", "zoh", "euler", "rk4"}
    certified : bool
        The LMI holds at every vertex of the gain box (hence on the whole box) and at
        every grid point checked, as re-verified with NumPy eigenvalues.
    decay_rate : float or None
        Certified decay rate ``α`` (1/s): ``‖x(t) - x*‖_P ≤ e^{-α t} ‖x(0) - x*‖_P`` to
        first order (continuous), or ``-ln(contraction) / Tc`` (discrete). None when
        not certified.
    contraction : float or None
        Discrete: ``max_v ‖M_v‖_P`` per control period (may be ≥ 1 when not certified).
    max_vertex_spectral_radius : float or None
        Discrete: largest spectral radius of the frozen-gain map over the vertices
        (≥ 1 rules out every Lyapunov function). None for ``continuous``.
    max_vertex_real_part : float or None
        Continuous: largest real part of the vertex eigenvalues, 1/s. None otherwise.
    binding_vertex : str or None
        Vertex label where the certified rate is attained (the worst vertex).
    binding_vertices : tuple of str
        Every vertex within 0.1 % of it.
    vertex_rates : dict of str to float
        Per vertex: ``‖M_v‖_P`` (discrete) or ``α_v`` (continuous).
    P : ndarray, shape (4, 4) or None
        The Lyapunov matrix (state coordinates ``x - x*``; smallest eigenvalue 1).
    switching_bound : float or None
        Discrete: brute-force lower bound of the joint spectral radius over products of
        up to three vertex maps; no Lyapunov function can prove less.
    switching_sequence : tuple of str
        The vertex sequence attaining it.
    grid : GridCheck or None
    parameter_dependent : ParameterDependentResult or None
    region : RegionEstimate or None
        Euler only, when certified.
    flr_aware : LocalCertificate or None
        Euler only, controllers with a regulator: the certificate with the
        regulators' own outputs (:func:`certify_local`).
    method : str
        What was solved and what it proves.
    solver : str or None
    reason : str
        Why it is not certified (empty when certified).
    """

    discretization: str
    certified: bool
    decay_rate: float | None
    contraction: float | None
    max_vertex_spectral_radius: float | None
    max_vertex_real_part: float | None
    binding_vertex: str | None
    binding_vertices: tuple[str, ...]
    vertex_rates: dict[str, float]
    P: NDArray[np.float64] | None
    switching_bound: float | None
    switching_sequence: tuple[str, ...]
    grid: GridCheck | None
    parameter_dependent: ParameterDependentResult | None
    region: RegionEstimate | None
    flr_aware: LocalCertificate | None
    method: str
    solver: str | None
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """The ``certificate[discretization]`` object of ``flexjoint analyze --certify --json``."""
        return {
            "certified": self.certified,
            "decay_rate": _num(self.decay_rate),
            "max_vertex_spectral_radius": _num(self.max_vertex_spectral_radius),
            "binding_vertex": self.binding_vertex,
            "method": self.method,
            "solver": self.solver,
            "contraction": _num(self.contraction),
            "max_vertex_real_part": _num(self.max_vertex_real_part),
            "binding_vertices": list(self.binding_vertices),
            "vertex_rates": {k: _num(v) for k, v in self.vertex_rates.items()},
            "P": None if self.P is None else self.P.tolist(),
            "switching_bound": _num(self.switching_bound),
            "switching_sequence": list(self.switching_sequence),
            "grid": None if self.grid is None else self.grid.to_dict(),
            "parameter_dependent": None if self.parameter_dependent is None else self.parameter_dependent.to_dict(),
            "region_of_attraction": None if self.region is None else self.region.to_dict(),
            "flr_aware": None if self.flr_aware is None else self.flr_aware.to_dict(),
            "reason": self.reason,
        }


@dataclass(frozen=True, eq=False)
class Certificate:
    """Certificates of one controller at one set point (:func:`certify`).

    Attributes
    ----------
    controller : str
    set_point : float
        rad.
    plant : PlantParams
    control_period, dt : float
        s.
    box : GainBox
    results : dict of str to CertificateResult
        Keyed by discretization, in the order asked.
    """

    controller: str
    set_point: float
    plant: PlantParams
    control_period: float
    dt: float
    box: GainBox
    results: dict[str, CertificateResult] = field(default_factory=dict)

    def __getitem__(self, discretization: str) -> CertificateResult:
        try:
            return self.results[discretization]
        except KeyError:
            raise ConfigError(f"no certificate for {discretization!r}; computed: {', '.join(self.results)}") from None

    def to_json(self) -> dict[str, Any]:
        """``{discretization: {...}}``: the ``certificate`` key of ``flexjoint analyze --certify --json``."""
        return {k: r.to_dict() for k, r in self.results.items()}

    def summary(self) -> str:
        """A readable account."""
        b = self.box
        lines = [
            f"Stability certificate: controller {self.controller}, set point x1d = {self.set_point:g} rad",
            "   gain box (kp1, kd1, kp2, kd2): "
            + ", ".join(f"[{lo:.6g}, {hi:.6g}]" for lo, hi in zip(b.lower, b.upper, strict=True))
            + f"  ({len(b.labels)} vertices)",
        ]
        for disc, r in self.results.items():
            head = f"   {disc:>10}: " + ("CERTIFIED" if r.certified else "not certified")
            if r.decay_rate is not None:
                head += f", decay rate {r.decay_rate:.4g} 1/s"
            if r.contraction is not None:
                head += f", contraction {r.contraction:.6f} per period"
            if r.max_vertex_spectral_radius is not None:
                head += f", max vertex spectral radius {r.max_vertex_spectral_radius:.6f}"
            if r.max_vertex_real_part is not None:
                head += f", max vertex real part {r.max_vertex_real_part:.4g} 1/s"
            lines.append(head)
            if r.binding_vertex is not None:
                lines.append(f"{'':15}binding vertex {r.binding_vertex}"
                             + (f" (also {', '.join(v for v in r.binding_vertices if v != r.binding_vertex)})"
                                if len(r.binding_vertices) > 1 else ""))
            if r.switching_bound is not None:
                lines.append(f"{'':15}switching lower bound {r.switching_bound:.6f} "
                             f"({' -> '.join(r.switching_sequence)})")
            if r.grid is not None:
                lines.append(f"{'':15}grid check: {'covers the box' if r.grid.covered else 'does NOT cover the box'}"
                             f", bound {r.grid.bound:.6g} over {r.grid.leaves} cells")
            pd = r.parameter_dependent
            if pd is not None:
                lines.append(f"{'':15}parameter-dependent V: "
                             + (f"contraction {pd.contraction:.6f}, decay rate {pd.decay_rate:.4g} 1/s"
                                if pd.certified and pd.contraction is not None and pd.decay_rate is not None
                                else "not found"))
            if r.region is not None:
                lines.append(f"{'':15}region of attraction (any regulator within the bounds): "
                             + _region_text(r.region))
            loc = r.flr_aware
            if loc is not None:
                if loc.certified and loc.region is not None and loc.contraction is not None:
                    same = r.region is not None and loc.region is r.region
                    lines.append(f"{'':15}with the regulators' own outputs: "
                                 + ("the same (the best input rectangle is the whole domain)" if same else
                                    f"input rectangle λ = {loc.scale:g}, contraction {loc.contraction:.6f}, "
                                    + _region_text(loc.region)))
                else:
                    lines.append(f"{'':15}with the regulators' own outputs: not certified at any input rectangle")
            if r.reason:
                lines.append(f"{'':15}{r.reason}")
            if r.solver:
                lines.append(f"{'':15}solver {r.solver}")
        return "\n".join(lines)


def _region_text(reg: RegionEstimate) -> str:
    if reg.is_global:
        return "the whole state space"
    e = reg.extents
    sl = reg.slice_extents()
    return (f"||x - x*||_P < {reg.level:.4g}, i.e. |x1 - x1*| <= {e[0]:.3g} rad, |x2| <= {e[1]:.3g} rad/s, "
            f"|x3 - x3*| <= {e[2]:.3g} rad, |x4| <= {e[3]:.3g} rad/s; its slice at x3 = x3*, x4 = 0: "
            f"|x1 - x1*| <= {sl[0]:.3g} rad, |x2| <= {sl[1]:.3g} rad/s")


def _num(v: float | None) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


# --------------------------------------------------------------------------- grid check


def _grid_check(
    kind: str, f0: NDArray[np.float64], b: NDArray[np.float64], P: NDArray[np.float64],
    lower: NDArray[np.float64], upper: NDArray[np.float64], k_of: Any, dk_of: Any, level: float,
    goal: float, *, max_cells: int = 60_000, max_depth: int = 8,
) -> GridCheck:
    """Adaptive Lipschitz-bound grid over the gain box (see :class:`GridCheck`).

    Cells are split until their bound reaches ``goal`` (between the vertex rate and
    ``level``, so that the bound says something beyond "just below the level") or the
    budget is spent; the box is covered when every final cell proves ``level``.
    """
    L = np.linalg.cholesky(0.5 * (P + P.T))
    lt, li = L.T, np.linalg.inv(L)
    lti = li.T
    bt = float(np.linalg.norm(lt @ b))
    abs_li = np.abs(li)
    free = upper > lower
    nfree = int(free.sum())
    offsets = np.array(list(itertools.product((-1.0, 1.0), repeat=4)))[:, :]
    offsets = offsets * free[None, :]
    offsets = np.unique(offsets, axis=0)
    centres = (0.5 * (lower + upper))[None, :]
    half = 0.5 * (upper - lower)
    cells = leaves = depth = 0
    worst = -math.inf if kind == "discrete" else math.inf
    centres_ok = True
    covered = True
    while centres.shape[0]:
        cells += centres.shape[0]
        k_c = k_of(centres)
        f_c = f0[None] + b[None, :, None] * k_c[:, None, :]
        ft = lt[None] @ f_c @ lti[None]
        if kind == "discrete":
            value = np.sqrt(np.maximum(np.linalg.eigvalsh(np.swapaxes(ft, -1, -2) @ ft)[:, -1], 0.0))
            centres_ok &= bool(np.all(value < level))
        else:
            value = -0.5 * np.linalg.eigvalsh(ft + np.swapaxes(ft, -1, -2))[:, -1]
            centres_ok &= bool(np.all(value > level))
        dmax = np.zeros((centres.shape[0], 4, 4))
        for off in offsets:
            d = np.abs(dk_of(centres + off[None, :] * half[None, :]))
            dmax = np.maximum(dmax, d)
        delta = np.einsum("cij,i->cj", dmax, half)
        pert = bt * np.linalg.norm(delta @ abs_li.T, axis=1)
        bound = value + pert if kind == "discrete" else value - pert
        ok = bound < goal if kind == "discrete" else bound > goal
        if np.any(ok):
            worst = max(worst, float(np.max(bound[ok]))) if kind == "discrete" else min(worst, float(np.min(bound[ok])))
            leaves += int(ok.sum())
        bad = centres[~ok]
        if bad.shape[0] == 0:
            break
        n_next = bad.shape[0] * offsets.shape[0]
        if depth >= max_depth or cells + n_next > max_cells or nfree == 0:
            rest = bound[~ok]
            worst = max(worst, float(np.max(rest))) if kind == "discrete" else min(worst, float(np.min(rest)))
            covered = bool(np.all(rest < level)) if kind == "discrete" else bool(np.all(rest > level))
            leaves += bad.shape[0]
            break
        half = half / 2
        centres = (bad[:, None, :] + offsets[None, :, :] * half[None, None, :]).reshape(-1, 4)
        depth += 1
    return GridCheck(covered=covered, bound=worst, cells=cells, leaves=leaves, depth=depth,
                     centres_verified=centres_ok)


# --------------------------------------------------------------------------- region of attraction


def _euler_region(
    P: NDArray[np.float64], contraction: float, vertex_gains: NDArray[np.float64], p: PlantParams,
    x1e: float, control_period: float, dt: float, equilibrium_x: NDArray[np.float64],
) -> RegionEstimate | None:
    """Largest level set of ``‖δ‖_P`` on which the nonlinear Euler map provably contracts.

    With ``ψ(δ) = cos(x1* + δ) - cos x1* + sin(x1*) δ`` (``|ψ| ≤ δ²/2`` and
    ``|ψ| ≤ min(|δ|, 2) + |sin x1*| |δ|``), the exact deviation after the ``N`` Euler
    steps of one period is
    ``δ_N = M(κ) δ_0 + Γ c_κ ψ(δ1_0) - dt (m g l / I_l) Σ_j S^{N-1-j} e2 ψ(δ1_j)``, with
    ``S = I + dt A``, ``c_κ = (1 + κ3/k) m g l`` (the cos terms of the law) and ``δ1_j``
    the link-angle deviation after ``j`` steps. Bounding ``|δ1_j|`` step by step
    and the remainder in the ``P``-norm gives ``‖δ_N‖_P ≤ θ(s) s`` for ``‖δ_0‖_P ≤ s``;
    the region is ``s < s*`` with ``θ < 1`` on all of ``(0, s*]``.
    """
    fns = equilibrium_jacobian_functions()
    pa = p.to_array()
    A = fns.A(x1e, *pa).reshape(4, 4)
    B = fns.B(x1e, *pa).reshape(4)
    n = _steps(control_period, dt)
    S = np.eye(4) + dt * A
    s_pow = [np.eye(4)]
    g_j = [np.zeros(4)]
    for _ in range(n):
        g_j.append(S @ g_j[-1] + dt * B)
        s_pow.append(S @ s_pow[-1])
    kv = _k_rows(p, x1e, vertex_gains)
    Ps = 0.5 * (P + P.T)
    L = np.linalg.cholesky(Ps)
    lt = L.T
    pinv = np.linalg.inv(Ps)
    sig1 = math.sqrt(pinv[0, 0])
    m_j = [sig1]
    for j in range(1, n):
        rows = s_pow[j][0][None, :] + g_j[j][0] * kv  # e1ᵀ M_j(v) for every vertex
        m_j.append(float(np.sqrt(np.max(np.einsum("vi,ij,vj->v", rows, pinv, rows)))))
    c_max = p.mgl * float(np.max(np.abs(1.0 + vertex_gains[:, 2] / p.k)))
    g1 = [abs(float(g_j[j][0])) for j in range(n)]
    s01 = [abs(float(s_pow[mm][0, 1])) for mm in range(n)]
    n_gam = float(np.linalg.norm(lt @ g_j[n]))
    n_s = [float(np.linalg.norm(lt @ s_pow[n - 1 - j][:, 1])) for j in range(n)]
    grav = dt * p.mgl / p.I_l
    sn = abs(math.sin(x1e))

    def q(a: NDArray[np.float64], mode: str) -> NDArray[np.float64]:
        if mode == "quad":
            return 0.5 * a * a
        if mode == "lin":
            return 2.0 + sn * a
        return np.minimum(0.5 * a * a, np.minimum(a, 2.0) + sn * a)

    def remainder(s: NDArray[np.float64], mode: str) -> NDArray[np.float64]:
        a = [sig1 * s]
        for j in range(1, n):
            acc = m_j[j] * s + g1[j] * c_max * q(a[0], mode)
            for i in range(j):
                acc = acc + grav * s01[j - 1 - i] * q(a[i], mode)
            a.append(acc)
        out = c_max * n_gam * q(a[0], mode)
        for j in range(n):
            out = out + grav * n_s[j] * q(a[j], mode)
        return np.asarray(out)

    if not (contraction < 1):
        return None
    s0 = 1e-3 / sig1
    for _ in range(80):
        if contraction + float(remainder(np.array([s0]), "quad")[0]) / s0 < 1:
            break
        s0 /= 2
    else:  # pragma: no cover - the quadratic remainder vanishes as s -> 0
        return None
    theta0 = contraction + float(remainder(np.array([s0]), "quad")[0]) / s0
    ratio, span = 1.01, 1e10
    grid = np.asarray(s0 * ratio ** np.arange(int(math.log(span) / math.log(ratio)) + 2), dtype=np.float64)
    rem = remainder(grid, "full")
    theta = contraction + rem[1:] / grid[:-1]  # bound on [s_k, s_k+1]
    fail = np.nonzero(theta >= 1)[0]
    if fail.size:
        k = int(fail[0])
        level = float(grid[k])
        worst = float(max(theta0, np.max(theta[:k]) if k else theta0))
        is_global = False
    else:
        s_big = float(grid[-1])
        tail = contraction + float(remainder(np.array([s_big]), "lin")[0]) / s_big
        worst = float(max(theta0, float(np.max(theta))))
        if tail < 1:
            level, is_global, worst = math.inf, True, max(worst, tail)
        else:
            level, is_global = s_big, False
    ext = level * np.sqrt(np.diag(pinv)) if math.isfinite(level) else np.full(4, np.inf)
    eq = np.array(equilibrium_x, dtype=np.float64)
    for arr in (ext, eq):
        arr.setflags(write=False)
    return RegionEstimate(level=level, is_global=is_global, contraction=worst, P=P, equilibrium=eq, extents=ext)


def _best_region(
    mats: NDArray[np.float64], P: NDArray[np.float64], contraction: float, vertex_gains: NDArray[np.float64],
    p: PlantParams, x1e: float, control_period: float, dt: float, equilibrium_x: NDArray[np.float64],
    solver: str | None,
) -> RegionEstimate | None:
    """:func:`_euler_region` of the decay-optimal ``P`` and of ``P`` re-solved at looser contractions.

    The ``P`` with the fastest decay is often badly conditioned, which makes the
    gravity remainder large in its norm. The LMI is also solved at the contractions
    ``r* + f (1 - r*)``, ``f = 0.2 … 0.8``; the estimate whose ``(x1, x2)`` slice has
    the largest area is kept (every one of them is a valid region).
    """
    cands = [(P, contraction)]
    for f in (0.2, 0.4, 0.6, 0.8):
        sol = common_lyapunov(mats, "discrete", level=contraction + f * (1 - contraction), optimize=False,
                              solver=solver)
        if sol.found and sol.P is not None:
            cands.append((sol.P, sol.rate))
    best: RegionEstimate | None = None
    best_area = -1.0
    for Pc, rc in cands:
        reg = _euler_region(Pc, rc, vertex_gains, p, x1e, control_period, dt, equilibrium_x)
        if reg is None:
            continue
        area = math.inf if reg.is_global else float(np.prod(reg.slice_extents()))
        if area > best_area:
            best, best_area = reg, area
    return best


@dataclass(frozen=True, eq=False)
class RegionComparison:
    """The certificate's region of attraction against the simulated one (one grid slice).

    Attributes
    ----------
    axes : (str, str)
    ranges : ((float, float), (float, float))
        The simulated window, absolute values.
    points : int
        Grid points simulated.
    inside : int
        Grid points in the estimate's slice.
    inside_converged : int
        Of those, how many converge in simulation (all of them if the estimate is sound).
    converged : int
        Grid points that converge in simulation.
    captured : float
        ``inside / converged``: the share of the simulated region (in this window)
        that the estimate proves.
    """

    axes: tuple[str, str]
    ranges: tuple[tuple[float, float], tuple[float, float]]
    points: int
    inside: int
    inside_converged: int
    converged: int
    captured: float

    @property
    def sound(self) -> bool:
        """Every grid point in the estimate converges in simulation."""
        return self.inside_converged == self.inside

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {"axes": list(self.axes), "ranges": [list(r) for r in self.ranges], "points": self.points,
                "inside": self.inside, "inside_converged": self.inside_converged, "converged": self.converged,
                "captured": _num(self.captured), "sound": self.sound}


def compare_region(
    spec: ControllerSpec,
    region: RegionEstimate,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    axes: Sequence[str] = ("x1", "x2"),
    n: int = 61,
    scale: float = 1.5,
    config: Any = None,
) -> RegionComparison:
    """Simulate a grid slice around the estimate (:func:`~flexjoint.analysis.region_of_attraction`).

    The window is ``x* ± scale × (half-widths of the estimate's slice)`` in the two
    components (the other two start at equilibrium, as in the estimate's slice); for a
    global estimate ``x* ± (π rad, 10 rad/s)``.
    """
    from .roa import STATE_NAMES, region_of_attraction

    if isinstance(axes, str) or len(axes) != 2:
        raise ConfigError(f"axes must be two state names, got {axes!r}")
    ax = (str(axes[0]), str(axes[1]))
    half = region.slice_extents(ax) * float(scale)
    idx = [STATE_NAMES.index(a) for a in ax]
    if not np.all(np.isfinite(half)):
        half = np.array([math.pi if a in ("x1", "x3") else 10.0 for a in ax])
    rng = tuple((float(region.equilibrium[i] - h), float(region.equilibrium[i] + h)) for i, h in zip(idx, half,
                                                                                                      strict=True))
    roa = region_of_attraction(spec, plant, axes=ax, ranges=rng, n=n, set_point=set_point, config=config)
    g0, g1 = np.meshgrid(roa.values[0], roa.values[1], indexing="ij")
    x = np.broadcast_to(region.equilibrium, (*g0.shape, 4)).copy()
    x[..., idx[0]] = g0
    x[..., idx[1]] = g1
    inside = region.contains(x)
    conv = roa.converged
    n_conv = int(conv.sum())
    return RegionComparison(
        axes=ax, ranges=rng, points=int(conv.size), inside=int(inside.sum()),  # type: ignore[arg-type]
        inside_converged=int((inside & conv).sum()), converged=n_conv,
        captured=float(inside.sum()) / n_conv if n_conv else math.nan,
    )


# --------------------------------------------------------------------------- FLR-aware region


@lru_cache(maxsize=256)
def _flr_weights(half_e: float, half_de: float, dom: tuple[float, float, float, float]) -> NDArray[np.float64]:
    """Weights ``(a_kp, b_kp, a_kd, b_kd)`` of ``Δk = a l + b u`` at the points that bound a regulator's range.

    Over the input rectangle ``|e| ≤ half_e``, ``|de| ≤ half_de`` (clipped to the
    domains, as the regulator clips its inputs) the output is piecewise bilinear on
    the cells between membership peaks, so its extremes lie at the corners of those
    cells: the rectangle's corners and the peaks inside it. Shape ``(N, 4)``.
    """
    from ..fuzzy import flr_scalar

    def points(half: float, lo: float, hi: float) -> list[float]:
        a, b = max(-half, lo), min(half, hi)
        peaks = [lo + j * (hi - lo) / 4 for j in range(5)]
        return sorted({a, b, *(x for x in peaks if a < x < b)})

    pe = points(half_e, dom[0], dom[1])
    pd = points(half_de, dom[2], dom[3])
    rows = []
    for e in pe:
        for d in pd:
            a_kp, a_kd = flr_scalar(e, d, *dom, 1.0, 0.0, 1.0, 0.0)
            b_kp, b_kd = flr_scalar(e, d, *dom, 0.0, 1.0, 0.0, 1.0)
            rows.append((a_kp, b_kp, a_kd, b_kd))
    out = np.array(rows, dtype=np.float64)
    out.setflags(write=False)
    return out


def flr_output_range(
    bounds: ArrayLike, half_e: float, half_de: float,
    e_domain: tuple[float, float] | None = None, de_domain: tuple[float, float] | None = None,
) -> NDArray[np.float64]:
    """Exact range of one regulator's outputs over an input rectangle around zero error.

    Parameters
    ----------
    bounds : array_like, shape (..., 4)
        ``(Δkp^l, Δkp^u, Δkd^l, Δkd^u)``.
    half_e, half_de : float
        The rectangle ``|e| ≤ half_e`` (rad), ``|de| ≤ half_de`` (rad/s).
    e_domain, de_domain : (float, float), optional
        The regulator's input domains (default ``±π``, ``±5``).

    Returns
    -------
    ndarray, shape (..., 4)
        ``(min Δkp, max Δkp, min Δkd, max Δkd)``.
    """
    from ..fuzzy import DE_DOMAIN, E_DOMAIN

    ed = E_DOMAIN if e_domain is None else e_domain
    dd = DE_DOMAIN if de_domain is None else de_domain
    w = _flr_weights(float(half_e), float(half_de), (float(ed[0]), float(ed[1]), float(dd[0]), float(dd[1])))
    b = np.asarray(bounds, dtype=np.float64)
    kp = w[:, 0] * b[..., 0:1] + w[:, 1] * b[..., 1:2]
    kd = w[:, 2] * b[..., 2:3] + w[:, 3] * b[..., 3:4]
    return np.stack([kp.min(-1), kp.max(-1), kd.min(-1), kd.max(-1)], axis=-1)


#: Scales ``λ`` of the error rectangle (a fraction of the FLR input domains) tried by :func:`certify_local`.
LOCAL_SCALES: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125, 1 / 16, 1 / 32, 1 / 64, 1 / 128, 1 / 256)


@dataclass(frozen=True, eq=False)
class LocalCertificate:
    """Certificate of the simulated loop with the regulators' own outputs (Euler map).

    For a rectangle of FLR inputs ``|e1|, |e3| ≤ λ·(π)`` and ``|e2|, |e4| ≤ λ·5`` (``λ``
    times the input domains' half-widths), the gains the regulators actually produce
    lie in a box ``G(λ)`` computed exactly from their rule tables
    (:func:`flr_output_range`); ``G(1)`` is the full bound box, and ``G(λ)`` shrinks to
    the zero-error gains as ``λ → 0``. A common quadratic Lyapunov function for
    ``G(λ)`` and the gravity bound give a contracting ellipsoid; cut to the states
    whose FLR inputs stay in the rectangle, it is a region of attraction of *these*
    regulators. The certificate keeps the ``λ`` with the largest region.

    Attributes
    ----------
    certified : bool
    scale : float or None
        The ``λ`` kept.
    error_box : (float, float, float, float) or None
        Half-widths of the input rectangle ``(e1, e2, e3, e4)``, rad and rad/s.
    lower, upper : tuple of float or None
        The gain box ``G(λ)`` (``kp1, kd1, kp2, kd2``).
    contraction : float or None
        ``max_v ‖M_v‖_P`` over ``G(λ)`` (Euler map, per control period).
    decay_rate : float or None
        ``-ln(contraction) / Tc``, 1/s.
    region : RegionEstimate or None
    scales : tuple of (float, bool, float)
        Every ``λ`` tried: ``(λ, certified, area of the region's (x1, x2) slice)``.
    """

    certified: bool
    scale: float | None
    error_box: tuple[float, float, float, float] | None
    lower: tuple[float, ...] | None
    upper: tuple[float, ...] | None
    contraction: float | None
    decay_rate: float | None
    region: RegionEstimate | None
    scales: tuple[tuple[float, bool, float], ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {
            "certified": self.certified, "scale": _num(self.scale),
            "error_box": None if self.error_box is None else list(self.error_box),
            "lower": None if self.lower is None else list(self.lower),
            "upper": None if self.upper is None else list(self.upper),
            "contraction": _num(self.contraction), "decay_rate": _num(self.decay_rate),
            "region_of_attraction": None if self.region is None else self.region.to_dict(),
            "scales": [[lam, ok, _num(area)] for lam, ok, area in self.scales],
        }


def _local_box(
    base: NDArray[np.float64], flr: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None],
    box: tuple[float, float, float, float], dom: tuple[tuple[float, float], tuple[float, float]],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo = base.copy()
    hi = base.copy()
    for i, b in enumerate(flr):
        if b is None:
            continue
        r = flr_output_range(b, box[2 * i], box[2 * i + 1], dom[0], dom[1])
        lo[2 * i] += r[0]
        hi[2 * i] += r[1]
        lo[2 * i + 1] += r[2]
        hi[2 * i + 1] += r[3]
    return lo, hi


def _box_vertices(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[h if c else low for low, h, c in zip(lo, hi, bits, strict=True)]
                     for bits in itertools.product((0, 1), repeat=4)])


def _rectangle_level(
    P: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64], box: tuple[float, float, float, float],
    p: PlantParams, x1e: float, use: tuple[bool, bool] = (True, True),
) -> float:
    """Largest ``s`` with ``{‖δ‖_P < s}`` inside the input rectangle of the regulators in ``use``.

    ``e1 = -δ1``, ``e2 = -δ2``, ``e4 = -δ4``, and
    ``e3 = (1 - (I_l/k) κ1 - (m g l/k) sin x1*) δ1 - (I_l/k) κ2 δ2 - δ3 + (m g l/k) ψ(δ1)``
    with ``κ1, κ2`` anywhere in their intervals and ``ψ`` the cosine remainder.
    """
    pinv = np.linalg.inv(0.5 * (P + P.T))
    sd = np.sqrt(np.diag(pinv))
    limits = ([box[0] / sd[0], box[1] / sd[1]] if use[0] else []) + ([box[3] / sd[3]] if use[1] else [])
    s_max = min(limits) if limits else math.inf
    if not use[1]:
        return float(s_max)
    rows = []
    for k1 in (lo[0], hi[0]):
        for k2 in (lo[1], hi[1]):
            rows.append([1 - p.I_l * k1 / p.k - p.mgl * math.sin(x1e) / p.k, -p.I_l * k2 / p.k, -1.0, 0.0])
    c = np.array(rows)
    m3 = float(np.sqrt(np.max(np.einsum("vi,ij,vj->v", c, pinv, c))))
    sn = abs(math.sin(x1e))

    def e3(s: float) -> float:
        a = sd[0] * s
        return m3 * s + p.mgl / p.k * min(0.5 * a * a, min(a, 2.0) + sn * a)

    if math.isfinite(s_max) and e3(s_max) <= box[2]:
        return float(s_max)
    lo_s, hi_s = 0.0, float(s_max) if math.isfinite(s_max) else 1.0
    while not math.isfinite(s_max) and e3(hi_s) <= box[2]:
        hi_s *= 2
    for _ in range(60):
        mid = 0.5 * (lo_s + hi_s)
        lo_s, hi_s = (mid, hi_s) if e3(mid) <= box[2] else (lo_s, mid)
    return lo_s


def _local_one(
    base: NDArray[np.float64], flr: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None],
    p: PlantParams, x1e: float, control_period: float, dt: float, dom: tuple[tuple[float, float], tuple[float, float]],
    scales: Sequence[float], solver: str | None, explore: bool, pool: list[NDArray[np.float64]] | None,
    stop_early: bool = False,
) -> LocalCertificate:
    from .linear import _x_eq

    eq_x = _x_eq(x1e, p)
    half = (0.5 * (dom[0][1] - dom[0][0]), 0.5 * (dom[1][1] - dom[1][0]))
    best: tuple[float, RegionEstimate, tuple[Any, ...]] | None = None
    tried: list[tuple[float, bool, float]] = []
    pl = pool if pool is not None else []
    for lam in scales:
        box = (lam * half[0], lam * half[1], lam * half[0], lam * half[1])
        lo, hi = _local_box(base, flr, box, dom)
        verts = _box_vertices(lo, hi)
        mats = family_matrices(verts, p, x1e, "euler", control_period=control_period, dt=dt)
        if float(np.max(np.abs(np.linalg.eigvals(mats)))) >= 1:
            tried.append((float(lam), False, math.nan))
            continue
        sol = common_lyapunov(mats, "discrete", optimize=explore, solver=solver, candidates=tuple(pl))
        if not (sol.found and sol.P is not None):
            tried.append((float(lam), False, math.nan))
            continue
        if sol.solves:
            pl.append(np.array(sol.P))
            del pl[:-16]
        if explore:
            reg = _best_region(mats, sol.P, sol.rate, verts, p, x1e, control_period, dt, eq_x, solver)
        else:
            reg = _euler_region(sol.P, sol.rate, verts, p, x1e, control_period, dt, eq_x)
        if reg is None:
            tried.append((float(lam), False, math.nan))
            continue
        # With λ = 1 the rectangle is the whole input domain (inputs beyond it are clipped), so the
        # gains stay in G(1) whatever the state and no cut is needed.
        level = reg.level if lam >= 1 else min(
            reg.level, _rectangle_level(reg.P, lo, hi, box, p, x1e, (flr[0] is not None, flr[1] is not None)))
        pinv = np.linalg.inv(0.5 * (reg.P + reg.P.T))
        ext = level * np.sqrt(np.diag(pinv))
        ext.setflags(write=False)
        reg = RegionEstimate(level=level, is_global=reg.is_global and lam >= 1, contraction=reg.contraction,
                             P=reg.P, equilibrium=reg.equilibrium, extents=ext)
        area = math.inf if reg.is_global else float(np.prod(reg.slice_extents()))
        tried.append((float(lam), True, area))
        if best is None or area > best[0]:
            rate = float(np.max(discrete_rates(reg.P, mats)))
            best = (area, reg, (float(lam), box, tuple(float(v) for v in lo), tuple(float(v) for v in hi), rate))
        elif stop_early:
            break
    if best is None:
        return LocalCertificate(certified=False, scale=None, error_box=None, lower=None, upper=None,
                                contraction=None, decay_rate=None, region=None, scales=tuple(tried))
    _, reg, (lam, box, lo_t, hi_t, rate) = best
    return LocalCertificate(certified=True, scale=lam, error_box=box, lower=lo_t, upper=hi_t, contraction=rate,
                            decay_rate=-math.log(rate) / control_period, region=reg, scales=tuple(tried))


def _flr_arrays(spec: ControllerSpec) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
    use1, use2 = USES_FLR[spec.name]
    out: list[NDArray[np.float64] | None] = []
    for use, b in ((use1, spec.flr1), (use2, spec.flr2)):
        out.append(np.array([*b.kp, *b.kd]) if use and b is not None else None)
    return out[0], out[1]


def certify_local(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    config: Any = None,
    scales: Sequence[float] = LOCAL_SCALES,
    solver: str | None = None,
    explore: bool = True,
) -> LocalCertificate:
    """Certify the simulated (Euler) loop with the regulators' actual outputs, with a region of attraction.

    See :class:`LocalCertificate`. Unlike :func:`certify`, which holds for any regulator
    whose outputs stay within the bounds, this uses the rule tables and input domains,
    so it is valid for these regulators only, and much less conservative: as the
    error rectangle shrinks, the gain box shrinks to the zero-error gains, whose
    frozen-gain stability decides local stability (the linearization is exact).

    Parameters
    ----------
    spec : ControllerSpec
        A cascade.
    plant, set_point, config
        As :func:`certify`.
    scales : sequence of float
        The ``λ`` in ``(0, 1]`` to try.
    solver : str, optional
    explore : bool
        At each ``λ``, also try Lyapunov matrices of slower decay for a larger region
        (five LMI solves instead of one or none).

    Returns
    -------
    LocalCertificate
    """
    spec = _spec(spec)
    gain_box(spec)
    p = _plant(plant)
    x1e = as_real("set_point", set_point)
    control_period, dt = _config_times(config)
    dom = _config_domains(config)
    lams = tuple(as_real("scale", v) for v in scales)
    if not lams or any(not 0 < v <= 1 for v in lams):
        raise ParameterError(f"scales must lie in (0, 1], got {tuple(scales)!r}")
    solver_order(solver)
    _check_multiaffine()
    base = np.array([float(getattr(spec, g)) for g in _GAINS])
    return _local_one(base, _flr_arrays(spec), p, x1e, control_period, dt, dom, lams, solver, bool(explore), None)


def _config_domains(config: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    from ..fuzzy import DE_DOMAIN, E_DOMAIN

    if config is None:
        return E_DOMAIN, DE_DOMAIN
    return tuple(config.e_domain), tuple(config.de_domain)


# --------------------------------------------------------------------------- certify


def _config_times(config: Any) -> tuple[float, float]:
    if config is None:
        return 0.05, 0.005
    from ..simulate import SimConfig

    if not isinstance(config, SimConfig):
        raise ConfigError(f"config must be a SimConfig, got {type(config).__name__}")
    return float(config.control_period), float(config.dt)


_MAP_TEXT = {
    "continuous": "the continuous-time loop x' = (A + B K(κ)ᵀ) x (the law acting continuously)",
    "zoh": "the exact zero-order-hold map over one control period Tc, M(κ) = Φ + Γ K(κ)ᵀ (the sampled-data loop)",
    "euler": "the simulator's map: {n} forward-Euler steps of dt with the torque held, M(κ) = Φ + Γ K(κ)ᵀ",
    "rk4": "the simulator's RK4 option over one control period, M(κ) = Φ + Γ K(κ)ᵀ",
}


def _method_text(disc: str, nv: int, grid: GridCheck | None, steps: int) -> str:
    what = _MAP_TEXT[disc].format(n=steps)
    if disc == "continuous":
        lmi = "A(κ)ᵀP + P A(κ) ≼ -2αP"
        rate = "decay rate α maximized by bisection"
    else:
        lmi = "M(κ)ᵀP M(κ) ≼ r²P (solved as an LMI in P at each vertex; its Schur form is multi-affine in κ)"
        rate = "contraction r minimized by bisection"
    text = (f"common quadratic Lyapunov function V = (x - x*)ᵀ P (x - x*) for {what}: LMI {lmi} at the "
            f"{nv} vertices of the gain box, {rate}. The matrix is multi-affine in the gains (checked "
            "symbolically), so the vertex LMIs hold on the whole box (docs/certificate.md); every rate is "
            "re-verified from P with NumPy eigenvalues. Proves local exponential stability of the set point for "
            "any regulator whose outputs stay within the FLR bounds, the gains changing arbitrarily "
            + ("in time" if disc == "continuous" else "from one control step to the next") + ".")
    if grid is not None:
        bound = (f"contraction <= {grid.bound:.6g} per period" if disc != "continuous"
                 else f"decay rate >= {grid.bound:.6g} 1/s")
        text += (f" Independently, a Lipschitz bound on {grid.leaves} grid cells "
                 + ("covers the whole box" if grid.covered else "does not cover the whole box within its budget")
                 + f" ({bound}).")
    return text


def _label_pair(labels: tuple[str, ...], flat_index: int) -> tuple[str, str]:
    nv = len(labels)
    return labels[flat_index // nv], labels[flat_index % nv]


def _certify_one(
    spec: ControllerSpec, box: GainBox, p: PlantParams, x1e: float, disc: str,
    control_period: float, dt: float, *, solver: str | None, parameter_dependent: bool | str,
    region: bool, grid: bool, switching_length: int, equilibrium_x: NDArray[np.float64],
    domains: tuple[tuple[float, float], tuple[float, float]],
) -> CertificateResult:
    kind = _kind(disc)
    mats = family_matrices(box.vertices, p, x1e, disc, control_period=control_period, dt=dt)
    labels = box.labels
    nv = len(labels)
    steps = _steps(control_period, dt)
    eig = np.linalg.eigvals(mats)
    if kind == "discrete":
        rho = np.max(np.abs(eig), axis=-1)
        max_rho: float | None = float(np.max(rho))
        max_re = None
        sw, seq = switching_lower_bound(mats, switching_length)
        switching: float | None = sw
        sequence = tuple(labels[i] for i in seq)
    else:
        max_rho = None
        max_re = float(np.max(eig.real))
        switching, sequence = None, ()
    reason = ""
    sol: LyapunovSolution | None = None
    if kind == "discrete" and max_rho is not None and max_rho >= 1:
        worst = labels[int(np.argmax(rho))]
        reason = (f"vertex {worst} has spectral radius {max_rho:.6f} >= 1: that frozen-gain loop is already "
                  "unstable, so no common P (no Lyapunov function at all) exists")
    elif kind == "continuous" and max_re is not None and max_re >= 0:
        worst = labels[int(np.argmax(np.max(eig.real, axis=-1)))]
        reason = (f"vertex {worst} has an eigenvalue with real part {max_re:.6g} >= 0: that frozen-gain loop is "
                  "not stable, so no common P exists")
    elif switching is not None and switching >= 1:
        reason = (f"the switching sequence {' -> '.join(sequence)} between vertices diverges (spectral radius of "
                  f"the product {switching:.6f} >= 1 per period): no Lyapunov function exists")
    else:
        sol = common_lyapunov(mats, kind, solver=solver)
        if not sol.found:
            reason = ("no common quadratic Lyapunov function found: the LMI has no solution at "
                      + ("contraction 1 (the family may still be stable; see parameter_dependent)"
                         if kind == "discrete" else "decay rate 0 (the family may still be stable)"))
    P = None if sol is None or sol.P is None else sol.P
    found = sol is not None and sol.found and P is not None
    vertex_rates: dict[str, float] = {}
    binding: str | None = None
    binding_all: tuple[str, ...] = ()
    contraction: float | None = None
    decay: float | None = None
    gchk: GridCheck | None = None
    if P is not None and sol is not None:
        rates = discrete_rates(P, mats) if kind == "discrete" else continuous_rates(P, mats)
        vertex_rates = {lab: float(v) for lab, v in zip(labels, rates, strict=True)}
        i = int(np.argmax(rates)) if kind == "discrete" else int(np.argmin(rates))
        binding = labels[i]
        ref = float(rates[i])
        tol = _BINDING_TOL * max(abs(ref), 1e-12)
        binding_all = tuple(lab for lab, v in zip(labels, rates, strict=True) if abs(float(v) - ref) <= tol)
        if kind == "discrete":
            contraction = float(np.max(rates))
            found = found and contraction < 1
            if found:
                decay = -math.log(contraction) / control_period
        else:
            decay = float(np.min(rates))
            found = found and decay > 0
            if not found:
                decay = None
        if found and grid:
            f0, b = _plant_pair(p, x1e, disc, control_period, dt)
            pa = p.to_array()
            jac = _gain_jacobian()
            gchk = _grid_check(
                kind, f0, b, P, np.array(box.lower), np.array(box.upper),
                lambda g: _k_rows(p, x1e, g),
                lambda g: jac(x1e, g[..., 0], g[..., 1], g[..., 2], g[..., 3], *pa).reshape(*g.shape[:-1], 4, 4),
                1.0 if kind == "discrete" else 0.0,
                0.5 * (1.0 + float(np.max(rates))) if kind == "discrete" else 0.5 * float(np.min(rates)),
            )
            found = found and gchk.centres_verified
    pd_res: ParameterDependentResult | None = None
    want_pd = parameter_dependent is True or (parameter_dependent == "auto" and not found)
    if kind == "discrete" and want_pd and max_rho is not None and max_rho < 1 and nv > 1 \
            and (switching is None or switching < 1):
        pdl = parameter_dependent_lyapunov(mats, solver=solver, upper=contraction if found else None,
                                           lower=switching, tol=1e-3, candidates=(P,) if found and P is not None
                                           else ())
        if pdl.found and pdl.P is not None:
            flat = int(np.argmax(pdl.vertex_rates))
            pd_res = ParameterDependentResult(
                certified=True, contraction=pdl.rate, decay_rate=-math.log(pdl.rate) / control_period,
                binding_pair=_label_pair(labels, flat), P=pdl.P,
                solver=None if pdl.solver is None else solver_label(pdl.solver), solves=pdl.solves)
        else:
            pd_res = ParameterDependentResult(certified=False, contraction=None, decay_rate=None, binding_pair=None,
                                              P=None, solver=None if pdl.solver is None else solver_label(pdl.solver),
                                              solves=pdl.solves)
        if not found and pd_res.certified:
            reason += "; a parameter-dependent Lyapunov function does certify the box (parameter_dependent)"
    reg: RegionEstimate | None = None
    if found and region and disc == "euler" and P is not None and contraction is not None:
        reg = _best_region(mats, P, contraction, box.vertices, p, x1e, control_period, dt, equilibrium_x, solver)
    local: LocalCertificate | None = None
    if region and disc == "euler" and USES_FLR[spec.name] != (False, False):
        base = np.array(box.base)
        local = _local_one(base, _flr_arrays(spec), p, x1e, control_period, dt, domains,
                           LOCAL_SCALES[1:] if reg is not None else LOCAL_SCALES, solver, False, None)
        if reg is not None:  # λ = 1 is the bound box itself: its region is the one above
            area = math.inf if reg.is_global else float(np.prod(reg.slice_extents()))
            scales = ((1.0, True, area), *local.scales)
            if not local.certified or local.region is None or area >= float(np.prod(local.region.slice_extents())):
                hw = (0.5 * (domains[0][1] - domains[0][0]), 0.5 * (domains[1][1] - domains[1][0]))
                local = LocalCertificate(certified=True, scale=1.0, error_box=(hw[0], hw[1], hw[0], hw[1]),
                                         lower=box.lower, upper=box.upper,
                                         contraction=contraction, decay_rate=decay, region=reg, scales=scales)
            else:
                local = dataclasses.replace(local, scales=scales)
    return CertificateResult(
        discretization=disc, certified=bool(found), decay_rate=decay if found else None,
        contraction=contraction, max_vertex_spectral_radius=max_rho, max_vertex_real_part=max_re,
        binding_vertex=binding, binding_vertices=binding_all, vertex_rates=vertex_rates, P=P,
        switching_bound=switching, switching_sequence=sequence, grid=gchk, parameter_dependent=pd_res,
        region=reg, flr_aware=local, method=_method_text(disc, nv, gchk, steps),
        solver=None if sol is None or sol.solver is None else solver_label(sol.solver),
        reason="" if found else reason,
    )


def certify(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    discretization: str | Sequence[str] = "all",
    *,
    config: Any = None,
    solver: str | None = None,
    parameter_dependent: bool | str = True,
    region: bool = True,
    grid: bool = True,
    switching_length: int = 3,
) -> Certificate:
    """Certify local exponential stability of a (fuzzy) cascade for every gain in its FLR box.

    Parameters
    ----------
    spec : ControllerSpec
        A cascaded controller (``pd-pd``, ``fuzzy-fuzzy``, ``fuzzy-pd``, ``pd-fuzzy``);
        for ``pd-pd`` the box is one point.
    plant : PlantParams, optional
    set_point : float
        ``x1d``, rad: the equilibrium linearized about.
    discretization : str or sequence of str
        ``continuous``, ``zoh``, ``euler``, ``rk4``, or ``all`` (continuous, zoh, euler).
    config : SimConfig, optional
        Control period and Euler step (the paper's by default).
    solver : {"clarabel", "scs"}, optional
        Default: Clarabel, falling back to SCS.
    parameter_dependent : bool or "auto"
        Also search a parameter-dependent Lyapunov function (discrete maps);
        ``"auto"``: only when the quadratic one fails.
    region : bool
        Estimate the region of attraction of the Euler loop from the certificate, and
        certify it with the regulators' own outputs (``flr_aware``, :func:`certify_local`).
    grid : bool
        Confirm the vertex argument with the Lipschitz grid (:class:`GridCheck`).
    switching_length : int
        Longest product of vertex maps searched by brute force for a diverging
        switching sequence.

    Returns
    -------
    Certificate

    Raises
    ------
    ConfigError
        ``single-pd``, an unknown discretization, or the solver stack is not installed
        (``pip install 'flexjoint[certify]'``).

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> cert = certify(paper_preset("fuzzy-fuzzy"), discretization="euler")  # doctest: +SKIP
    >>> cert["euler"].certified  # doctest: +SKIP
    True
    """
    spec = _spec(spec)
    discs = _discretizations(discretization)
    p = _plant(plant)
    x1e = as_real("set_point", set_point)
    control_period, dt = _config_times(config)
    _steps(control_period, dt)
    if parameter_dependent not in (True, False, "auto"):
        raise ConfigError(f"parameter_dependent must be true, false or 'auto', got {parameter_dependent!r}")
    box = gain_box(spec)
    solver_order(solver)  # fail early, with the install hint, when nothing can solve
    _check_multiaffine()
    from .linear import _x_eq

    eq_x = _x_eq(x1e, p)
    results = {
        d: _certify_one(spec, box, p, x1e, d, control_period, dt, solver=solver,
                        parameter_dependent=parameter_dependent, region=region, grid=grid,
                        switching_length=switching_length, equilibrium_x=eq_x, domains=_config_domains(config))
        for d in discs
    }
    return Certificate(controller=spec.name, set_point=x1e, plant=p, control_period=control_period, dt=dt,
                       box=box, results=results)


# --------------------------------------------------------------------------- batch


@dataclass(frozen=True, eq=False)
class BatchCertificate:
    """Yes/no certificates of many gain sets (:func:`certify_batch`).

    Attributes
    ----------
    discretization : str
    certified : ndarray of bool, shape (B,)
        A common quadratic Lyapunov function proves ``contraction < 1 - margin``
        (discrete) or ``decay rate > margin`` (continuous, 1/s), NumPy-verified.
    rate : ndarray, shape (B,)
        The verified contraction (discrete) or decay rate (continuous) of the ``P``
        found; ``nan`` where none was.
    max_vertex : ndarray, shape (B,)
        Largest vertex spectral radius (discrete) or real part (continuous, 1/s).
    parameter_dependent : ndarray of bool or None
        Certified by the quadratic function *or* a parameter-dependent one (discrete,
        when asked).
    solves : int
        Conic problems solved (the rest was decided with NumPy alone).
    """

    discretization: str
    certified: NDArray[np.bool_]
    rate: NDArray[np.float64]
    max_vertex: NDArray[np.float64]
    parameter_dependent: NDArray[np.bool_] | None
    solves: int


def _gains_rows(gains: ArrayLike) -> NDArray[np.float64]:
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 1:
        g = g[None, :]
    if g.ndim != 2 or g.shape[1] != len(GAIN_FIELDS):
        raise ParameterError(f"gains must have shape (B, {len(GAIN_FIELDS)}) in GAIN_FIELDS order, got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return g


def certify_batch(
    controller: str,
    gains: ArrayLike,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    discretization: str = "euler",
    *,
    margin: float = 0.0,
    parameter_dependent: bool = False,
    control_period: float = 0.05,
    dt: float = 0.005,
    solver: str | None = None,
    mask: ArrayLike | None = None,
    pool: list[NDArray[np.float64]] | None = None,
) -> BatchCertificate:
    """The certificate's verdict for many packed gain sets (no rate optimization).

    Each row is decided by the cheapest sufficient step: a vertex with spectral
    radius ``≥ 1 - margin`` (or real part ``≥ -margin``) rejects it, and so does, for a
    discrete map, a product or midpoint of two vertex maps that contracts too little
    (:func:`flexjoint.analysis._lmi.necessary_condition`); a ``P`` from ``pool`` (or the
    Lyapunov matrix of the box centre) that NumPy verifies at every vertex accepts it;
    otherwise one LMI solve decides (its ``P`` joins the pool).

    Parameters
    ----------
    controller : str
        A cascade; the FLR bounds it does not use are ignored.
    gains : array_like, shape (B, 14) or (14,)
        Packed gains (:data:`flexjoint.controllers.GAIN_FIELDS`).
    plant, set_point, discretization
        As :func:`certify` (one discretization).
    margin : float
        Discrete: certify ``contraction < 1 - margin``; continuous: decay rate ``> margin`` (1/s).
    parameter_dependent : bool
        Discrete: rows the quadratic function misses get a parameter-dependent one.
    control_period, dt : float
        s.
    solver : str, optional
    mask : array_like of bool, shape (B,), optional
        Only these rows are examined (the others are reported not certified).
    pool : list of ndarray, optional
        Lyapunov matrices to try first; successful solves are appended (at most 16 kept).

    Returns
    -------
    BatchCertificate
    """
    controller_mode(controller)
    if controller == "single-pd":
        raise ConfigError("the stability certificate is for the cascaded controllers, not single-pd")
    (disc,) = _discretizations(discretization)
    kind = _kind(disc)
    g = _gains_rows(gains)
    B = g.shape[0]
    mg = as_real("margin", margin)
    if kind == "discrete" and not 0 <= mg < 1:
        raise ParameterError(f"margin must lie in [0, 1) for a discrete map, got {mg}")
    if kind == "continuous" and mg < 0:
        raise ParameterError(f"margin must be >= 0, got {mg}")
    level = 1.0 - mg if kind == "discrete" else mg
    sel = np.ones(B, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(B)
    p = _plant(plant)
    x1e = as_real("set_point", set_point)
    _check_multiaffine()
    verts, _ = _batch_vertices(controller, g)
    mats = family_matrices(verts, p, x1e, disc, control_period=control_period, dt=dt)  # (B, V, 4, 4)
    eig = np.linalg.eigvals(mats)
    if kind == "discrete":
        max_vertex = np.max(np.abs(eig), axis=(-1, -2))
        possible = max_vertex < level
    else:
        max_vertex = np.max(eig.real, axis=(-1, -2))
        possible = -max_vertex > level
    certified = np.zeros(B, dtype=bool)
    pd = np.zeros(B, dtype=bool) if parameter_dependent and kind == "discrete" else None
    rate = np.full(B, np.nan)
    pl: list[NDArray[np.float64]] = pool if pool is not None else []
    solves = 0
    todo = np.nonzero(sel & possible)[0]
    if todo.size:
        solver_order(solver)
    for b in todo:
        if kind == "discrete" and not necessary_condition(mats[b], level):
            continue  # a product or a midpoint of two vertex maps already contracts too little
        sol = common_lyapunov(mats[b], kind, level=level, optimize=False, solver=solver, candidates=tuple(pl))
        solves += sol.solves
        if sol.found and sol.P is not None:
            certified[b] = True
            rate[b] = sol.rate
            if sol.solves:
                pl.append(np.array(sol.P))
                del pl[:-16]
        elif pd is not None:
            pdl = parameter_dependent_lyapunov(mats[b], level=level, optimize=False, solver=solver)
            solves += pdl.solves
            pd[b] = pdl.found
    if pd is not None:
        pd |= certified
    return BatchCertificate(discretization=disc, certified=certified, rate=rate, max_vertex=max_vertex,
                            parameter_dependent=pd, solves=solves)


class CertificateConstraint:
    """Feasibility oracle for tuners: gain rows whose FLR box is certified.

    Parameters
    ----------
    controller : str
    discretizations : sequence of str
        Every one must be certified (e.g. ``("euler", "zoh")``).
    plant, set_point, control_period, dt
        As :func:`certify_batch`.
    margin : float
        Required contraction margin per control period, in ``[0, 1)``: the discrete maps
        must contract by ``1 - margin``; the continuous loop must decay at
        ``-ln(1 - margin) / Tc`` (1/s), the same rate.
    solver : str, optional

    Notes
    -----
    The test is needed only for controllers with a fuzzy regulator: for ``pd-pd`` the
    box is one point and the certificate is the frozen-gain spectral-radius test
    (:attr:`applies` is False and every row passes). Verdicts are cached per row.
    """

    def __init__(
        self,
        controller: str,
        discretizations: Sequence[str] = ("euler",),
        *,
        plant: PlantParams | None = None,
        set_point: float = 1.0,
        control_period: float = 0.05,
        dt: float = 0.005,
        margin: float = 0.0,
        solver: str | None = None,
    ) -> None:
        controller_mode(controller)
        self.controller = controller
        self.discretizations = _discretizations(discretizations)
        self.applies = USES_FLR[controller] != (False, False)
        mg = as_real("margin", margin)
        if not 0 <= mg < 1:
            raise ParameterError(f"margin must lie in [0, 1), got {mg}")
        self.margin = mg
        self._control_period = float(control_period)
        self._kw: dict[str, Any] = {"plant": plant, "set_point": float(set_point),
                                    "control_period": self._control_period, "dt": float(dt), "solver": solver}
        self._pools: dict[str, list[NDArray[np.float64]]] = {d: [] for d in self.discretizations}
        self._cache: OrderedDict[bytes, bool] = OrderedDict()
        #: Conic problems solved so far.
        self.solves = 0
        if self.applies:
            solver_order(solver)

    def __call__(self, gains: ArrayLike, mask: ArrayLike | None = None) -> NDArray[np.bool_]:
        """``(B,)`` bool: the row's gain box is certified for every discretization."""
        g = _gains_rows(gains)
        B = g.shape[0]
        sel = np.ones(B, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(B)
        if not self.applies:
            return sel.copy()
        out = np.zeros(B, dtype=bool)
        keys = [g[b].tobytes() for b in range(B)]
        todo = []
        for b in np.nonzero(sel)[0]:
            hit = self._cache.get(keys[b])
            if hit is None:
                todo.append(b)
            else:
                out[b] = hit
        if todo:
            rows = g[todo]
            ok = np.ones(len(todo), dtype=bool)
            for d in self.discretizations:
                mg = self.margin if d != "continuous" else -math.log(1.0 - self.margin) / self._control_period
                res = certify_batch(self.controller, rows, discretization=d, mask=ok, pool=self._pools[d],
                                    margin=mg, **self._kw)
                self.solves += res.solves
                ok &= res.certified
            for b, v in zip(todo, ok, strict=True):
                out[b] = bool(v)
                self._cache[keys[b]] = bool(v)
            while len(self._cache) > 8192:
                self._cache.popitem(last=False)
        return out


_CONSTRAINTS: OrderedDict[tuple[Any, ...], CertificateConstraint] = OrderedDict()


def tuner_constraint(
    option: Any, controller: str, margin: float = 0.0, *, method: str = "euler", **context: Any
) -> CertificateConstraint:
    """The :class:`CertificateConstraint` a safe tuner's ``certificate`` option asks for (cached).

    Parameters
    ----------
    option : True, str or list of str
        ``true``: the study's own map (``method``); a discretization name, ``"all"``, or
        a list of names.
    controller : str
    margin : float
        The tuner's stability margin: contraction ``< 1 - margin`` per control period
        (see :class:`CertificateConstraint`).
    method : str
        The study's discretization (``SimConfig.discretization``).
    **context
        ``plant``, ``set_point``, ``control_period``, ``dt`` (FLR domains are accepted
        and ignored: the certificate holds for any regulator within the bounds).
    """
    if option is True:
        discs = _discretizations(method)
    elif isinstance(option, str) or (isinstance(option, (list, tuple)) and all(isinstance(v, str) for v in option)):
        discs = _discretizations(option)
    else:
        names = ", ".join(CERTIFY_DISCRETIZATIONS)
        raise ConfigError(f"the certificate option must be true, a discretization name ({names}, all) "
                          f"or a list of them, got {option!r}")
    kw = {k: context[k] for k in ("plant", "set_point", "control_period", "dt") if k in context}
    unknown = set(context) - {"plant", "set_point", "control_period", "dt", "e_domain", "de_domain"}
    if unknown:
        raise ConfigError(f"unknown certificate context {', '.join(sorted(unknown))}")
    key = (discs, controller, float(margin), tuple(sorted((k, v) for k, v in kw.items())))
    hit = _CONSTRAINTS.get(key)
    if hit is None:
        hit = CertificateConstraint(controller, discs, margin=float(margin), **kw)
        _CONSTRAINTS[key] = hit
        while len(_CONSTRAINTS) > 16:
            _CONSTRAINTS.popitem(last=False)
    return hit


# --------------------------------------------------------------------------- report section


@dataclass(frozen=True)
class CertificateSection:
    """The certificate section of the reproduce report: Markdown and its data."""

    markdown: str
    data: dict[str, Any]


_SET_TITLES = {"published": "paper, published values", "paper_protocol": "paper protocol, reproduced",
               "flexjoint": "flexjoint tuning"}


def certificate_section(
    specs: Mapping[str, Mapping[str, ControllerSpec]],
    controllers: Sequence[str] = ("pd-pd", "fuzzy-fuzzy"),
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    compare: bool = True,
    quick: bool = False,
) -> CertificateSection:
    """Certify every parameter set of the reproduction (all three discretizations).

    Parameters
    ----------
    specs : mapping
        ``{set name: {controller: ControllerSpec}}`` (``published``, ``paper_protocol``,
        ``flexjoint``).
    controllers : sequence of str
    plant : PlantParams, optional
    set_point : float
    compare : bool
        Also compare each Euler region-of-attraction estimate with simulation
        (:func:`compare_region`, a 41 × 41 grid; 21 × 21 with ``quick``).
    quick : bool
        Search the parameter-dependent Lyapunov function only where the quadratic one
        fails (the slow part).

    Returns
    -------
    CertificateSection
        ``data = {"available": True, "set_point": …, "sets": {set: {controller: {"box": …,
        "certificate": {…}, "region_comparison": …}}}}``; ``markdown`` =
        :func:`certificate_markdown` of it. Without the solver stack ``data`` is
        ``{"available": False, "reason": …}`` and the section says what to install.
    """
    try:
        solver_order()
    except ConfigError as exc:
        data: dict[str, Any] = {"available": False, "reason": str(exc)}
        return CertificateSection(markdown=certificate_markdown(data), data=data)
    sets: dict[str, Any] = {}
    for key, group in specs.items():
        sets[key] = {}
        for name in controllers:
            spec = group[name]
            cert = certify(spec, plant, set_point, "all", parameter_dependent="auto" if quick else True)
            entry: dict[str, Any] = {"box": cert.box.to_dict(), "certificate": cert.to_json(),
                                     "region_comparison": None}
            reg = cert["euler"].region
            if compare and reg is not None:
                entry["region_comparison"] = compare_region(spec, reg, plant, set_point,
                                                            n=21 if quick else 41).to_dict()
            sets[key][name] = entry
    data = {"available": True, "set_point": float(set_point), "controllers": list(controllers), "sets": sets}
    return CertificateSection(markdown=certificate_markdown(data), data=data)


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def certificate_markdown(data: Mapping[str, Any]) -> str:
    """Markdown of the report section from :func:`certificate_section`'s data (``results.json``)."""
    if not data.get("available", True):
        return ("### Stability certificate of the fuzzy loop\n\nNot computed: "
                + str(data.get("reason", f"install the solver stack with {INSTALL_HINT}")) + "\n")
    lines = [
        "### Stability certificate of the fuzzy loop\n",
        "Each fuzzy regulator's output lies between its two bound singletons, so the gains in use stay in a "
        "box; around the set point the loop is a linear system whose matrix moves anywhere in that box, as "
        "fast as the regulators like. A common quadratic Lyapunov function for every vertex of the box (an "
        "LMI solved with CVXPY, re-verified with NumPy eigenvalues) certifies local exponential stability for "
        f"any regulator within those bounds, at x1d = {data['set_point']:g} rad. The closed-loop matrix is "
        "multi-affine in the gains, so the vertices prove the whole box. Decay rates are in 1/s; the "
        "contraction is per 50 ms control period. See docs/certificate.md for the derivation; the conservatism "
        "of the certificates on random bound sets follows below, the large study is docs/certificate.md §7.\n",
    ]
    rows = []
    for key, group in data["sets"].items():
        for name, entry in group.items():
            for disc, c in entry["certificate"].items():
                pd = c.get("parameter_dependent") or {}
                rows.append([
                    _SET_TITLES.get(key, key), name, disc, _fmt(c["certified"]), _fmt(c["decay_rate"]),
                    _fmt(c.get("contraction"), 6), _fmt(c["max_vertex_spectral_radius"], 6),
                    _fmt(c.get("switching_bound"), 6), _fmt(pd.get("contraction"), 6),
                    c["binding_vertex"] or "—",
                ])
    header = ["set", "controller", "map", "certified", "decay rate", "contraction", "max vertex ρ",
              "switching bound", "param.-dep. contraction", "binding vertex"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines.append("")
    lines.append("Region of attraction of the simulated (Euler) loop from the certificate's level set, gravity "
                 "bounded, for any regulator within the bounds, against simulation on a grid of the (x1, x2) slice "
                 "through the equilibrium (window: 1.5 times the estimate); last column: the region certified with "
                 "the regulators' own outputs (input rectangle λ times the FLR domains):\n")
    def size(reg: Mapping[str, Any]) -> str:
        ext = reg["slice_x1_x2_extents"]
        return "whole state space" if reg["global"] else f"±{_fmt(ext[0], 3)} rad × ±{_fmt(ext[1], 3)} rad/s"

    rrows = []
    for key, group in data["sets"].items():
        for name, entry in group.items():
            eul = entry["certificate"].get("euler", {})
            reg = eul.get("region_of_attraction")
            loc = eul.get("flr_aware")
            cmpd = entry.get("region_comparison")
            if loc is None:
                own = "— (no regulator)"
            elif not loc["certified"]:
                own = "not certified"
            elif reg is not None and loc["scale"] == 1.0:
                own = "the same"
            else:
                own = f"λ = {loc['scale']:g}: {size(loc['region_of_attraction'])}"
            rrows.append([
                _SET_TITLES.get(key, key), name, "not certified" if reg is None else size(reg),
                "—" if reg is None else _fmt(reg["contraction"], 4),
                "—" if cmpd is None else f"{cmpd['inside_converged']}/{cmpd['inside']}",
                "—" if cmpd is None else f"{100 * cmpd['captured']:.1f} %", own,
            ])
    rh = ["set", "controller", "estimate (x1, x2 slice)", "contraction inside", "grid points inside that converge",
          "share of the simulated window", "with the regulators' own outputs"]
    lines.append("| " + " | ".join(rh) + " |")
    lines.append("|" + "---|" * len(rh))
    lines += ["| " + " | ".join(r) + " |" for r in rrows]
    lines.append("")
    return "\n".join(lines) + "\n"
