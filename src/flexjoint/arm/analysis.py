"""Local stability of the arm's cascade: linearization, sampled-data maps, batch check.

* :func:`arm_equilibrium` — the closed loop's equilibrium at a constant joint-space set
  point (closed form for the nominal model, a root solve under model mismatch).
* :func:`arm_linearize` — ``A = ∂f/∂x``, ``B = ∂f/∂u`` of the plant and ``K = ∂u/∂x``
  of the law there, exact (``docs/arm.md``, "Linearization"), checked against central
  finite differences of the compiled :func:`~flexjoint.arm.dynamics.arm_rhs` and
  :func:`~flexjoint.arm.control.arm_cascade_law`.
* :func:`arm_discretize` — the one-control-period maps ``M = Φ + Γ K``: exact
  zero-order hold (augmented-matrix exponential), the simulator's ``Tc/dt`` forward-Euler
  steps, or RK4, from :func:`flexjoint.analysis.linear.period_matrices` (one input
  column at a time: ``Γ`` is linear in ``B``).
* :func:`arm_spectral_radius_batch`, :func:`arm_is_stable_batch` — the same spectral
  radius for many gain sets at once (nominal model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from ..analysis.fast import _zero_error_weights
from ..analysis.linear import DISCRETIZATIONS, _domains, _log_eigs, _readonly, _sorted_eigs, period_matrices
from ..controllers import USES_FLR
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN
from .control import ARM_SIGNALS, N_JOINT_GAINS, ArmGains, arm_cascade_law, arm_controller_mode, reference_array
from .dynamics import arm_rhs, arm_terms, arm_work_size
from .params import ArmParams
from .symbolic import gravity_jacobian_function

__all__ = [
    "ArmDiscreteMap",
    "ArmEquilibrium",
    "ArmLinearization",
    "arm_discretize",
    "arm_equilibrium",
    "arm_is_stable_batch",
    "arm_linearize",
    "arm_spectral_radius_batch",
    "effective_arm_gains_batch",
    "gravity_jacobian",
]


def _arm(params: ArmParams, what: str = "plant") -> ArmParams:
    if not isinstance(params, ArmParams):
        raise ConfigError(f"{what} must be ArmParams, got {type(params).__name__}")
    return params


def _set_point(set_point: ArrayLike, n: int) -> NDArray[np.float64]:
    try:
        r = np.array(set_point, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"set_point must be {n} numbers, got {set_point!r}") from None
    if r.size != n or not np.all(np.isfinite(r)):
        raise ParameterError(f"set_point must be {n} finite joint angles (rad), got {set_point!r}")
    return r


def gravity_jacobian(q: ArrayLike, params: ArmParams) -> NDArray[np.float64]:
    """``∂g/∂q`` at ``q`` (n, n), N·m/rad: the Hessian of the potential (SymPy, cached)."""
    p = _arm(params, "params")
    qv = _set_point(q, p.n)
    fn = gravity_jacobian_function(p.n)
    return np.array(fn(*qv, p.g, *p.m, *p.l, *p.lc), dtype=np.float64)


# --------------------------------------------------------------------------- equilibrium


@dataclass(frozen=True, eq=False)
class ArmEquilibrium:
    """Equilibrium of the closed loop at a constant set point.

    Attributes
    ----------
    x : ndarray, shape (4n,)
        ``[q*, 0, θ*, 0]``; nominally ``q* = q_d`` and ``θ* = q* + K⁻¹ g(q*)``.
    u : ndarray, shape (n,)
        Holding torques (``g(q*)`` nominally), N·m.
    set_point : ndarray, shape (n,)
        ``q_d``, rad.
    residual : float
        ``max |f(x*, u(x*))|`` of the compiled plant and law.
    nominal : bool
        Whether the controller's model is the plant (zero errors at the equilibrium).
    """

    x: NDArray[np.float64]
    u: NDArray[np.float64]
    set_point: NDArray[np.float64]
    residual: float
    nominal: bool


def _law(gains: ArmGains, x: NDArray[np.float64], r: NDArray[np.float64], model: NDArray[np.float64],
         dom: NDArray[np.float64]) -> NDArray[np.float64]:
    n = int(model[0])
    u = np.empty(n)
    sig = np.empty((n, len(ARM_SIGNALS)))
    arm_cascade_law(gains.mode, x, r, gains.to_array(), model, dom, np.empty(arm_work_size(n)), u, sig)
    return u


def _rhs(x: NDArray[np.float64], u: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    n = int(p[0])
    out = np.empty(4 * n)
    arm_rhs(x, u, np.zeros(2 * n), p, np.empty(arm_work_size(n)), out)
    return out


def arm_equilibrium(
    gains: ArmGains,
    plant: ArmParams,
    set_point: ArrayLike,
    model: ArmParams | None = None,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> ArmEquilibrium:
    """The closed loop's rest point for the constant reference ``q_d = set_point``.

    With the nominal model (``model`` None or equal to ``plant``) ``e1 = e2 = 0`` gives
    ``v = 0``, ``θ_d = q + K⁻¹ g(q)`` and ``u = g(q) + kp2 (θ_d − θ)``; at rest the links
    need ``K (θ − q) = g(q)`` and the motors ``u = K (θ − q)``: ``q* = q_d``,
    ``θ* = q_d + K⁻¹ g(q_d)`` satisfies both. Under model mismatch the rest point is
    found by :func:`scipy.optimize.root` on ``(q, θ)`` from that guess.

    Raises
    ------
    ParameterError
        If no equilibrium is found (mismatch only).
    """
    if not isinstance(gains, ArmGains):
        raise ConfigError(f"gains must be ArmGains, got {type(gains).__name__}")
    p = _arm(plant)
    mdl = p if model is None else _arm(model, "model")
    n = p.n
    if gains.n != n or mdl.n != n:
        raise ParameterError(f"gains ({gains.n}), plant ({n}) and model ({mdl.n}) must have the same number of joints")
    r = _set_point(set_point, n)
    ref = reference_array(r, n)
    dom = _domains(e_domain, de_domain)
    pa, ma = p.to_array(), mdl.to_array()
    kv = np.asarray(p.K)
    x = np.concatenate([r, np.zeros(n), r + arm_terms(r, np.zeros(n), p).g / kv, np.zeros(n)])
    nominal = mdl == p
    if not nominal:
        def resid(z: NDArray[np.float64]) -> NDArray[np.float64]:
            xz = np.concatenate([z[:n], np.zeros(n), z[n:], np.zeros(n)])
            f = _rhs(xz, _law(gains, xz, ref, ma, dom), pa)
            return np.concatenate([f[n:2 * n], f[3 * n:]])

        sol = scipy.optimize.root(resid, np.concatenate([x[:n], x[2 * n:3 * n]]), method="hybr")
        if not sol.success or not np.all(np.isfinite(sol.x)) or np.max(np.abs(resid(sol.x))) > 1e-8:
            raise ParameterError(f"no closed-loop equilibrium found near the set point {r.tolist()}: {sol.message}")
        x = np.concatenate([sol.x[:n], np.zeros(n), sol.x[n:], np.zeros(n)])
    u = _law(gains, x, ref, ma, dom)
    res = float(np.max(np.abs(_rhs(x, u, pa))))
    return ArmEquilibrium(x=_readonly(x), u=_readonly(u), set_point=_readonly(r), residual=res, nominal=nominal)


# --------------------------------------------------------------------------- linearization


@dataclass(frozen=True, eq=False)
class ArmLinearization:
    """The arm's closed loop linearized about its equilibrium (continuous time).

    ``δẋ = A δx + B δu``, ``δu = K δx``; ``A_cl = A + B K``.

    Attributes
    ----------
    controller : str
    gains : ndarray, shape (n, 4)
        Gains in use per joint, ``kp1 + Δkp1(0), kd1 + Δkd1(0), kp2 + Δkp2(0), kd2 + Δkd2(0)``.
    equilibrium : ArmEquilibrium
    A : ndarray, shape (4n, 4n)
    B : ndarray, shape (4n, n)
    K : ndarray, shape (n, 4n)
    A_cl : ndarray, shape (4n, 4n)
    eigs : tuple of complex
        Eigenvalues of ``A_cl``, 1/s.
    K_method : {"exact", "finite-difference"}
        ``exact`` at a zero-error equilibrium (nominal model); under model mismatch the
        errors at the equilibrium are not zero, the regulators' slopes enter, and ``K``
        is the central finite difference.
    fd_error : dict of str to float
        Largest absolute difference between ``A, B, K`` and central finite differences
        of the compiled plant and law.
    """

    controller: str
    gains: NDArray[np.float64]
    equilibrium: ArmEquilibrium
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    K: NDArray[np.float64]
    A_cl: NDArray[np.float64]
    eigs: tuple[complex, ...]
    K_method: str
    fd_error: dict[str, float]

    @property
    def max_real_eig(self) -> float:
        """Largest real part of the continuous eigenvalues, 1/s (< 0: stable)."""
        return max(z.real for z in self.eigs)


def _plant_jacobians(x: NDArray[np.float64], p: ArmParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact ``A, B`` at a rest point with ``D q̈ = 0`` (the bias and ``∂D⁻¹/∂q`` terms vanish)."""
    n = p.n
    q = x[:n]
    dinv = np.linalg.inv(arm_terms(q, np.zeros(n), p).D)
    kd = np.diag(p.K)
    jinv = np.diag(1.0 / np.asarray(p.J))
    a = np.zeros((4 * n, 4 * n))
    eye = np.eye(n)
    a[:n, n:2 * n] = eye
    a[n:2 * n, :n] = -dinv @ (gravity_jacobian(q, p) + kd)
    a[n:2 * n, 2 * n:3 * n] = dinv @ kd
    a[2 * n:3 * n, 3 * n:] = eye
    a[3 * n:, :n] = jinv @ kd
    a[3 * n:, 2 * n:3 * n] = -jinv @ kd
    a[3 * n:, 3 * n:] = -jinv @ np.diag(p.B)
    b = np.zeros((4 * n, n))
    b[3 * n:, :] = jinv
    return a, b


