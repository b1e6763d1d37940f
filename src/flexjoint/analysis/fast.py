"""Fast, vectorized local-stability check for tuners.

:func:`spectral_radius_batch` returns the spectral radius of the linearized
one-control-period map ``M = Φ + Γ Kᵀ`` for many gain sets at once (or the larger
radius of several maps); :func:`is_stable_batch` thresholds it.

**Which map.** A gain set is called stable when the loop is locally stable both in the
simulator and on the machine: the larger spectral radius of the simulator's own map
(``method``: ``euler`` = ``Tc/dt`` forward-Euler steps, the default; ``rk4``; or
``zoh`` for the exact integrator) and of the exact zero-order-hold map of the
continuous plant (``zoh``, the physical sampled-data loop) must be below
``1 - margin``. :data:`STABILITY_MAPS` names the choices (``maps=``):

* ``"both"`` (default) — both maps: every gain set passed is locally stable in the
  simulated episodes *and* in the sampled-data loop of the real (continuous) plant;
* ``"simulator"`` — the simulator's map only: the linearized simulated loop is stable
  (what the episodes show), but the machine's loop may not be — near the stability
  edge the two disagree (about 0.6 % of the paper's pd-pd box is stable under the Euler
  map and unstable under the exact ZOH map);
* ``"zoh"`` — the exact ZOH map only: stable on the machine (as far as the model goes),
  but a simulated Euler episode may still grow.

:func:`stability_methods` turns a choice into the discretizations to check, one source
for the tuners, the studies, the analysis report and ``flexjoint reproduce``.

The construction is the one of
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
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers import CASCADE_PARAMS, CONTROLLERS, GAIN_FIELDS, USES_FLR, controller_mode
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from ..plant import PlantParams
from ._symbolic import equilibrium_jacobian_functions
from .linear import DISCRETIZATIONS, _domains, _plant, period_matrices

__all__ = [
    "STABILITY_MAPS", "effective_gains_batch", "is_stable_batch", "spectral_radius_batch",
    "stability_methods",
]

_N = len(GAIN_FIELDS)

#: Which one-period maps a stability verdict checks (see the module docstring).
STABILITY_MAPS: tuple[str, ...] = ("both", "simulator", "zoh")


def stability_methods(simulator: str = "euler", maps: str = "both") -> tuple[str, ...]:
    """The discretizations a stability verdict checks.

    Parameters
    ----------
    simulator : {"euler", "rk4", "zoh"}
        The simulator's own map (:attr:`flexjoint.SimConfig.discretization`: ``zoh``
        for the exact integrator).
    maps : {"both", "simulator", "zoh"}
        ``both``: the simulator's map and the exact zero-order-hold map; ``simulator``:
        the simulator's map only; ``zoh``: the exact zero-order-hold map only.

    Returns
    -------
    tuple of str
        Distinct method names for :func:`spectral_radius_batch`.

    Examples
    --------
    >>> stability_methods()
    ('euler', 'zoh')
    >>> stability_methods("zoh"), stability_methods("euler", "simulator")
    (('zoh',), ('euler',))
    """
    if simulator not in DISCRETIZATIONS:
        raise ConfigError(f"unknown discretization {simulator!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    if maps not in STABILITY_MAPS:
        raise ConfigError(f"unknown stability maps {maps!r}; choose one of {', '.join(STABILITY_MAPS)}")
    if maps == "simulator":
        return (simulator,)
    if maps == "zoh":
        return ("zoh",)
    return (simulator,) if simulator == "zoh" else (simulator, "zoh")


def _methods(method: str | Sequence[str]) -> tuple[str, ...]:
    names = (method,) if isinstance(method, str) else tuple(method)
    if not names:
        raise ConfigError("give at least one discretization method")
    for m in names:
        if not isinstance(m, str) or m not in DISCRETIZATIONS:
            raise ConfigError(f"unknown method {m!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    return tuple(dict.fromkeys(names))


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
    if g.ndim != 2 or g.shape[1] not in (_N, len(CASCADE_PARAMS)):
        raise ParameterError(f"gains must have shape (B, {_N}) in GAIN_FIELDS order or (B, {len(CASCADE_PARAMS)}) "
                             f"in CASCADE_PARAMS order, got {np.shape(gains)}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    if g.shape[1] > _N:
        for c in (_N, _N + 5):  # flrN_it2, blur_e, blur_de, height_e, height_de
            if not (np.all(np.isin(g[:, c], (0.0, 1.0, 2.0))) and np.all((g[:, c + 1:c + 3] >= 0.0)
                    & (g[:, c + 1:c + 3] < 1.0)) and np.all((g[:, c + 3:c + 5] > 0.0) & (g[:, c + 3:c + 5] <= 1.0))):
                raise ParameterError(f"footprint columns of {CASCADE_PARAMS[c][:4]} out of range: "
                                     "it2 code 0, 1 or 2, blur in [0, 1), height in (0, 1]")
    return g


def _it2_zero_error(g: NDArray[np.float64], col: int, fc: int, dom: tuple[float, ...]) -> NDArray[np.float64]:
    """``(Δkp(0, 0), Δkd(0, 0))`` of the interval type-2 regulators in rows ``g`` (bounds at ``col``)."""
    from ..fuzzy_it2 import _flr_it2_rows

    return np.asarray(_flr_it2_rows(0.0, 0.0, np.array(dom, dtype=np.float64), np.ascontiguousarray(g[:, col:col + 4]),
                                    np.ascontiguousarray(g[:, fc + 1:fc + 5]),
                                    (g[:, fc] - 1.0).astype(np.int64)))


def effective_gains_batch(
    controller: str,
    gains: ArrayLike,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Gains in use at the equilibrium, ``(B, 4)``: ``kp1 + Δkp1(0)``, … (cascades).

    For ``single-pd`` returns ``(B, 2)``: ``(kp, kd)``. Rows in :data:`CASCADE_PARAMS` layout
    with interval type-2 regulators take their ``Δk(0, 0)`` from the IT2 regulator (its
    slopes, like type-1's, multiply a zero error and do not enter the linearization).
    """
    controller_mode(controller)
    g = _gains_array(gains)
    if controller == "single-pd":
        return g[:, 12:14].copy()
    dom = tuple(float(v) for v in _domains(e_domain, de_domain))
    a_kp, b_kp, a_kd, b_kd = _zero_error_weights((dom[0], dom[1], dom[2], dom[3]))
    eff = g[:, 0:4].copy()
    use1, use2 = USES_FLR[controller]
    for use, col, fc in ((use1, 4, _N), (use2, 8, _N + 5)):
        if use:
            at = col // 2 - 2  # 4 -> 0, 8 -> 2
            dkp = a_kp * g[:, col] + b_kp * g[:, col + 1]
            dkd = a_kd * g[:, col + 2] + b_kd * g[:, col + 3]
            if g.shape[1] > _N:
                it2 = g[:, fc] != 0.0
                if np.any(it2):
                    dk = _it2_zero_error(g[it2], col, fc, dom)
                    dkp[it2], dkd[it2] = dk[:, 0], dk[:, 1]
            eff[:, at] += dkp
            eff[:, at + 1] += dkd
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


