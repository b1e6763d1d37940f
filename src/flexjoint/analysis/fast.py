"""Fast, vectorized local-stability check for tuners.

:func:`spectral_radius_batch` returns the spectral radius of the linearized
one-control-period map ``M = Φ + Γ Kᵀ`` for many gain sets at once;
:func:`is_stable_batch` thresholds it. The construction is the one of
:func:`flexjoint.analysis.linear.linearize` and
:func:`flexjoint.analysis.linear.discretize`, in batch:

* for the cascades the equilibrium (hence ``A``, ``B``, ``Φ``, ``Γ``) does not depend
  on the gains: ``Φ, Γ`` are computed once per (plant, set point, method) and cached;
* ``K`` is the exact symbolic gradient of the law, evaluated on arrays of gains
  (it is polynomial in the gains: ``kp2 · kp1`` products appear through ``x3d``);
* for the fuzzy variants the gains are shifted by the FLR outputs at zero error.
  These are linear in the bounds, ``Δk(0) = a l + b u``, with ``(a, b)`` read once
  from the compiled regulator; the FLR slopes do not enter the linearization at
  zero error (they multiply a zero error);
* for ``single-pd`` the equilibrium has an offset depending on ``kp``: it is found
  by vectorized bisection and ``Φ, Γ`` are built per gain set;
* eigenvalues of the stacked ``(B, 4, 4)`` maps by :func:`numpy.linalg.eigvals`.

Cost: a few microseconds per gain set for the cascades (one batched 4×4
eigenvalue problem each), after a one-off symbolic setup of a fraction of a second.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers import CONTROLLERS, GAIN_FIELDS, USES_FLR, controller_mode
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from ..plant import PlantParams
from ._symbolic import equilibrium_jacobian_functions
from .linear import DISCRETIZATIONS, _domains, _plant, period_matrices

__all__ = ["effective_gains_batch", "is_stable_batch", "spectral_radius_batch"]

_N = len(GAIN_FIELDS)


@lru_cache(maxsize=16)
def _zero_error_weights(dom: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """``(a_kp, b_kp, a_kd, b_kd)`` with ``Δk(0, 0) = a l + b u`` (exact: outputs are linear in bounds)."""
    a_kp, a_kd = flr_scalar(0.0, 0.0, *dom, 1.0, 0.0, 1.0, 0.0)
    b_kp, b_kd = flr_scalar(0.0, 0.0, *dom, 0.0, 1.0, 0.0, 1.0)
    return float(a_kp), float(b_kp), float(a_kd), float(b_kd)


def _gains_array(gains: ArrayLike) -> NDArray[np.float64]:
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim == 1:
        g = g[None, :]
    if g.ndim != 2 or g.shape[1] != _N:
        raise ParameterError(f"gains must have shape (B, {_N}) in GAIN_FIELDS order, got {np.shape(gains)}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return g


def effective_gains_batch(
    controller: str,
    gains: ArrayLike,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Gains in use at the equilibrium, ``(B, 4)``: ``kp1 + Δkp1(0)``, … (cascades).

    For ``single-pd`` returns ``(B, 2)``: ``(kp, kd)``.
    """
    controller_mode(controller)
    g = _gains_array(gains)
    if controller == "single-pd":
        return g[:, 12:14].copy()
    dom = tuple(float(v) for v in _domains(e_domain, de_domain))
    a_kp, b_kp, a_kd, b_kd = _zero_error_weights((dom[0], dom[1], dom[2], dom[3]))
    eff = g[:, 0:4].copy()
    use1, use2 = USES_FLR[controller]
    for use, col in ((use1, 4), (use2, 8)):
        if use:
            at = col // 2 - 2  # 4 -> 0, 8 -> 2
            eff[:, at] += a_kp * g[:, col] + b_kp * g[:, col + 1]
            eff[:, at + 1] += a_kd * g[:, col + 2] + b_kd * g[:, col + 3]
    return eff


