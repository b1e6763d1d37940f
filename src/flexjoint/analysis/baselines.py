"""Linear analysis of the classical baselines, and loop margins of every controller.

The closed loop of a baseline (:mod:`flexjoint.baselines`) is linearized at its
equilibrium, then sampled like the paper's controllers (:func:`flexjoint.analysis.discretize`):

* :func:`linearize_baseline` — the true closed loop (plant and the compiled law, with
  the controller's own model) about its equilibrium, as a :class:`Linearization`: exact
  Jacobians by complex-step differentiation of the one source of each formula
  (:func:`flexjoint.plant.plant_rhs` and the baseline's torque function), analytic gains
  for ``lqr`` (``−K``) and ``composite``, all checked against central finite differences
  of the compiled plant and kernel law (``fd_error``);
* :func:`family_spectral_radius_batch` — spectral radius of the one-control-period map
  for many parameter sets (and true plants, and controller models) at once, for every
  registered controller: the paper's delegate to
  :func:`flexjoint.analysis.spectral_radius_batch`; :func:`family_is_stable_batch`
  thresholds it (what the safe tuner certifies with);
* :func:`loop_margins` — classical gain and phase margins with the loop broken at the plant
  input, on the sampled (zero-order-hold by default) model, by python-control, for every
  controller (``pd-pd`` too);
* :func:`analyze_baseline` → :class:`BaselineReport` (``flexjoint analyze --controller lqr``).

With a model that differs from the plant the equilibrium moves (the feed-forward is the
model's): it is found by Newton's method on the link angle, vectorized.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_real
from ..baselines import (
    BASELINES,
    LQRSpec,
    baseline_family,
    composite_torque,
    fl_coefficients,
    fl_torque,
    kernel_rows,
    lqr_design,
    lqr_gains_batch,
    lqr_torque,
    plant_jacobians,
)
from ..controllers import CONTROLLERS, ControllerSpec
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN
from ..plant import PLANT_FIELDS, PlantParams, plant_rhs
from .linear import (
    DISCRETIZATIONS,
    DiscreteMap,
    Equilibrium,
    Linearization,
    _readonly,
    _sorted_eigs,
    discretize,
    linearize,
    period_matrices,
)

__all__ = [
    "BaselineReport",
    "LoopMargins",
    "analyze_baseline",
    "family_is_stable_batch",
    "family_spectral_radius_batch",
    "is_baseline_spec",
    "linearize_baseline",
    "loop_margins",
]

_H = 1e-30  # complex step


def is_baseline_spec(spec: Any) -> bool:
    """Whether ``spec`` is one of the baseline spec objects (:mod:`flexjoint.baselines`)."""
    return getattr(spec, "name", None) in BASELINES and not isinstance(spec, ControllerSpec)


def _check_spec(spec: Any) -> Any:
    if not is_baseline_spec(spec):
        raise ConfigError(f"expected a baseline spec ({', '.join(BASELINES)}), got {type(spec).__name__}")
    return spec


def _rows(name: str, value: PlantParams | ArrayLike | None) -> NDArray[np.float64]:
    """Packed plant rows (n, 7) of a PlantParams, a row, rows, or None (the paper's)."""
    if value is None:
        return PlantParams().to_array()[None, :]
    if isinstance(value, PlantParams):
        return value.to_array()[None, :]
    if isinstance(value, Sequence) and value and isinstance(value[0], PlantParams):
        return np.stack([p.to_array() for p in value])  # type: ignore[union-attr]
    arr = np.atleast_2d(np.asarray(value, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != len(PLANT_FIELDS) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be PlantParams or finite packed rows of shape (B, {len(PLANT_FIELDS)})")
    return arr


# ----------------------------------------------------------------------------- torque in NumPy

def _torque(name: str, x: Sequence[Any], r0: Any, krows: NDArray[Any], model: NDArray[Any]) -> Any:
    """The baseline's torque on (complex) arrays: ``x`` four arrays, a constant reference ``r0``."""
    x1, x2, x3, x4 = x
    g, m, l, il, im, k, mu = (model[..., i] for i in range(len(PLANT_FIELDS)))
    if name == "lqr":
        return lqr_torque(x1, x2, x3, x4, r0, krows[..., 5], krows[..., 6], krows[..., 7], krows[..., 8],
                          g, m, l, il, im, k, mu)[0]
    if name == "feedback-linearization":
        c0, c1, c2, c3 = fl_coefficients(krows[..., 0], krows[..., 1], krows[..., 2], krows[..., 3])
        return fl_torque(x1, x2, x3, x4, r0, 0.0, 0.0, 0.0, 0.0, c0, c1, c2, c3, g, m, l, il, im, k, mu)[0]
    return composite_torque(x1, x2, x3, x4, r0, 0.0, 0.0, krows[..., 0], krows[..., 1], krows[..., 2],
                            g, m, l, il, im, k, mu)[0]


def _law_gradient(
    name: str, x: NDArray[np.float64], r0: Any, krows: NDArray[np.float64], model: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(∂u/∂x (..., 4), ∂u/∂r (...))`` by complex steps (exact to rounding)."""
    cols = []
    for j in range(4):
        xc = [x[..., i].astype(np.complex128) for i in range(4)]
        xc[j] = xc[j] + 1j * _H
        cols.append(np.imag(_torque(name, xc, r0, krows, model)) / _H)
    xr = [x[..., i].astype(np.complex128) for i in range(4)]
    dr = np.imag(_torque(name, xr, np.asarray(r0, dtype=np.complex128) + 1j * _H, krows, model)) / _H
    return np.stack(cols, axis=-1), np.asarray(dr, dtype=np.float64)


def _x_rest(x1: Any, plant: NDArray[Any]) -> list[Any]:
    """The true plant's state at rest at link angle ``x1`` (spring balancing gravity)."""
    g, m, l, k = plant[..., 0], plant[..., 1], plant[..., 2], plant[..., 5]
    return [x1, x1 * 0.0, x1 + m * g * l * np.cos(x1) / k, x1 * 0.0]


def _equilibrium_x1(
    name: str, r0: float, krows: NDArray[np.float64], model: NDArray[np.float64], plant: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Closed-loop equilibrium link angles (vectorized Newton); NaN where it does not converge.

    At rest the plant needs ``k (x3 − x1) = m g l cos x1`` and ``u = k (x3 − x1)``; with
    ``x3`` from the first, ``h(x1) = u(x_rest(x1)) − m g l cos x1 = 0`` (true plant). With
    the model equal to the plant, ``x1 = r`` solves it exactly for every baseline.
    """
    n = max(krows.shape[0], model.shape[0], plant.shape[0])
    same = model.shape == plant.shape and np.array_equal(model, plant)
    x1 = np.full(n, float(r0))
    if same:
        return x1
    mgl = plant[..., 1] * plant[..., 0] * plant[..., 2]
    for _ in range(60):
        xc = x1.astype(np.complex128) + 1j * _H
        h = _torque(name, _x_rest(xc, plant), r0, krows, model) - mgl * np.cos(xc)
        hv = np.real(h)
        dh = np.imag(h) / _H
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(dh != 0, hv / dh, np.nan)
        x1 = x1 - step
        if np.all(~np.isfinite(step) | (np.abs(step) <= 1e-15 * (1.0 + np.abs(x1)))):
            break
    hv = np.real(_torque(name, _x_rest(x1, plant), r0, krows, model) - mgl * np.cos(x1))
    bad = ~np.isfinite(x1) | (np.abs(hv) > 1e-9 * (1.0 + mgl)) | (np.abs(x1 - r0) > math.pi)
    return np.where(bad, np.nan, x1)


# ----------------------------------------------------------------------------- batch stability

def _params_rows(name: str, params: ArrayLike) -> NDArray[np.float64]:
    fam = baseline_family(name)
    g = np.atleast_2d(np.asarray(params, dtype=np.float64))
    n = len(fam.param_names)
    if g.ndim != 2 or g.shape[1] != n:
        raise ParameterError(f"{name} parameters must have shape (B, {n}) in the order "
                             f"{', '.join(fam.param_names)}, got {np.shape(params)}")
    if not np.all(np.isfinite(g)):
        raise ParameterError(f"{name} parameters must be finite")
    spec_cls = type(fam.default_spec(name)) if fam.default_spec is not None else None
    if spec_cls is not None:
        for row in np.unique(g, axis=0):
            spec_cls.from_array(name, row)  # validates (e.g. positive frequencies)
    return g


def _kernel_rows_batch(
    name: str, g: NDArray[np.float64], models: NDArray[np.float64], r: float, tc: float,
) -> NDArray[np.float64]:
    """:func:`flexjoint.baselines.kernel_rows` with the LQR gains of all rows solved together."""
    if name != "lqr":
        return g
    n = max(g.shape[0], models.shape[0])
    gb = np.broadcast_to(g, (n, g.shape[1]))
    mb = np.broadcast_to(models, (n, models.shape[1]))
    out = np.empty((n, g.shape[1] + 4))
    out[:, : g.shape[1]] = gb
    uniq, inverse = np.unique(mb, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    for i, row in enumerate(uniq):
        sel = inverse == i
        out[sel, g.shape[1]:] = lqr_gains_batch(gb[sel], row, r, tc)
    return out


def family_spectral_radius_batch(
    controller: str,
    params: ArrayLike,
    plant: PlantParams | ArrayLike | None = None,
    set_point: float = 1.0,
    discretization: str = "euler",
    *,
    model: PlantParams | ArrayLike | None = None,
    control_period: float = 0.05,
    dt: float = 0.005,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Spectral radius of the linearized one-control-period map for many parameter sets.

    The one stability check for every registered controller (what the safe tuner and the
    robustness analysis certify with): for the paper's controllers it is
    :func:`flexjoint.analysis.spectral_radius_batch`; for the baselines the closed loop
    (true plant, the compiled law with the controller's model) is linearized at its
    equilibrium, ``M = Φ + Γ Kᵀ`` is formed per row and its eigenvalues are taken.

    Parameters
    ----------
    controller : str
        A controller name (:func:`flexjoint.families.controller_names`); for the baselines
        it is also the family's name.
    params : array_like, shape (B, P) or (P,)
        Packed parameters in the family's ``param_names`` order (``GAIN_FIELDS`` for the
        paper's controllers, e.g. ``LQR_FIELDS`` for ``lqr``).
    plant : PlantParams or packed rows (B, 7), optional
        The true plant(s) (the paper's by default).
    set_point : float
        Link set point ``x1d``, rad (also the LQR design point).
    discretization : {"euler", "zoh", "rk4"}
        The simulator's ``Tc/dt`` Euler steps (default), the exact zero-order hold, or RK4.
    model : PlantParams or packed rows, optional
        The controller's own plant model (baselines only); default: the plant.
    control_period, dt : float
        ``Tc`` and the integration step, s.
    e_domain, de_domain : (float, float)
        FLR input domains (the paper's fuzzy controllers).

    Returns
    -------
    ndarray, shape (B,)
        ``max |eig(M)|`` (< 1: locally asymptotically stable); ``inf`` where no
        equilibrium was found (or, for ``single-pd``, ``kp <= 0``).

    Raises
    ------
    ConfigError
        For an unknown controller or discretization, or a ``model`` with the paper's
        controllers (their check assumes the controller knows the plant).

    Examples
    --------
    >>> from flexjoint.baselines import LQRSpec
    >>> rho = family_spectral_radius_batch("lqr", LQRSpec().to_array())
    >>> rho.shape, bool(rho[0] < 1)
    ((1,), True)
    """
    if discretization not in DISCRETIZATIONS:
        raise ConfigError(f"unknown discretization {discretization!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    r = as_real("set_point", set_point)
    tc = as_real("control_period", control_period)
    h = as_real("dt", dt)
    if controller in CONTROLLERS:
        from .fast import spectral_radius_batch

        if model is not None:
            raise ConfigError("the stability check of the paper's controllers assumes the controller's model is "
                              "the plant; give the plant only (model= applies to the baselines)")
        plants = _rows("plant", plant)
        g = np.atleast_2d(np.asarray(params, dtype=np.float64))
        if plants.shape[0] == 1:
            return spectral_radius_batch(controller, g, PlantParams(*plants[0]), r, discretization,
                                         control_period=tc, dt=h, e_domain=e_domain, de_domain=de_domain)
        n = max(plants.shape[0], g.shape[0])
        if g.shape[0] not in (1, n):
            raise ParameterError(f"{g.shape[0]} gain rows and {plants.shape[0]} plants do not broadcast")
        gb = np.broadcast_to(g, (n, g.shape[1]))
        out = np.empty(n)
        uniq, inverse = np.unique(plants, axis=0, return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        for i, row in enumerate(uniq):
            sel = inverse == i
            out[sel] = spectral_radius_batch(controller, gb[sel], PlantParams(*row), r, discretization,
                                             control_period=tc, dt=h, e_domain=e_domain, de_domain=de_domain)
        return out
    fam = baseline_family(controller)
    g = _params_rows(controller, params)
    plants = _rows("plant", plant)
    models = plants if model is None else _rows("model", model)
    n = max(g.shape[0], plants.shape[0], models.shape[0])
    for what, arr in (("parameter", g), ("plant", plants), ("model", models)):
        if arr.shape[0] not in (1, n):
            raise ParameterError(f"{arr.shape[0]} {what} rows do not broadcast to {n}")
    krows = _kernel_rows_batch(fam.name, g, models, r, tc)
    x1e = _equilibrium_x1(controller, r, krows, models, plants)
    ok = np.isfinite(x1e) & np.all(np.isfinite(np.broadcast_to(krows, (n, krows.shape[1]))), axis=1)
    out = np.full(n, np.inf)
    if not np.any(ok):
        return out
    kb = np.broadcast_to(krows, (n, krows.shape[1]))[ok]
    mb = np.broadcast_to(models, (n, models.shape[1]))[ok]
    pb = np.broadcast_to(plants, (n, plants.shape[1]))[ok]
    xe = np.stack(_x_rest(x1e[ok], pb), axis=-1)
    ue = pb[:, 1] * pb[:, 0] * pb[:, 2] * np.cos(xe[:, 0])
    kgrad, _ = _law_gradient(controller, xe, r, kb, mb)
    if plants.shape[0] == 1 and np.all(x1e[ok] == x1e[ok][0]):
        a, b = plant_jacobians(xe[0], ue[0], plants[0])
        phi, gam = period_matrices(a, b, discretization, tc, h)
        m = phi[None, :, :] + gam[None, :, None] * kgrad[:, None, :]
    else:
        a, b = plant_jacobians(xe, ue, pb)
        phi, gam = period_matrices(a, b, discretization, tc, h)
        m = phi + gam[:, :, None] * kgrad[:, None, :]
    out[ok] = np.max(np.abs(np.linalg.eigvals(m)), axis=-1)
    return out


def family_is_stable_batch(
    controller: str,
    params: ArrayLike,
    plant: PlantParams | ArrayLike | None = None,
    set_point: float = 1.0,
    discretization: str = "euler",
    margin: float = 0.0,
    **kwargs: Any,
) -> NDArray[np.bool_]:
    """``family_spectral_radius_batch(...) < 1 - margin`` (``margin`` in ``[0, 1)``)."""
    mg = float(margin)
    if not (math.isfinite(mg) and 0.0 <= mg < 1.0):
        raise ParameterError(f"margin must lie in [0, 1), got {margin!r}")
    rho = family_spectral_radius_batch(controller, params, plant, set_point, discretization, **kwargs)
    return np.asarray(rho < 1.0 - mg)


# ----------------------------------------------------------------------------- linearization

def _law_fd(
    spec: Any, x: NDArray[np.float64], r0: float, krow: NDArray[np.float64], model: NDArray[np.float64], h: float,
) -> tuple[NDArray[np.float64], float]:
    """Central differences of the compiled kernel law: ``(∂u/∂x, ∂u/∂r)``."""
    fam = baseline_family(spec.name)
    u = np.zeros(1)
    sig = np.zeros(len(fam.signal_names))
    aux = np.zeros(1)
    work = np.zeros(1)
    kr = np.ascontiguousarray(krow)
    md = np.ascontiguousarray(model)

    def law(xv: NDArray[np.float64], rv: float) -> float:
        ref = np.zeros((1, 5))
        ref[0, 0] = rv
        fam.law(0, np.ascontiguousarray(xv), ref, kr, md, aux, work, u, sig)
        return float(u[0])

    k = np.empty(4)
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        k[i] = (law(x + dx, r0) - law(x - dx, r0)) / (2 * h)
    return k, (law(x, r0 + h) - law(x, r0 - h)) / (2 * h)


def _plant_fd(x: NDArray[np.float64], u: float, p: NDArray[np.float64], h: float) -> tuple[NDArray[Any], NDArray[Any]]:
    def rhs(xv: NDArray[np.float64], uv: float) -> NDArray[np.float64]:
        return np.array(plant_rhs(xv[0], xv[1], xv[2], xv[3], uv, 0.0, 0.0, p), dtype=np.float64)

    a = np.empty((4, 4))
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        a[:, i] = (rhs(x + dx, u) - rhs(x - dx, u)) / (2 * h)
    return a, (rhs(x, u + h) - rhs(x, u - h)) / (2 * h)


def _analytic_gain(spec: Any, x: NDArray[np.float64], krow: NDArray[np.float64], model: NDArray[np.float64]) -> Any:
    """``∂u/∂x`` in closed form where it is short: ``−K`` (lqr) and the composite law's."""
    if spec.name == "lqr":
        return -krow[5:9]
    if spec.name == "composite":
        g, m, l, il, im, _k, mu = model
        return np.array([-(il + im) * spec.kp_s - m * g * l * math.sin(x[0]),
                         -(il + im) * spec.kd_s + mu + spec.kv, 0.0, -spec.kv])
    return None


def linearize_baseline(
    spec: Any,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    model: PlantParams | None = None,
    control_period: float = 0.05,
    fd_step: float = 1e-6,
) -> Linearization:
    """Linearize a baseline's true closed loop about its equilibrium (continuous time).

    Parameters
    ----------
    spec : LQRSpec, FeedbackLinearizationSpec or CompositeSpec
    plant : PlantParams, optional
        The simulated plant (the paper's by default).
    set_point : float
        Constant reference ``x1d``, rad (also the LQR design point).
    model : PlantParams, optional
        The controller's model (default: the plant); the equilibrium moves when it differs.
    control_period : float
        ``Tc`` of the LQR design, s.
    fd_step : float
        Step of the finite-difference check.

    Returns
    -------
    Linearization
        ``A, B`` exact (complex-step) Jacobians of the plant at the equilibrium, ``K =
        ∂u/∂x`` of the law (``−K_lqr`` for ``lqr``, closed form for ``composite``, complex
        step for ``feedback-linearization``), ``K_ref = ∂u/∂x1d`` (reference derivatives
        held at 0, as for a step), ``B_d``; ``fd_error`` compares ``A, B, K`` with central
        differences of the compiled plant and kernel law. ``gains`` are the spec's
        parameters in the family's order.

    Raises
    ------
    ParameterError
        If the closed loop has no equilibrium near the set point (mismatched model).
    """
    spec = _check_spec(spec)
    p = plant if plant is not None else PlantParams()
    if not isinstance(p, PlantParams):
        raise ConfigError(f"plant must be PlantParams or None, got {type(p).__name__}")
    mdl = model if model is not None else p
    if not isinstance(mdl, PlantParams):
        raise ConfigError(f"model must be PlantParams or None, got {type(mdl).__name__}")
    r = as_real("set_point", set_point)
    pa, ma = p.to_array(), mdl.to_array()
    krow = kernel_rows(spec.name, spec.to_array(), ma, r, control_period)[0]
    x1e = _equilibrium_x1(spec.name, r, krow[None, :], ma[None, :], pa[None, :])[0]
    if not math.isfinite(x1e):
        raise ParameterError(f"{spec.name}: the closed loop has no equilibrium near x1d = {r} rad with this model")
    x = np.array([float(v) for v in _x_rest(x1e, pa)])
    u_eq = p.mgl * math.cos(x1e)
    a, b = plant_jacobians(x, u_eq, pa)
    kgrad, kref = _law_gradient(spec.name, x, r, krow, ma)
    analytic = _analytic_gain(spec, x, krow, ma)
    k = np.asarray(analytic if analytic is not None else kgrad, dtype=np.float64)
    a_fd, b_fd = _plant_fd(x, u_eq, pa, fd_step)
    k_fd, kref_fd = _law_fd(spec, x, r, krow, ma, fd_step)
    u_law = _law_fd_value(spec, x, r, krow, ma)
    rhs = np.array(plant_rhs(x[0], x[1], x[2], x[3], u_law, 0.0, 0.0, pa))
    bd = np.zeros((4, 2))
    bd[1, 0] = bd[3, 1] = 1.0  # d1, d2 enter x2', x4' (plant_rhs)
    a_cl = a + np.outer(b, k)
    return Linearization(
        controller=spec.name, gains=tuple(float(v) for v in spec.to_array()), adjustments=(0.0, 0.0, 0.0, 0.0),
        equilibrium=Equilibrium(x=_readonly(x), u=float(u_law), set_point=r, residual=float(np.max(np.abs(rhs)))),
        A=_readonly(a), B=_readonly(b), K=_readonly(k), A_cl=_readonly(a_cl),
        eigs=_sorted_eigs(np.linalg.eigvals(a_cl)),
        fd_error={"A": float(np.max(np.abs(a - a_fd))), "B": float(np.max(np.abs(b - b_fd))),
                  "K": float(np.max(np.abs(k - k_fd))), "K_ref": float(abs(float(kref) - kref_fd)),
                  "K_complex_step": float(np.max(np.abs(k - kgrad)))},
        K_ref=float(kref), B_d=_readonly(bd),
    )


def _law_fd_value(spec: Any, x: NDArray[np.float64], r0: float, krow: NDArray[np.float64],
                  model: NDArray[np.float64]) -> float:
    fam = baseline_family(spec.name)
    u = np.zeros(1)
    ref = np.zeros((1, 5))
    ref[0, 0] = r0
    fam.law(0, np.ascontiguousarray(x), ref, np.ascontiguousarray(krow), np.ascontiguousarray(model),
            np.zeros(1), np.zeros(1), u, np.zeros(len(fam.signal_names)))
    return float(u[0])


# ----------------------------------------------------------------------------- margins

@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of a linearized sampled-data loop broken at the plant input.

    The loop transfer function is ``L(z) = −Kᵀ (z I − Φ)⁻¹ Γ`` (negative-feedback
    convention: the closed loop is ``1 + L``), ``Φ, Γ`` the plant's one-period map.

    Attributes
    ----------
    method : str
        ``"zoh"`` (exact zero-order hold, the default) or ``"euler"``/``"rk4"``.
    control_period : float
        s.
    gain_margin : float
        The gain margin nearest to 1 in log scale (python-control's choice; < 1 is a lower
        gain margin: reducing the loop gain by that factor destabilizes); ``inf``: none.
        The phase crossovers are python-control's plus the Nyquist frequency ``π/Tc``
        when ``L(−1)`` is negative (python-control 0.10 leaves that end point out).
    gain_margin_db : float
        ``20 log10(gain_margin)``.
    upper_gain_margin, lower_gain_margin : float
        The smallest crossing above 1 (``inf`` if none) and the largest below 1 (0 if none).
    phase_margin_deg : float
        Degrees; ``inf`` if ``|L|`` never crosses 1.
    phase_crossover, gain_crossover : float
        Frequencies of the gain and phase margins, rad/s (``nan`` if none).
    stability_margin : float
        ``min |1 + L(e^{jωTc})|`` (the distance of the Nyquist curve to −1).
    open_loop_unstable : int
        Open-loop poles outside the unit circle (the Nyquist curve must encircle −1 this
        many times for the loop to be stable).
    closed_loop_spectral_radius : float
        ``max |eig(Φ + Γ Kᵀ)|``.
    """

    method: str
    control_period: float
    gain_margin: float
    gain_margin_db: float
    upper_gain_margin: float
    lower_gain_margin: float
    phase_margin_deg: float
    phase_crossover: float
    gain_crossover: float
    stability_margin: float
    open_loop_unstable: int
    closed_loop_spectral_radius: float

    def to_dict(self) -> dict[str, Any]:
        """The fields, with non-finite values as ``None`` (strict JSON)."""
        return {f.name: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for f in dataclasses.fields(self) for v in (getattr(self, f.name),)}


def margins_of(lin: Linearization, method: str = "zoh", control_period: float = 0.05,
               dt: float = 0.005) -> LoopMargins:
    """:class:`LoopMargins` of a :class:`Linearization` (loop broken at the plant input)."""
    import control

    if method not in DISCRETIZATIONS:
        raise ConfigError(f"unknown discretization {method!r}; choose one of {', '.join(DISCRETIZATIONS)}")
    tc = float(control_period)
    phi, gam = period_matrices(np.array(lin.A), np.array(lin.B), method, tc, dt)
    k = np.array(lin.K)
    unstable = int(np.sum(np.abs(np.linalg.eigvals(phi)) > 1.0))
    rho = float(np.max(np.abs(np.linalg.eigvals(phi + np.outer(gam, k)))))
    if not np.any(k):  # no feedback: L = 0 never crosses anything
        return LoopMargins(method=method, control_period=tc, gain_margin=math.inf, gain_margin_db=math.inf,
                           upper_gain_margin=math.inf, lower_gain_margin=0.0, phase_margin_deg=math.inf,
                           phase_crossover=math.nan, gain_crossover=math.nan, stability_margin=1.0,
                           open_loop_unstable=unstable, closed_loop_spectral_radius=rho)
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(phi)) and np.all(np.isfinite(gam))):
        raise ParameterError("the loop margins are undefined: the linearized loop is not finite")
    loop = control.ss(phi, gam[:, None], -k[None, :], np.zeros((1, 1)), tc)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # python-control says when it falls back from its polynomial to its frequency-response method
        warnings.simplefilter("ignore", UserWarning)
        _gm, pm, sm, _wpc, wgc, _wms = control.stability_margins(loop)
        all_gm, _pm, _sm, all_wpc = control.stability_margins(loop, returnall=True)[:4]
    gms = list(np.atleast_1d(all_gm).astype(float))
    wpcs = list(np.atleast_1d(all_wpc).astype(float))
    # python-control 0.10 reports no phase crossover at the Nyquist frequency pi/Tc, where
    # L(-1) is real: a loop whose gain can rise only until a pole leaves the unit circle
    # through z = -1 would show no upper gain margin. Add that end point.
    l_nyq = complex(np.asarray(loop(-1.0)).reshape(-1)[0])
    if l_nyq.real < 0 and abs(l_nyq.imag) <= 1e-9 * max(1.0, abs(l_nyq)):
        gms.append(-1.0 / l_nyq.real)
        wpcs.append(math.pi / tc)
    g_arr = np.array(gms, dtype=float)
    w_arr = np.array(wpcs, dtype=float)
    keep = np.isfinite(g_arr) & (g_arr > 0)
    g_arr, w_arr = g_arr[keep], w_arr[keep]
    up = g_arr[g_arr > 1.0]
    low = g_arr[g_arr < 1.0]
    if g_arr.size:
        i = int(np.argmin(np.abs(np.log(g_arr))))
        gmv, wpc = float(g_arr[i]), float(w_arr[i])
    else:
        gmv, wpc = math.inf, math.nan
    ends = [abs(1.0 + complex(np.asarray(loop(z)).reshape(-1)[0])) for z in (1.0, -1.0)]
    return LoopMargins(
        method=method, control_period=tc, gain_margin=gmv,
        gain_margin_db=20.0 * math.log10(gmv) if math.isfinite(gmv) else math.inf,
        upper_gain_margin=float(up.min()) if up.size else math.inf,
        lower_gain_margin=float(low.max()) if low.size else 0.0,
        phase_margin_deg=float(pm), phase_crossover=wpc, gain_crossover=float(wgc),
        stability_margin=float(min(float(sm), *ends)),
        open_loop_unstable=unstable, closed_loop_spectral_radius=rho,
    )


def loop_margins(
    spec: Any,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    method: str = "zoh",
    control_period: float = 0.05,
    dt: float = 0.005,
    model: PlantParams | None = None,
) -> LoopMargins:
    """Gain and phase margins of a controller's linearized loop, broken at the plant input.

    Works for every controller: the paper's (:func:`flexjoint.analysis.linearize`, e.g.
    ``pd-pd``; a fuzzy variant with its zero-error gains) and the baselines
    (:func:`linearize_baseline`). The plant is sampled over one control period
    (``method="zoh"``: the exact zero-order hold of the continuous plant) and python-control's
    :func:`control.stability_margins` reads the margins off ``L(z) = −Kᵀ (zI − Φ)⁻¹ Γ``.

    Examples
    --------
    >>> from flexjoint import paper_preset
    >>> m = loop_margins(paper_preset("pd-pd"))
    >>> m.method, m.closed_loop_spectral_radius < 1
    ('zoh', True)
    """
    if isinstance(spec, ControllerSpec):
        if model is not None:
            raise ConfigError("model= applies to the baselines; the paper's controllers are linearized with the plant")
        lin = linearize(spec, plant, set_point)
    else:
        lin = linearize_baseline(spec, plant, set_point, model=model, control_period=control_period)
    return margins_of(lin, method, control_period, dt)


# ----------------------------------------------------------------------------- report

@dataclass(frozen=True, eq=False)
class BaselineReport:
    """Linear analysis of a baseline at one set point (``flexjoint analyze --controller lqr``).

    Attributes
    ----------
    controller : str
    gains : dict of str to float
        The spec's parameters.
    plant : PlantParams
    model : PlantParams
        The controller's model.
    set_point : float
        ``x1d``, rad.
    control_period, dt : float
        s.
    linearization : Linearization
        The true closed loop about its equilibrium (continuous).
    zoh, euler : DiscreteMap
        One-period maps (exact zero-order hold; the simulator's Euler steps).
    margins : LoopMargins
        On the zero-order-hold model.
    transfer_function : control.TransferFunction
        ``X1/X1d`` of the linearized continuous closed loop with the reference's
        derivatives held at 0 (a step), from ``(A_cl, B K_ref)``.
    lqr_eigs : tuple of complex or None
        ``lqr``: eigenvalues of the design's own ZOH closed-loop map ``Φ − Γ K``.
    notes : tuple of str
    """

    controller: str
    gains: dict[str, float]
    plant: PlantParams
    model: PlantParams
    set_point: float
    control_period: float
    dt: float
    linearization: Linearization
    zoh: DiscreteMap
    euler: DiscreteMap
    margins: LoopMargins
    transfer_function: Any
    lqr_eigs: tuple[complex, ...] | None
    notes: tuple[str, ...]

    @property
    def spectral_radius_zoh(self) -> float:
        """Spectral radius of the exact zero-order-hold map."""
        return self.zoh.spectral_radius

    @property
    def spectral_radius_euler(self) -> float:
        """Spectral radius of the simulator's Euler map."""
        return self.euler.spectral_radius

    @property
    def locally_stable(self) -> bool:
        """The simulated (Euler) sampled-data loop is locally asymptotically stable."""
        return self.euler.spectral_radius < 1.0

    def to_json(self) -> dict[str, Any]:
        """The ``flexjoint analyze --json`` object (the cascade's keys, ``null`` where they do not apply)."""
        from .report import jsonable

        tf = self.transfer_function
        num = np.ravel(tf.num[0][0]).astype(float)
        den = np.ravel(tf.den[0][0]).astype(float)
        # state-space to transfer-function conversion leaves rounding-level leading terms
        small = np.abs(num) <= 1e-10 * max(float(np.max(np.abs(num))), 1e-300)
        first = int(np.argmin(small)) if not np.all(small) else num.size - 1
        num = num[first:]
        lead = den[0]
        poles = _sorted_eigs(np.roots(den)) if den.size > 1 else ()
        return {
            "tf_num": jsonable(num / lead), "tf_den": jsonable(den / lead), "poles": jsonable(poles),
            "paper_jacobian_eigs": None, "paper_jacobian_eigs_fuzzy_worst": None, "theorem1_conditions": None,
            "closed_loop_eigs_continuous": jsonable(self.linearization.eigs),
            "spectral_radius_zoh": jsonable(self.spectral_radius_zoh),
            "spectral_radius_euler": jsonable(self.spectral_radius_euler),
            "controller": self.controller, "set_point": self.set_point, "gains": jsonable(self.gains),
            "equilibrium": jsonable(self.linearization.equilibrium.x),
            "equilibrium_torque": jsonable(self.linearization.equilibrium.u),
            "K": jsonable(self.linearization.K), "K_ref": jsonable(self.linearization.K_ref),
            "fd_error": jsonable(self.linearization.fd_error),
            "continuous_equivalent_zoh": jsonable(self.zoh.continuous_equivalent),
            "continuous_equivalent_euler": jsonable(self.euler.continuous_equivalent),
            "eigs_zoh": jsonable(self.zoh.eigs), "eigs_euler": jsonable(self.euler.eigs),
            "lqr_design_eigs": jsonable(self.lqr_eigs),
            "margins_zoh": self.margins.to_dict(),
            "model": jsonable(self.model.to_dict()),
            "locally_stable": self.locally_stable,
            "notes": list(self.notes),
        }

    def to_dict(self) -> dict[str, Any]:
        """Everything as strict-JSON-safe data."""
        from .report import jsonable

        out: dict[str, Any] = jsonable({f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                                        if f.name not in ("transfer_function", "margins")})
        out["margins"] = self.margins.to_dict()
        out.update(self.to_json())
        return out

    def summary(self) -> str:
        """A readable account."""
        from .report import _fmt_eigs

        lin = self.linearization
        eq = lin.equilibrium
        m = self.margins
        lines = [
            f"Linear analysis: controller {self.controller}, set point x1d = {self.set_point:g} rad",
            "   parameters: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.gains.items()),
            "",
            "1. True closed loop about the equilibrium x* = [" + ", ".join(f"{v:.6g}" for v in eq.x)
            + f"], u* = {eq.u:.6g} N·m (residual {eq.residual:.2e})",
            "   K = du/dx: [" + ", ".join(f"{v:.6g}" for v in lin.K) + f"], K_ref = du/dx1d = {lin.K_ref:.6g}",
            f"   continuous eigenvalues: {_fmt_eigs(lin.eigs)}",
            "   exact vs finite-difference Jacobians, max |diff|: "
            + ", ".join(f"{k} {v:.2e}" for k, v in lin.fd_error.items()),
        ]
        if self.lqr_eigs is not None:
            lines.append(f"   LQR design's own ZOH closed-loop eigenvalues: {_fmt_eigs(self.lqr_eigs)}")
        for dm, label in ((self.zoh, "ZOH"), (self.euler, f"Euler ({round(self.control_period / self.dt)} steps)")):
            lines += [
                f"   {label} map over Tc = {self.control_period:g} s: spectral radius {dm.spectral_radius:.6f} "
                f"({'stable' if dm.spectral_radius < 1 else 'UNSTABLE'})",
                f"      z: {_fmt_eigs(dm.eigs)}",
                f"      log(z)/Tc: {_fmt_eigs(dm.continuous_equivalent)}",
            ]
        lines += [
            "",
            "2. Margins, loop broken at the plant input (ZOH model): "
            f"gain margin {m.gain_margin:.4g} ({m.gain_margin_db:.3g} dB; upper {m.upper_gain_margin:.4g}, "
            f"lower {m.lower_gain_margin:.4g}), phase margin {m.phase_margin_deg:.4g} deg "
            f"at {m.gain_crossover:.4g} rad/s, stability margin {m.stability_margin:.4g}, "
            f"{m.open_loop_unstable} open-loop pole(s) outside the unit circle",
        ]
        if self.notes:
            lines += ["", "Notes:"] + [f" - {n}" for n in self.notes]
        return "\n".join(lines)


_NOTES = {
    "lqr": "lqr: K = dlqr of the model's exact ZOH map at the set point; u = u*(r) - K (x - x*(r)) with the "
           "model's equilibrium family, so a non-constant reference is tracked through x*(r(t)) only.",
    "feedback-linearization": "feedback-linearization: on the exact model the continuous closed-loop "
                              "eigenvalues are the chosen error poles; the sampled loops differ because u is "
                              "held over Tc (the linearization is exact only in continuous time).",
    "composite": "composite: rigid-model computed torque plus kv (x2 - x4); valid while the slow bandwidth "
                 "stays well below the joint's flexible mode.",
}


def analyze_baseline(
    spec: Any,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    *,
    config: Any = None,
    model: PlantParams | None = None,
) -> BaselineReport:
    """Linearization, ZOH and Euler maps, margins and ``X1/X1d`` of a baseline.

    Parameters
    ----------
    spec : LQRSpec, FeedbackLinearizationSpec or CompositeSpec
    plant : PlantParams, optional
    set_point : float
        ``x1d``, rad.
    config : SimConfig, optional
        ``control_period`` and ``dt`` (the paper's by default).
    model : PlantParams, optional
        The controller's model (default: the plant).
    """
    import control

    from ..simulate import SimConfig

    spec = _check_spec(spec)
    cfg = config or SimConfig()
    if not isinstance(cfg, SimConfig):
        raise ConfigError(f"config must be a SimConfig, got {type(cfg).__name__}")
    p = plant if plant is not None else PlantParams()
    mdl = model if model is not None else p
    try:
        lin = linearize_baseline(spec, p, set_point, model=mdl, control_period=cfg.control_period)
        zoh = discretize(lin, "zoh", cfg.control_period, cfg.dt)
        eul = discretize(lin, "euler", cfg.control_period, cfg.dt)
        margins = margins_of(lin, "zoh", cfg.control_period, cfg.dt)
        c = np.zeros((1, 4))
        c[0, 0] = 1.0
        tf = control.ss2tf(control.ss(np.array(lin.A_cl), np.array(lin.B)[:, None] * lin.K_ref, c, np.zeros((1, 1))))
    except (OverflowError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise ParameterError(f"the analysis overflows for these parameters ({exc}); use parameters of a "
                             "physically meaningful size") from None
    lqr_eigs = None
    if isinstance(spec, LQRSpec):
        lqr_eigs = _sorted_eigs(lqr_design(spec, mdl, set_point, cfg.control_period).eigs)
    notes = [_NOTES[spec.name]]
    if mdl != p:
        notes.append("The controller's model differs from the plant: the equilibrium is the true loop's "
                     f"(x1* = {float(lin.equilibrium.x[0]):.6g} rad for x1d = {float(set_point):g} rad).")
    return BaselineReport(
        controller=spec.name, gains=spec.flat(), plant=p, model=mdl, set_point=float(set_point),
        control_period=float(cfg.control_period), dt=float(cfg.dt), linearization=lin, zoh=zoh, euler=eul,
        margins=margins, transfer_function=tf, lqr_eigs=lqr_eigs, notes=tuple(notes),
    )
