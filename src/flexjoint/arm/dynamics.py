"""Dynamics of the n-link planar flexible-joint arm (Spong's reduced model), compiled.

State ``x = [q (n), q̇ (n), θ (n), θ̇ (n)]`` (link angles, link velocities, motor angles,
motor velocities; rad and rad/s), input ``u`` (n motor torques, N·m), disturbance
``d = [d_l (n), d_m (n)]`` (rad/s², added to ``q̈`` and ``θ̈``)::

    D(q) q̈ + C(q, q̇) q̇ + g(q) + K (q − θ) = 0
    J θ̈ + B θ̇ − K (q − θ) = u

``q_1`` is measured from the horizontal (gravity in ``cos``), ``q_i`` (``i ≥ 2``) relative
to link ``i − 1``. The derivation (Lagrangian, Christoffel symbols) is in ``docs/arm.md``
and, symbolically, in :mod:`flexjoint.arm.symbolic`.

The compiled functions allocate nothing: they write into caller-supplied arrays. Their
scratch vector ``work`` has :func:`arm_work_size` ``(n) = n² + 6 n`` doubles, laid out as
:data:`ARM_WORK_LAYOUT`: ``D`` (``n²``, row-major) at 0, then ``n``-blocks ``c = C q̇``,
``g``, ``v``, and three internal blocks. :func:`arm_model_terms` fills ``D, c, g``;
:func:`arm_rhs` uses the whole vector (and overwrites ``D`` with its Cholesky factor);
:func:`flexjoint.arm.control.arm_cascade_law` uses the same vector, ``v`` for the link
virtual control. One vector serves both, one call after the other.

``n = 1`` and ``n = 2`` have closed-form fast paths; ``n ≥ 3`` builds ``D`` and ``C q̇``
from the absolute-angle form in ``O(n²)`` and solves ``D q̈ = …`` by a hand-written
Cholesky factorization. For ``n = 1`` :func:`arm_rhs` performs the very floating-point
operations of :func:`flexjoint.plant.plant_rhs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from .params import LC, ArmParams, B, I, J, K, L, M

__all__ = [
    "ARM_WORK_LAYOUT",
    "ArmTerms",
    "arm_dynamics",
    "arm_energy",
    "arm_model_terms",
    "arm_model_terms_1",
    "arm_model_terms_2",
    "arm_model_terms_for",
    "arm_model_terms_n",
    "arm_potential",
    "arm_rhs",
    "arm_rhs_1",
    "arm_rhs_2",
    "arm_rhs_for",
    "arm_rhs_n",
    "arm_terms",
    "arm_work_size",
]

#: Blocks of the scratch vector after the ``n × n`` matrix ``D``: each holds ``n`` doubles.
ARM_WORK_LAYOUT: tuple[str, ...] = ("D", "c", "g", "v", "t1", "t2", "t3")
#: Block numbers (after ``D``) for compiled code: ``c`` at ``n² + 0·n``, ``g`` at ``n² + n``, …
_WC, _WG, _WV, _WT1, _WT2, _WT3 = range(6)


def arm_work_size(n: int) -> int:
    """Doubles in the scratch vector of :func:`arm_rhs` and ``arm_cascade_law``: ``n² + 6 n``."""
    return n * n + (len(ARM_WORK_LAYOUT) - 1) * n


# --------------------------------------------------------------------------- model terms


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _terms_general(x: NDArray[np.float64], p: NDArray[np.float64], n: int,
                   work: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """``D``, ``c = C q̇`` and ``g`` for any ``n`` (absolute-angle form, see docs/arm.md)."""
    g = p[1]
    om = 2 + M * n
    ol = 2 + L * n
    olc = 2 + LC * n
    oi = 2 + I * n
    nn = n * n
    oc = nn + _WC * n
    og = nn + _WG * n
    ophi = nn + _WT1 * n
    ow = nn + _WT2 * n
    ot = nn + _WT3 * n
    # absolute angles φ_j = q_1 + … + q_j and velocities ω_j
    s = 0.0
    sv = 0.0
    for i in range(n):
        s += x[i]
        work[ophi + i] = s
        sv += x[n + i]
        work[ow + i] = sv
    # mass of the links beyond link i: t_i = Σ_{k>i} m_k
    acc = 0.0
    for i in range(n - 1, -1, -1):
        work[ot + i] = acc
        acc += p[om + i]
    # gravity: g_i = Σ_{j≥i} G_j cos φ_j,  G_j = g (m_j lc_j + l_j t_j)
    acc = 0.0
    for j in range(n - 1, -1, -1):
        gj = p[om + j] * g * p[olc + j] + g * p[ol + j] * work[ot + j]
        acc += gj * math.cos(work[ophi + j])
        work[og + j] = acc
    # absolute-coordinate inertia M_jk = β_jk cos(φ_j − φ_k) and centripetal Σ_k β_jk sin(φ_j − φ_k) ω_k²
    for j in range(n):
        work[j * n + j] = p[oi + j] + p[om + j] * p[olc + j] * p[olc + j] + p[ol + j] * p[ol + j] * work[ot + j]
        work[oc + j] = 0.0
    for j in range(n):
        wj2 = work[ow + j] * work[ow + j]
        for k in range(j + 1, n):
            bjk = p[ol + j] * (p[om + k] * p[olc + k] + p[ol + k] * work[ot + k])
            dphi = work[ophi + j] - work[ophi + k]
            mjk = bjk * math.cos(dphi)
            work[j * n + k] = mjk
            work[k * n + j] = mjk
            sjk = bjk * math.sin(dphi)
            work[oc + j] += sjk * (work[ow + k] * work[ow + k])
            work[oc + k] -= sjk * wj2
    # joint coordinates: c = Sᵀ c_abs, D = Sᵀ M S (S lower-triangular ones): suffix sums
    for j in range(n - 2, -1, -1):
        work[oc + j] += work[oc + j + 1]
    for a in range(n):
        for b in range(n - 2, -1, -1):
            work[a * n + b] += work[a * n + b + 1]
    for a in range(n - 2, -1, -1):
        for b in range(n):
            work[a * n + b] += work[(a + 1) * n + b]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_model_terms_1(x: NDArray[np.float64], p: NDArray[np.float64],
                      work: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_model_terms` for ``n = 1`` (closed form; the operations of ``control_law``)."""
    # layout n = 1: [1, g, m, l, lc, I, J, K, B]; D at 0, c at 1, g at 2
    m = p[2]
    lc = p[4]
    work[0] = p[5] + m * lc * lc
    work[1] = 0.0
    work[2] = m * p[1] * lc * math.cos(x[0])


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_model_terms_2(x: NDArray[np.float64], p: NDArray[np.float64],
                      work: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_model_terms` for ``n = 2`` (closed form)."""
    # layout n = 2: [2, g, m1, m2, l1, l2, lc1, lc2, I1, I2, J1, J2, K1, K2, B1, B2]
    g = p[1]
    m1, m2, l1, lc1, lc2 = p[2], p[3], p[4], p[6], p[7]
    b11 = p[8] + m1 * lc1 * lc1 + l1 * l1 * m2
    b22 = p[9] + m2 * lc2 * lc2
    b12 = l1 * (m2 * lc2)
    bc = b12 * math.cos(x[1])
    hs = b12 * math.sin(x[1])
    w1 = x[2]
    w2 = x[3]
    work[0] = b11 + b22 + 2.0 * bc
    work[1] = b22 + bc
    work[2] = b22 + bc
    work[3] = b22
    work[4] = -hs * (2.0 * w1 * w2 + w2 * w2)
    work[5] = hs * (w1 * w1)
    g2 = m2 * g * lc2 * math.cos(x[0] + x[1])
    work[7] = g2
    work[6] = (m1 * g * lc1 + g * l1 * m2) * math.cos(x[0]) + g2


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_model_terms_n(x: NDArray[np.float64], p: NDArray[np.float64],
                      work: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_model_terms` for any ``n`` (the general ``O(n²)`` form, no closed-form shortcut)."""
    _terms_general(x, p, int(p[0]), work)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def arm_model_terms(x: NDArray[np.float64], p: NDArray[np.float64],
                    work: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """Mass matrix, Coriolis/centripetal vector and gravity at ``(q, q̇)``, compiled.

    Dispatches on ``n = p[0]`` to :func:`arm_model_terms_1`, :func:`arm_model_terms_2` or
    :func:`arm_model_terms_n` (same signature; :func:`arm_model_terms_for` picks one at
    compile time for a kernel).

    Parameters
    ----------
    x : ndarray, shape (≥ 2n,)
        ``[q (n), q̇ (n), …]``, rad and rad/s (the rest of the state is not read).
    p : ndarray, shape (2 + 7n,)
        Packed :class:`~flexjoint.arm.params.ArmParams`.
    work : ndarray, shape (≥ n² + 6n,)
        Scratch (:func:`arm_work_size`). On return ``work[0:n²]`` holds ``D(q)``
        row-major (kg·m²), ``work[n²:n²+n]`` holds ``C(q, q̇) q̇`` and
        ``work[n²+n:n²+2n]`` holds ``g(q)`` (N·m).
    """
    n = int(p[0])
    if n == 1:
        arm_model_terms_1(x, p, work)
    elif n == 2:
        arm_model_terms_2(x, p, work)
    else:
        _terms_general(x, p, n, work)


# --------------------------------------------------------------------------- right-hand side


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _motors(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
            p: NDArray[np.float64], n: int, xdot: NDArray[np.float64]) -> None:  # pragma: no cover
    """``θ̇`` and ``θ̈ = K(q − θ)/J − (B/J) θ̇ + u/J + d_m`` (plant_rhs's operation order)."""
    oj = 2 + J * n
    ok = 2 + K * n
    ob = 2 + B * n
    for i in range(n):
        jm = p[oj + i]
        spring = p[ok + i] * (x[i] - x[2 * n + i])
        thd = x[3 * n + i]
        xdot[2 * n + i] = thd
        xdot[3 * n + i] = spring / jm - (p[ob + i] / jm) * thd + u[i] / jm + d[n + i]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cholesky_solve(work: NDArray[np.float64], n: int, ob: int) -> None:  # pragma: no cover - compiled
    """Solve ``D y = b`` in place by Cholesky factorization.

    ``D`` is read from the lower triangle of ``work[0:n²]`` and overwritten by its factor;
    ``b`` in ``work[ob:ob+n]`` is replaced by ``y``.
    """
    for j in range(n):
        s = work[j * n + j]
        for k in range(j):
            s -= work[j * n + k] * work[j * n + k]
        ljj = math.sqrt(s)
        work[j * n + j] = ljj
        for i in range(j + 1, n):
            s = work[i * n + j]
            for k in range(j):
                s -= work[i * n + k] * work[j * n + k]
            work[i * n + j] = s / ljj
    for i in range(n):
        s = work[ob + i]
        for k in range(i):
            s -= work[i * n + k] * work[ob + k]
        work[ob + i] = s / work[i * n + i]
    for i in range(n - 1, -1, -1):
        s = work[ob + i]
        for k in range(i + 1, n):
            s -= work[k * n + i] * work[ob + k]
        work[ob + i] = s / work[i * n + i]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _rhs_general(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
                 p: NDArray[np.float64], n: int, work: NDArray[np.float64],
                 xdot: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    _terms_general(x, p, n, work)
    nn = n * n
    oc = nn + _WC * n
    og = nn + _WG * n
    ov = nn + _WV * n
    ok = 2 + K * n
    for i in range(n):
        work[ov + i] = -(work[oc + i] + work[og + i] + p[ok + i] * (x[i] - x[2 * n + i]))
    _cholesky_solve(work, n, ov)
    for i in range(n):
        xdot[i] = x[n + i]
        xdot[n + i] = work[ov + i] + d[i]
    _motors(x, u, d, p, n, xdot)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_rhs_1(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
              p: NDArray[np.float64], work: NDArray[np.float64],
              xdot: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_rhs` for ``n = 1``: the operations of :func:`flexjoint.plant.plant_rhs` (``work`` unused)."""
    # I_l = I + m lc², m g l = m g lc
    m = p[2]
    lc = p[4]
    d11 = p[5] + m * lc * lc
    spring = p[7] * (x[0] - x[2])
    xdot[0] = x[1]
    xdot[1] = -(m * p[1] * lc / d11) * np.cos(x[0]) - spring / d11 + d[0]
    jm = p[6]
    xdot[2] = x[3]
    xdot[3] = spring / jm - (p[8] / jm) * x[3] + u[0] / jm + d[1]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_rhs_2(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
              p: NDArray[np.float64], work: NDArray[np.float64],
              xdot: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_rhs` for ``n = 2``: closed-form ``D``, ``C q̇``, ``g`` and 2×2 solve (``work`` unused)."""
    g = p[1]
    m1, m2, l1, lc1, lc2 = p[2], p[3], p[4], p[6], p[7]
    q1 = x[0]
    q2 = x[1]
    w1 = x[2]
    w2 = x[3]
    b11 = p[8] + m1 * lc1 * lc1 + l1 * l1 * m2
    b22 = p[9] + m2 * lc2 * lc2
    b12 = l1 * (m2 * lc2)
    bc = b12 * math.cos(q2)
    hs = b12 * math.sin(q2)
    d11 = b11 + b22 + 2.0 * bc
    d12 = b22 + bc
    inv_det = 1.0 / (b11 * b22 - bc * bc)  # det D = d11 d22 − d12², without the cancellation
    g2 = m2 * g * lc2 * math.cos(q1 + q2)
    g1 = (m1 * g * lc1 + g * l1 * m2) * math.cos(q1) + g2
    s1 = p[12] * (q1 - x[4])
    s2 = p[13] * (q2 - x[5])
    r1 = -(-hs * (2.0 * w1 * w2 + w2 * w2) + g1 + s1)
    r2 = -(hs * (w1 * w1) + g2 + s2)
    xdot[0] = w1
    xdot[1] = w2
    xdot[2] = (b22 * r1 - d12 * r2) * inv_det + d[0]
    xdot[3] = (d11 * r2 - d12 * r1) * inv_det + d[1]
    ij1 = 1.0 / p[10]
    ij2 = 1.0 / p[11]
    xdot[4] = x[6]
    xdot[5] = x[7]
    xdot[6] = (s1 - p[14] * x[6] + u[0]) * ij1 + d[2]
    xdot[7] = (s2 - p[15] * x[7] + u[1]) * ij2 + d[3]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def arm_rhs_n(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
              p: NDArray[np.float64], work: NDArray[np.float64],
              xdot: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """:func:`arm_rhs` for any ``n``: the general form and the Cholesky solve (no closed-form shortcut)."""
    _rhs_general(x, u, d, p, int(p[0]), work, xdot)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def arm_rhs(x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
            p: NDArray[np.float64], work: NDArray[np.float64],
            xdot: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """Time derivative of the arm's state, compiled; writes ``xdot``, allocates nothing.

    Dispatches on ``n = p[0]`` to :func:`arm_rhs_1`, :func:`arm_rhs_2` or :func:`arm_rhs_n`
    (same signature). A kernel should bind the one for its ``n`` at compile time
    (:func:`arm_rhs_for`): a branch on ``n`` inside an inner loop costs more than the
    ``n = 2`` dynamics themselves.

    Parameters
    ----------
    x : ndarray, shape (4n,)
        ``[q, q̇, θ, θ̇]``: rad, rad/s, rad, rad/s.
    u : ndarray, shape (n,)
        Motor torques, N·m.
    d : ndarray, shape (2n,)
        ``[d_l, d_m]``: disturbance accelerations of the links and motors, rad/s².
    p : ndarray, shape (2 + 7n,)
        Packed :class:`~flexjoint.arm.params.ArmParams` (``n`` is ``p[0]``).
    work : ndarray, shape (n² + 6n,)
        Scratch (:func:`arm_work_size`); its contents on return are unspecified.
    xdot : ndarray, shape (4n,)
        Output ``[q̇, q̈, θ̇, θ̈]``.
    """
    n = int(p[0])
    if n == 1:
        arm_rhs_1(x, u, d, p, work, xdot)
    elif n == 2:
        arm_rhs_2(x, u, d, p, work, xdot)
    else:
        _rhs_general(x, u, d, p, n, work, xdot)


def arm_rhs_for(n: int) -> Any:
    """The compiled right-hand side specialized for ``n`` links: ``arm_rhs_1``, ``arm_rhs_2`` or ``arm_rhs_n``."""
    return {1: arm_rhs_1, 2: arm_rhs_2}.get(n, arm_rhs_n)


def arm_model_terms_for(n: int) -> Any:
    """The compiled model terms specialized for ``n`` links (see :func:`arm_rhs_for`)."""
    return {1: arm_model_terms_1, 2: arm_model_terms_2}.get(n, arm_model_terms_n)


# --------------------------------------------------------------------------- NumPy-facing


def _params(params: ArmParams) -> ArmParams:
    if not isinstance(params, ArmParams):
        raise ParameterError(f"params must be ArmParams, got {type(params).__name__}")
    return params


def _vector(name: str, value: ArrayLike, size: int) -> NDArray[np.float64]:
    try:
        a = np.array(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of {size} numbers, got {value!r}") from None
    if a.size != size:
        raise ParameterError(f"{name} must have {size} values, got {a.size}")
    return a


def arm_dynamics(
    x: ArrayLike, u: ArrayLike, params: ArmParams, d: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Evaluate the arm's state derivative ``ẋ = f(x, u, d)``.

    Parameters
    ----------
    x : array_like, shape (4n,)
        ``[q, q̇, θ, θ̇]``: rad, rad/s, rad, rad/s.
    u : array_like, shape (n,)
        Motor torques, N·m.
    params : ArmParams
        The arm.
    d : array_like, shape (2n,), optional
        ``[d_l, d_m]``, rad/s². Default zero.

    Returns
    -------
    ndarray, shape (4n,)
        ``[q̇, q̈, θ̇, θ̈]``.

    Examples
    --------
    >>> from flexjoint.arm import ArmParams
    >>> arm = ArmParams.preset("two-link")
    >>> arm_dynamics([0.0] * 8, [0.0, 0.0], arm)[2:4].round(3)  # q̈ at rest, stretched out horizontally
    array([-7.856,  6.062])
    """
    p = _params(params)
    n = p.n
    xv = _vector("x", x, 4 * n)
    uv = _vector("u", u, n)
    dv = np.zeros(2 * n) if d is None else _vector("d", d, 2 * n)
    out = np.empty(4 * n)
    arm_rhs(xv, uv, dv, p.to_array(), np.empty(arm_work_size(n)), out)
    return out


@dataclass(frozen=True, eq=False)
class ArmTerms:
    """The terms of ``D(q) q̈ + C(q, q̇) q̇ + g(q)`` at one ``(q, q̇)``.

    Attributes
    ----------
    D : ndarray, shape (n, n)
        Mass (inertia) matrix, kg·m², symmetric positive definite.
    Cqdot : ndarray, shape (n,)
        Coriolis and centripetal torques ``C(q, q̇) q̇``, N·m.
    g : ndarray, shape (n,)
        Gravity torques ``g(q) = ∂V/∂q``, N·m.
    """

    D: NDArray[np.float64]
    Cqdot: NDArray[np.float64]
    g: NDArray[np.float64]


def arm_terms(q: ArrayLike, qdot: ArrayLike, params: ArmParams) -> ArmTerms:
    """``D(q)``, ``C(q, q̇) q̇`` and ``g(q)`` from the compiled :func:`arm_model_terms`.

    Parameters
    ----------
    q : array_like, shape (n,)
        Joint angles, rad.
    qdot : array_like, shape (n,)
        Joint velocities, rad/s.
    params : ArmParams
    """
    p = _params(params)
    n = p.n
    x = np.concatenate([_vector("q", q, n), _vector("qdot", qdot, n)])
    work = np.zeros(arm_work_size(n))
    arm_model_terms(x, p.to_array(), work)
    d = work[:n * n].reshape(n, n).copy()
    return ArmTerms(D=d, Cqdot=work[n * n:n * n + n].copy(), g=work[n * n + n:n * n + 2 * n].copy())


def arm_potential(q: ArrayLike, params: ArmParams) -> float:
    """Gravitational potential energy ``V(q) = g Σ_i m_i y_ci`` (J), ``y`` up, joint 1 at 0."""
    p = _params(params)
    qv = _vector("q", q, p.n)
    phi = np.cumsum(qv)
    base = 0.0
    v = 0.0
    for i in range(p.n):
        v += p.m[i] * (base + p.lc[i] * math.sin(phi[i]))
        base += p.l[i] * math.sin(phi[i])
    return float(p.g * v)


def arm_energy(x: ArrayLike, params: ArmParams) -> float:
    """Total mechanical energy of the arm, J.

    ``E = ½ q̇ᵀ D(q) q̇ + V(q) + ½ θ̇ᵀ J θ̇ + ½ Σ K_i (q_i − θ_i)²``; constant along the
    motion when ``B = 0``, ``u = 0`` and ``d = 0``.

    Parameters
    ----------
    x : array_like, shape (4n,)
        State ``[q, q̇, θ, θ̇]``.
    params : ArmParams
    """
    p = _params(params)
    n = p.n
    xv = _vector("x", x, 4 * n)
    q, qd, th, thd = xv[:n], xv[n:2 * n], xv[2 * n:3 * n], xv[3 * n:]
    dmat = arm_terms(q, qd, p).D
    kinetic = 0.5 * float(qd @ dmat @ qd) + 0.5 * float(np.dot(np.asarray(p.J) * thd, thd))
    spring = 0.5 * float(np.dot(np.asarray(p.K) * (q - th), q - th))
    return kinetic + arm_potential(q, p) + spring