@lru_cache(maxsize=64)
def _cascade_period(
    plant: tuple[float, ...], x1e: float, method: str, control_period: float, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    fns = equilibrium_jacobian_functions()
    a = fns.A(x1e, *plant).reshape(4, 4)
    b = fns.B(x1e, *plant).reshape(4)
    phi, gam = period_matrices(a, b, method, control_period, dt)
    phi.setflags(write=False)
    gam.setflags(write=False)
    return phi, gam


def _single_equilibrium(kp: NDArray[np.float64], r: float, p: PlantParams) -> NDArray[np.float64]:
    """Vectorized bisection for the single-PD equilibrium link angle (``kp > 0``).

    Solves ``x4' = 0`` at rest, i.e. ``kp (r - x1) = m g l cos(x1)``, on the bracket of
    :func:`flexjoint.analysis.linear.equilibrium`.
    """
    fns = equilibrium_jacobian_functions()
    pa = p.to_array()
    c = p.mgl / kp + 1.0
    lo, hi = r - c, r + c

    def resid(x1: NDArray[np.float64]) -> NDArray[np.float64]:
        x3 = x1 + p.mgl * np.cos(x1) / p.k
        u = fns.u_single(x1, 0.0, x3, 0.0, r, 0.0, kp, 0.0, *pa)[..., 0]
        return fns.plant_rhs(x1, 0.0, x3, 0.0, u, 0.0, 0.0, *pa)[..., 3]

    f_lo = resid(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f_mid = resid(mid)
        left = np.sign(f_mid) == np.sign(f_lo)
        lo = np.where(left, mid, lo)
        f_lo = np.where(left, f_mid, f_lo)
        hi = np.where(left, hi, mid)
        if np.all(hi - lo <= 4e-16 * np.maximum(1.0, np.abs(mid))):
            break
    return 0.5 * (lo + hi)


def spectral_radius_batch(
    controller: str,
    gains: ArrayLike,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    method: str = "euler",
    *,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Spectral radius of the linearized one-period map for many gain sets.

    Parameters
    ----------
    controller : str
        One of :data:`flexjoint.controllers.CONTROLLERS`.
    gains : array_like, shape (B, 14) or (14,)
        Packed gains in :data:`flexjoint.controllers.GAIN_FIELDS` order.
    plant : PlantParams, optional
        Plant parameters (the paper's by default).
    set_point : float
        Link set point ``x1d``, rad.
    method : {"euler", "zoh", "rk4"}
        ``euler`` (default): the exact map of the simulator's ``Tc/dt`` forward-Euler
        steps with the torque held; ``zoh``: the exact sampled-data map of the
        continuous plant; ``rk4``: the simulator's RK4 option.
    control_period, dt : float
        ``Tc`` and the integration step, s.
    e_domain, de_domain : (float, float)
        FLR input domains.

    Returns
    -------
    ndarray, shape (B,)
        ``max |eig(M)|``; < 1 means locally asymptotically stable. For
        ``single-pd`` rows with ``kp <= 0`` (no bracketed equilibrium) it is ``inf``.

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> rho = spectral_radius_batch("pd-pd", paper_preset("pd-pd").to_array())
    >>> rho.shape, bool(rho[0] < 1)
    ((1,), True)

    Another registered controller (a classical baseline such as ``lqr``) is passed on to
    :func:`flexjoint.analysis.family_spectral_radius_batch` with its own packed parameters.
    """
    if controller not in CONTROLLERS:
        from .baselines import family_spectral_radius_batch

        return family_spectral_radius_batch(controller, gains, plant, set_point, method,
                                            control_period=control_period, dt=dt)
    controller_mode(controller)
    if method not in DISCRETIZATIONS:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    p = _plant(plant)
    r = float(set_point)
    if not math.isfinite(r):
        raise ParameterError(f"set_point must be finite, got {set_point!r}")
    g = _gains_array(gains)
    fns = equilibrium_jacobian_functions()
    pa = tuple(float(v) for v in p.to_array())
    if controller != "single-pd":
        eff = effective_gains_batch(controller, g, e_domain, de_domain)
        phi, gam = _cascade_period(pa, r, method, float(control_period), float(dt))
        k = fns.K_cascade(r, eff[:, 0], eff[:, 1], eff[:, 2], eff[:, 3], *pa)
        m = phi[None, :, :] + gam[None, :, None] * k[:, None, :]
        return np.max(np.abs(np.linalg.eigvals(m)), axis=-1)
    kp, kd = g[:, 12], g[:, 13]
    out = np.full(g.shape[0], np.inf)
    ok = kp > 0
    if np.any(ok):
        x1e = _single_equilibrium(kp[ok], r, p)
        a = fns.A(x1e, *pa).reshape(-1, 4, 4)
        b = fns.B(x1e, *pa).reshape(-1, 4)
        phi, gam = period_matrices(a, b, method, float(control_period), float(dt))
        k = fns.K_single(x1e, kp[ok], kd[ok], *pa)
        m = phi + gam[:, :, None] * k[:, None, :]
        out[ok] = np.max(np.abs(np.linalg.eigvals(m)), axis=-1)
    return out


def is_stable_batch(
    controller: str,
    gains: ArrayLike,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    method: str = "euler",
    margin: float = 0.0,
    *,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.bool_]:
    """Local stability of the equilibrium for many gain sets: ``ρ(M) < 1 - margin``.

    Parameters are those of :func:`spectral_radius_batch`; ``margin`` (>= 0, < 1)
    demands a contraction of at least ``1 - margin`` per control period.

    Returns
    -------
    ndarray of bool, shape (B,)
    """
    mg = float(margin)
    if not (math.isfinite(mg) and 0.0 <= mg < 1.0):
        raise ParameterError(f"margin must lie in [0, 1), got {margin!r}")
    rho = spectral_radius_batch(
        controller, gains, plant, set_point, method, control_period=control_period, dt=dt,
        e_domain=e_domain, de_domain=de_domain,
    )
    return np.asarray(rho < 1.0 - mg)