def _expm_batch(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """``expm`` of stacked small matrices ``(B, n, n)`` by scaling and squaring.

    Every matrix is scaled by ``2**-s`` so that its 1-norm is at most 1/4, the Taylor
    series is summed to degree 14 (truncation below 1e-20 relative), and the result is
    squared ``s`` times. For the 5×5 ZOH blocks of the single-PD loop this is about a
    hundred times faster than :func:`scipy.linalg.expm` on a stack, and agrees with it to
    rounding (tested).
    """
    norm = float(np.max(np.sum(np.abs(m), axis=-2))) if m.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    a = m / 2.0**s
    eye = np.broadcast_to(np.eye(m.shape[-1]), m.shape)
    out = eye + a / 14.0
    for j in range(13, 0, -1):
        out = eye + (a @ out) / j
    for _ in range(s):
        out = out @ out
    return out


def _period_batch(
    a: NDArray[np.float64], b: NDArray[np.float64], method: str, control_period: float, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`period_matrices` for stacks, with the batched ``expm`` for ``zoh``."""
    if method != "zoh":
        return period_matrices(a, b, method, control_period, dt)
    nx = a.shape[-1]
    aug = np.zeros((*a.shape[:-2], nx + 1, nx + 1))
    aug[..., :nx, :nx] = a * control_period
    aug[..., :nx, nx] = b * control_period
    e = _expm_batch(aug)
    return e[..., :nx, :nx], e[..., :nx, nx]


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
    method: str | Sequence[str] = "euler",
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
    gains : array_like, shape (B, 14), (14,), (B, 24) or (24,)
        Packed gains in :data:`flexjoint.controllers.GAIN_FIELDS` order, or in
        :data:`flexjoint.controllers.CASCADE_PARAMS` order (interval type-2 regulators).
    plant : PlantParams, optional
        Plant parameters (the paper's by default).
    set_point : float
        Link set point ``x1d``, rad.
    method : {"euler", "zoh", "rk4"} or sequence of them
        ``euler`` (default): the exact map of the simulator's ``Tc/dt`` forward-Euler
        steps with the torque held; ``zoh``: the exact sampled-data map of the
        continuous plant; ``rk4``: the simulator's RK4 option. Several names (e.g.
        ``stability_methods()``, i.e. ``("euler", "zoh")``) give the larger radius.
    control_period, dt : float
        ``Tc`` and the integration step, s.
    e_domain, de_domain : (float, float)
        FLR input domains.

    Returns
    -------
    ndarray, shape (B,)
        ``max |eig(M)|`` (the maximum over the maps given); < 1 means locally
        asymptotically stable. For ``single-pd`` rows with ``kp <= 0`` (no bracketed
        equilibrium) it is ``inf``.

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> rho = spectral_radius_batch("pd-pd", paper_preset("pd-pd").to_array())
    >>> rho.shape, bool(rho[0] < 1)
    ((1,), True)

    Another registered controller (a classical baseline such as ``lqr``) is passed on to
    :func:`flexjoint.analysis.family_spectral_radius_batch` with its own packed parameters.
    """
    methods = _methods(method)
    if controller not in CONTROLLERS:
        from .baselines import family_spectral_radius_batch

        radii = [family_spectral_radius_batch(controller, gains, plant, set_point, name,
                                              control_period=control_period, dt=dt) for name in methods]
        return np.max(np.stack(radii), axis=0)  # the larger radius over the maps given
    controller_mode(controller)
    p = _plant(plant)
    r = float(set_point)
    if not math.isfinite(r):
        raise ParameterError(f"set_point must be finite, got {set_point!r}")
    g = _gains_array(gains)
    fns = equilibrium_jacobian_functions()
    pa = tuple(float(v) for v in p.to_array())
    if controller != "single-pd":
        eff = effective_gains_batch(controller, g, e_domain, de_domain)
        k = fns.K_cascade(r, eff[:, 0], eff[:, 1], eff[:, 2], eff[:, 3], *pa)
        rho = np.zeros(g.shape[0])
        for name in methods:
            phi, gam = _cascade_period(pa, r, name, float(control_period), float(dt))
            m = phi[None, :, :] + gam[None, :, None] * k[:, None, :]
            rho = np.maximum(rho, np.max(np.abs(np.linalg.eigvals(m)), axis=-1))
        return rho
    kp, kd = g[:, 12], g[:, 13]
    out = np.full(g.shape[0], np.inf)
    ok = kp > 0
    if np.any(ok):
        x1e = _single_equilibrium(kp[ok], r, p)
        a = fns.A(x1e, *pa).reshape(-1, 4, 4)
        b = fns.B(x1e, *pa).reshape(-1, 4)
        k = fns.K_single(x1e, kp[ok], kd[ok], *pa)
        rho = np.zeros(int(ok.sum()))
        for name in methods:
            phi, gam = _period_batch(a, b, name, float(control_period), float(dt))
            m = phi + gam[:, :, None] * k[:, None, :]
            rho = np.maximum(rho, np.max(np.abs(np.linalg.eigvals(m)), axis=-1))
        out[ok] = rho
    return out


def is_stable_batch(
    controller: str,
    gains: ArrayLike,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    method: str = "euler",
    margin: float = 0.0,
    *,
    maps: str = "both",
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.bool_]:
    """Local stability of the equilibrium for many gain sets: ``ρ < 1 - margin``.

    By default ``ρ`` is the larger spectral radius of the simulator's map
    (``method``) and of the exact zero-order-hold map, so a gain set passes only when
    its loop is locally stable both in the simulation and on the machine.

    Parameters
    ----------
    controller, gains, plant, set_point
        As for :func:`spectral_radius_batch`.
    method : {"euler", "rk4", "zoh"}
        The simulator's own map (``zoh`` for the exact integrator).
    margin : float
        ``0 <= margin < 1``: demands a contraction of at least ``1 - margin`` per
        control period.
    maps : {"both", "simulator", "zoh"}
        Which maps must pass (:func:`stability_methods`): both (default), the
        simulator's only, or the exact ZOH map only.
    control_period, dt, e_domain, de_domain
        As for :func:`spectral_radius_batch`.

    Returns
    -------
    ndarray of bool, shape (B,)

    Examples
    --------
    >>> import numpy as np
    >>> from flexjoint.controllers import GAIN_FIELDS
    >>> g = np.zeros(len(GAIN_FIELDS)); g[:4] = 30.19, 1.107, 142.34, 11.46
    >>> bool(is_stable_batch("pd-pd", g, maps="simulator")[0]), bool(is_stable_batch("pd-pd", g)[0])
    (True, False)
    """
    mg = float(margin)
    if not (math.isfinite(mg) and 0.0 <= mg < 1.0):
        raise ParameterError(f"margin must lie in [0, 1), got {margin!r}")
    rho = spectral_radius_batch(
        controller, gains, plant, set_point, stability_methods(method, maps),
        control_period=control_period, dt=dt, e_domain=e_domain, de_domain=de_domain,
    )
    return np.asarray(rho < 1.0 - mg)