def _law_gradients(q: NDArray[np.float64], model: ArmParams, eff: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact ``∂u/∂x`` at a zero-error rest point, for gain sets ``eff`` of shape (..., n, 4).

    ``u = P2 (θ_d − θ) − D2 θ̇ + τ_d``, ``τ_d = D̂ v + Ĉ q̇ + ĝ``, ``θ_d = q + K̂⁻¹ τ_d``,
    ``v = P1 e1 + D1 e2``: with ``T = ∂ĝ/∂q − D̂ P1``, ``∂u/∂q = P2 (I + K̂⁻¹ T) + T``,
    ``∂u/∂q̇ = −(P2 K̂⁻¹ + I) D̂ D1``, ``∂u/∂θ = −P2``, ``∂u/∂θ̇ = −D2`` (``Ĉ q̇`` is quadratic
    in ``q̇``; the regulators' slopes multiply zero errors).
    """
    n = model.n
    dm = arm_terms(q, np.zeros(n), model).D
    gq = gravity_jacobian(q, model)
    kinv = 1.0 / np.asarray(model.K)
    p1, d1, p2, d2 = (eff[..., j] for j in range(4))  # (..., n)
    t = gq - dm * p1[..., None, :]  # T = G' − D̂ P1: column k scaled by P1_k
    eye = np.eye(n)
    kq = p2[..., :, None] * (eye + kinv[:, None] * t) + t
    kqd = -(p2 * kinv + 1.0)[..., :, None] * (dm * d1[..., None, :])  # (P2 K̂⁻¹ + I) is diagonal
    out = np.zeros((*eff.shape[:-2], n, 4 * n))
    out[..., :, :n] = kq
    out[..., :, n:2 * n] = kqd
    idx = np.arange(n)
    out[..., idx, 2 * n + idx] = -p2
    out[..., idx, 3 * n + idx] = -d2
    return out


def _fd_jacobians(
    gains: ArmGains, x: NDArray[np.float64], u: NDArray[np.float64], ref: NDArray[np.float64],
    p: NDArray[np.float64], model: NDArray[np.float64], dom: NDArray[np.float64], h: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Central finite differences of the compiled plant (``A``, ``B``) and law (``K``)."""
    n = int(p[0])
    a = np.empty((4 * n, 4 * n))
    k = np.empty((n, 4 * n))
    for i in range(4 * n):
        dx = np.zeros(4 * n)
        dx[i] = h
        a[:, i] = (_rhs(x + dx, u, p) - _rhs(x - dx, u, p)) / (2 * h)
        k[:, i] = (_law(gains, x + dx, ref, model, dom) - _law(gains, x - dx, ref, model, dom)) / (2 * h)
    b = np.empty((4 * n, n))
    for j in range(n):
        du = np.zeros(n)
        du[j] = h
        b[:, j] = (_rhs(x, u + du, p) - _rhs(x, u - du, p)) / (2 * h)
    return a, b, k


def _effective(gains: ArmGains, dom: NDArray[np.float64]) -> NDArray[np.float64]:
    return effective_arm_gains_batch(gains.name, gains.to_array(), (dom[0], dom[1]), (dom[2], dom[3]))[0]


def arm_linearize(
    gains: ArmGains,
    plant: ArmParams,
    set_point: ArrayLike,
    model: ArmParams | None = None,
    *,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
    fd_step: float = 1e-6,
) -> ArmLinearization:
    """Linearize the arm's true closed loop about its equilibrium at ``set_point``.

    Parameters
    ----------
    gains : ArmGains
    plant : ArmParams
    set_point : array_like, shape (n,)
        Joint-space set point ``q_d``, rad.
    model : ArmParams, optional
        The controller's model (the plant by default).
    e_domain, de_domain : (float, float)
        FLR input domains.
    fd_step : float
        Finite-difference step.

    Returns
    -------
    ArmLinearization
    """
    p = _arm(plant)
    mdl = p if model is None else _arm(model, "model")
    eq = arm_equilibrium(gains, p, set_point, mdl, e_domain, de_domain)
    dom = _domains(e_domain, de_domain)
    n = p.n
    x = np.array(eq.x)
    ref = reference_array(eq.set_point, n)
    a, b = _plant_jacobians(x, p)
    a_fd, b_fd, k_fd = _fd_jacobians(gains, x, np.array(eq.u), ref, p.to_array(), mdl.to_array(), dom,
                                     float(fd_step))
    eff = _effective(gains, dom)
    if eq.nominal:
        k = _law_gradients(x[:n], mdl, eff)
        method = "exact"
    else:
        k = k_fd
        method = "finite-difference"
    a_cl = a + b @ k
    return ArmLinearization(
        controller=gains.name, gains=_readonly(eff), equilibrium=eq, A=_readonly(a), B=_readonly(b),
        K=_readonly(k), A_cl=_readonly(a_cl), eigs=_sorted_eigs(np.linalg.eigvals(a_cl)), K_method=method,
        fd_error={"A": float(np.max(np.abs(a - a_fd))), "B": float(np.max(np.abs(b - b_fd))),
                  "K": float(np.max(np.abs(k - k_fd)))},
    )


# --------------------------------------------------------------------------- sampled data


@dataclass(frozen=True, eq=False)
class ArmDiscreteMap:
    """Linearized sampled-data map of one control period, ``δx(n+1) = M δx(n)``, ``M = Φ + Γ K``.

    Attributes
    ----------
    method : {"zoh", "euler", "rk4"}
        ``zoh``: exact zero-order hold, ``[Φ Γ] = [I 0] exp([[A, B], [0, 0]] Tc)``;
        ``euler``: the simulator's ``Tc/dt`` forward-Euler steps with ``u`` held,
        ``Φ = (I + dt A)^N``, ``Γ = Σ_{i<N} (I + dt A)^i dt B``; ``rk4``: ``N`` RK4 steps.
    control_period, dt : float
        s.
    Phi : ndarray, shape (4n, 4n)
    Gamma : ndarray, shape (4n, n)
    M : ndarray, shape (4n, 4n)
    eigs : tuple of complex
    spectral_radius : float
        ``max |eig(M)|``; < 1: locally asymptotically stable.
    continuous_equivalent : tuple of complex
        ``log(z) / Tc``, 1/s.
    open_loop_spectral_radius : float
        ``max |eig(Φ)|``.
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


def _period(a: NDArray[np.float64], b: NDArray[np.float64], method: str, tc: float,
            dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(Φ, Γ)`` with ``Γ`` of shape (4n, n): :func:`period_matrices` per input column."""
    if method not in DISCRETIZATIONS:
        raise ConfigError(f"unknown discretization {method!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    cols = []
    phi = np.empty(0)
    for j in range(b.shape[1]):
        phi, gam = period_matrices(a, b[:, j], method, tc, dt)
        cols.append(gam)
    return phi, np.stack(cols, axis=1)


def arm_discretize(
    lin: ArmLinearization, method: str = "zoh", control_period: float = 0.05, dt: float = 0.005
) -> ArmDiscreteMap:
    """The one-control-period map of an arm linearization.

    Parameters
    ----------
    lin : ArmLinearization
    method : {"zoh", "euler", "rk4"}
    control_period : float
        ``Tc``, s.
    dt : float
        Integration step of the ``euler``/``rk4`` maps, s.
    """
    phi, gam = _period(np.array(lin.A), np.array(lin.B), method, float(control_period), float(dt))
    m = phi + gam @ np.array(lin.K)
    z = _sorted_eigs(np.linalg.eigvals(m))
    return ArmDiscreteMap(
        method=method, control_period=float(control_period), dt=float(dt), Phi=_readonly(phi),
        Gamma=_readonly(gam), M=_readonly(m), eigs=z, spectral_radius=float(max(abs(v) for v in z)),
        continuous_equivalent=_log_eigs(z, float(control_period)),
        open_loop_spectral_radius=float(np.max(np.abs(np.linalg.eigvals(phi)))),
    )


# --------------------------------------------------------------------------- batch


def _gain_rows(gains: ArrayLike, n: int) -> NDArray[np.float64]:
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 1:
        g = g[None, :]
    if g.ndim != 2 or g.shape[1] != N_JOINT_GAINS * n:
        raise ParameterError(f"gains must have shape (B, {N_JOINT_GAINS * n}) (packed ArmGains), got {np.shape(gains)}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return g


def effective_arm_gains_batch(
    controller: str, gains: ArrayLike,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Gains in use at zero error, shape (B, n, 4): ``kp1 + Δkp1(0, 0)``, … per joint.

    ``gains`` has shape (B, 12 n) or (12 n,) (:meth:`ArmGains.to_array` layout).
    """
    arm_controller_mode(controller)
    g = np.asarray(gains, dtype=np.float64)
    width = g.shape[-1] if g.ndim >= 1 else 0
    if width % N_JOINT_GAINS or width == 0:
        raise ParameterError(f"gains must have a multiple of {N_JOINT_GAINS} columns, got shape {g.shape}")
    rows = _gain_rows(g, width // N_JOINT_GAINS).reshape(-1, width // N_JOINT_GAINS, N_JOINT_GAINS)
    dom = tuple(float(v) for v in _domains(e_domain, de_domain))
    a_kp, b_kp, a_kd, b_kd = _zero_error_weights((dom[0], dom[1], dom[2], dom[3]))
    eff = rows[..., 0:4].copy()
    for used, col, at in zip(USES_FLR[controller], (4, 8), (0, 2), strict=True):
        if used:
            eff[..., at] += a_kp * rows[..., col] + b_kp * rows[..., col + 1]
            eff[..., at + 1] += a_kd * rows[..., col + 2] + b_kd * rows[..., col + 3]
    return eff


def arm_spectral_radius_batch(
    controller: str,
    gains: ArrayLike,
    plant: ArmParams,
    set_point: ArrayLike,
    method: str = "euler",
    *,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Spectral radius of the one-period map for many gain sets (nominal model).

    The equilibrium, hence ``A, B, Φ, Γ``, does not depend on the gains: they are built
    once; ``K`` is the exact gradient of :func:`arm_linearize` evaluated on arrays of
    gains; eigenvalues of the stacked ``(B, 4n, 4n)`` maps by :func:`numpy.linalg.eigvals`.

    Parameters
    ----------
    controller : str
        One of :data:`~flexjoint.arm.control.ARM_CONTROLLERS`.
    gains : array_like, shape (B, 12 n) or (12 n,)
        Packed gains (:meth:`ArmGains.to_array`).
    plant : ArmParams
        Plant and controller model.
    set_point : array_like, shape (n,)
        ``q_d``, rad.
    method : {"euler", "zoh", "rk4"}
    control_period, dt : float
        s.
    e_domain, de_domain : (float, float)

    Returns
    -------
    ndarray, shape (B,)
    """
    arm_controller_mode(controller)
    p = _arm(plant)
    n = p.n
    r = _set_point(set_point, n)
    g = _gain_rows(gains, n)
    x = np.concatenate([r, np.zeros(n), r + arm_terms(r, np.zeros(n), p).g / np.asarray(p.K), np.zeros(n)])
    a, b = _plant_jacobians(x, p)
    phi, gam = _period(a, b, method, float(control_period), float(dt))
    eff = effective_arm_gains_batch(controller, g, e_domain, de_domain)
    k = _law_gradients(r, p, eff)  # (B, n, 4n)
    m = phi[None, :, :] + gam[None, :, :] @ k
    return np.asarray(np.max(np.abs(np.linalg.eigvals(m)), axis=-1))


def arm_is_stable_batch(
    controller: str,
    gains: ArrayLike,
    plant: ArmParams,
    set_point: ArrayLike,
    method: str = "euler",
    margin: float = 0.0,
    *,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.bool_]:
    """``ρ(M) < 1 − margin`` for many gain sets (see :func:`arm_spectral_radius_batch`)."""
    mg = float(margin)
    if not (math.isfinite(mg) and 0.0 <= mg < 1.0):
        raise ParameterError(f"margin must lie in [0, 1), got {margin!r}")
    rho = arm_spectral_radius_batch(controller, gains, plant, set_point, method, control_period=control_period,
                                    dt=dt, e_domain=e_domain, de_domain=de_domain)
    return np.asarray(rho < 1.0 - mg)
