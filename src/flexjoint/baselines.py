"""Classical baselines as controller families: LQR, feedback linearization, composite control.

Three established designs for the flexible joint, each a compiled kernel law like the
paper's controllers (docs/baselines.md has the derivations and the numbers):

* ``lqr`` — discrete-time LQR on the exact zero-order-hold model of the loop linearized
  at the set point (gravity included), with the gravity feed-forward of the equilibrium
  family: ``u = u*(r) − K (x − x*(r))``. The gain ``K`` is designed in Python before the
  kernel (python-control's ``dlqr``), once per parameter set, plant model, design point
  and control period, and packed after the weights.
* ``feedback-linearization`` — Spong's exact input–output linearization: the link angle
  has relative degree 4, ``x1'''' = α(x) + β u``, and ``u = (v − α)/β`` with the outer
  loop ``v`` placing the tracking-error poles at two ``(ω, ζ)`` pairs, fed with the
  reference's four derivatives.
* ``composite`` — singular-perturbation composite control (Spong, Khorasani &
  Kokotović): computed torque on the rigid model (link and motor locked together) plus a
  fast term damping the spring's deflection rate.

Every model term comes from the controller's own plant model (the kernel's ``model``
row), so model mismatch shows. Each family has a frozen, validated spec class
(:class:`LQRSpec`, :class:`FeedbackLinearizationSpec`, :class:`CompositeSpec`), default
parameters (the dataclass defaults, :func:`default_spec`), a flat gains-file layout (the
parameter names, ``flexjoint simulate --gains FILE.toml``) and a default tuning box.

**Single link.** These laws are written for the single flexible joint: they read the
measured state ``xm[0:4] = (x1, x2, x3, x4)``, the reference row ``r[0]`` and write
``u[0]``; the n-link arm will need its own families (the composite design generalizes
directly: ``M(q)`` for ``I_l + I_m``, the gravity vector for ``m g l cos x1``).

The torque formulas (:func:`lqr_torque`, :func:`fl_torque`, :func:`composite_torque`) are
plain arithmetic with ``numpy.cos``/``sin``: compiled, they are the kernel laws; called
with NumPy (complex) arrays, they give the analysis exact derivatives by complex-step
differentiation, so each formula exists once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, check_keys
from .controllers import CASCADE as _CASCADE  # noqa: F401  (the paper's family registers first)
from .errors import ConfigError, ParameterError
from .families import ControllerFamily, register_controller_family
from .plant import PLANT_FIELDS, PlantParams, plant_rhs

__all__ = [
    "BASELINES",
    "COMPOSITE",
    "COMPOSITE_FIELDS",
    "FEEDBACK_LINEARIZATION",
    "FL_FIELDS",
    "LQR",
    "LQR_FIELDS",
    "LQR_GAIN_FIELDS",
    "CompositeSpec",
    "FeedbackLinearizationSpec",
    "LQRDesign",
    "LQRSpec",
    "baseline_family",
    "composite_law",
    "composite_torque",
    "default_spec",
    "design_set_point",
    "fl_coefficients",
    "fl_law",
    "fl_torque",
    "kernel_rows",
    "law_output",
    "lqr_design",
    "lqr_gains_batch",
    "lqr_law",
    "lqr_torque",
    "plant_jacobians",
]

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Packed parameters of ``lqr`` (the tuner's names): base-10 logarithms of the diagonal
#: state weights ``Q = diag(10**log10_q1, …, 10**log10_q4)`` and of the input weight
#: ``R = 10**log10_r``.
LQR_FIELDS: tuple[str, ...] = ("log10_q1", "log10_q2", "log10_q3", "log10_q4", "log10_r")
#: The designed gain the kernel row carries after :data:`LQR_FIELDS` (``u = u* − K (x − x*)``).
LQR_GAIN_FIELDS: tuple[str, ...] = ("K1", "K2", "K3", "K4")
#: Packed parameters of ``feedback-linearization``: the two pole pairs of the error dynamics,
#: ``s² + 2 ζ_i ω_i s + ω_i²`` (ω in rad/s, ζ dimensionless).
FL_FIELDS: tuple[str, ...] = ("omega1", "zeta1", "omega2", "zeta2")
#: Packed parameters of ``composite``: slow (rigid-model) PD gains ``kp_s`` (1/s²), ``kd_s``
#: (1/s) and the fast spring-damping gain ``kv`` (N·m·s/rad).
COMPOSITE_FIELDS: tuple[str, ...] = ("kp_s", "kd_s", "kv")

#: Names of the baseline controllers (one family each; the family has the same name).
BASELINES: tuple[str, ...] = ("lqr", "feedback-linearization", "composite")


# ------------------------------------------------------------------------------ torque laws

def lqr_torque(
    x1: Any, x2: Any, x3: Any, x4: Any, r0: Any, k1: Any, k2: Any, k3: Any, k4: Any,
    g: Any, m: Any, l: Any, il: Any, im: Any, k: Any, mu: Any,
) -> tuple[Any, Any, Any]:
    """LQR torque with the equilibrium feed-forward: ``(u, x3*, u*)``.

    ``x*(r) = (r, 0, r + m g l cos(r)/k, 0)`` and ``u*(r) = m g l cos(r)`` are the
    model's equilibrium at link angle ``r``; ``u = u* − K (x − x*)`` (N·m). Works on
    floats (compiled into the kernel law) and on NumPy arrays, complex ones included.
    """
    u_ff = m * g * l * np.cos(r0)
    x3d = r0 + u_ff / k
    u = u_ff - (k1 * (x1 - r0) + k2 * x2 + k3 * (x3 - x3d) + k4 * x4)
    return u, x3d, u_ff


def fl_coefficients(w1: Any, z1: Any, w2: Any, z2: Any) -> tuple[Any, Any, Any, Any]:
    """``(c0, c1, c2, c3)`` of ``(s² + 2 ζ1 ω1 s + ω1²)(s² + 2 ζ2 ω2 s + ω2²) = s⁴ + c3 s³ + c2 s² + c1 s + c0``."""
    a1 = 2.0 * z1 * w1
    b1 = w1 * w1
    a2 = 2.0 * z2 * w2
    b2 = w2 * w2
    return b1 * b2, a1 * b2 + a2 * b1, b1 + b2 + a1 * a2, a1 + a2


def fl_torque(
    x1: Any, x2: Any, x3: Any, x4: Any, r0: Any, r1: Any, r2: Any, r3: Any, r4: Any,
    c0: Any, c1: Any, c2: Any, c3: Any,
    g: Any, m: Any, l: Any, il: Any, im: Any, k: Any, mu: Any,
) -> tuple[Any, Any, Any]:
    """Feedback-linearizing torque: ``(u, x3d, v)``.

    With ``a = m g l / I_l`` and ``κ = k / I_l`` of the model, the output ``y = x1`` has

    * ``y''  = −a cos x1 − κ (x1 − x3)``,
    * ``y''' = a x2 sin x1 − κ (x2 − x4)``,
    * ``y'''' = α(x) + β u`` with ``α = a x2² cos x1 + (a sin x1 − κ) y'' +
      κ ((k/I_m)(x1 − x3) − (μ/I_m) x4)`` and ``β = k/(I_l I_m)``.

    The outer loop ``v = r'''' + c3 (r''' − y''') + c2 (r'' − y'') + c1 (r' − x2) +
    c0 (r − x1)`` and ``u = (v − α)/β`` make the error ``e = r − x1`` obey
    ``e'''' + c3 e''' + c2 e'' + c1 e' + c0 e = 0`` (exact model, continuous time).
    ``x3d = r + (I_l r'' + m g l cos r)/k`` is the motor angle the model needs for
    ``x1 = r``. Works on floats and NumPy arrays (complex ones included).
    """
    a = m * g * l / il
    kl = k / il
    s1 = np.sin(x1)
    cs1 = np.cos(x1)
    y2 = -a * cs1 - kl * (x1 - x3)
    y3 = a * s1 * x2 - kl * (x2 - x4)
    alpha = a * cs1 * x2 * x2 + (a * s1 - kl) * y2 + kl * ((k / im) * (x1 - x3) - (mu / im) * x4)
    beta = kl / im
    v = r4 + c3 * (r3 - y3) + c2 * (r2 - y2) + c1 * (r1 - x2) + c0 * (r0 - x1)
    u = (v - alpha) / beta
    x3d = r0 + (il * r2 + m * g * l * np.cos(r0)) / k
    return u, x3d, v


def composite_torque(
    x1: Any, x2: Any, x3: Any, x4: Any, r0: Any, r1: Any, r2: Any, kp: Any, kd: Any, kv: Any,
    g: Any, m: Any, l: Any, il: Any, im: Any, k: Any, mu: Any,
) -> tuple[Any, Any, Any]:
    """Composite torque ``(u, u_s, u_f)``: rigid-model computed torque plus fast damping.

    Slow part, on the rigid model ``(I_l + I_m) q'' + μ q' + m g l cos q = u`` (link and
    motor locked, ``q = x1``): ``u_s = (I_l + I_m)(r'' + kd (r' − x2) + kp (r − x1)) +
    m g l cos x1 + μ x2``. Fast part: ``u_f = kv (x2 − x4)``, damping the spring's
    deflection rate (zero on the slow manifold, where ``x4 = x2``). N·m.
    """
    us = (il + im) * (r2 + kd * (r1 - x2) + kp * (r0 - x1)) + m * g * l * np.cos(x1) + mu * x2
    uf = kv * (x2 - x4)
    return us + uf, us, uf


_lqr_torque_nb = numba.njit(**_JIT, inline="always")(lqr_torque)
_fl_coefficients_nb = numba.njit(**_JIT, inline="always")(fl_coefficients)
_fl_torque_nb = numba.njit(**_JIT, inline="always")(fl_torque)
_composite_torque_nb = numba.njit(**_JIT, inline="always")(composite_torque)


# ------------------------------------------------------------------------------ kernel laws

@numba.njit(**_JIT, inline="always")
def lqr_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The ``lqr`` kernel law (single link): params ``LQR_FIELDS + LQR_GAIN_FIELDS``."""
    uu, x3d, u_ff = _lqr_torque_nb(
        xm[0], xm[1], xm[2], xm[3], r[0, 0], params[5], params[6], params[7], params[8],
        model[0], model[1], model[2], model[3], model[4], model[5], model[6],
    )
    u[0] = uu
    sig[0] = x3d
    sig[1] = u_ff


@numba.njit(**_JIT, inline="always")
def fl_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The ``feedback-linearization`` kernel law (single link): params ``FL_FIELDS``."""
    c0, c1, c2, c3 = _fl_coefficients_nb(params[0], params[1], params[2], params[3])
    uu, x3d, v = _fl_torque_nb(
        xm[0], xm[1], xm[2], xm[3], r[0, 0], r[0, 1], r[0, 2], r[0, 3], r[0, 4], c0, c1, c2, c3,
        model[0], model[1], model[2], model[3], model[4], model[5], model[6],
    )
    u[0] = uu
    sig[0] = x3d
    sig[1] = v


@numba.njit(**_JIT, inline="always")
def composite_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The ``composite`` kernel law (single link): params ``COMPOSITE_FIELDS``."""
    uu, us, uf = _composite_torque_nb(
        xm[0], xm[1], xm[2], xm[3], r[0, 0], r[0, 1], r[0, 2], params[0], params[1], params[2],
        model[0], model[1], model[2], model[3], model[4], model[5], model[6],
    )
    u[0] = uu
    sig[0] = us
    sig[1] = uf


# ------------------------------------------------------------------------------ spec classes

class _BaselineSpec:
    """Shared behaviour of the baseline specs (frozen dataclasses of named floats)."""

    CONTROLLER: ClassVar[str]
    FIELDS: ClassVar[tuple[str, ...]]
    name: str

    def _check_common(self) -> None:
        if self.name != self.CONTROLLER:
            raise ConfigError(f"{type(self).__name__} is the {self.CONTROLLER!r} controller, not {self.name!r}")
        for f in self.FIELDS:
            object.__setattr__(self, f, as_real(f"{self.CONTROLLER} parameter {f}", getattr(self, f)))

    def flat(self) -> dict[str, float]:
        """The parameters by name (the packed and tuner names)."""
        return {f: float(getattr(self, f)) for f in self.FIELDS}

    def to_array(self) -> NDArray[np.float64]:
        """Packed parameters in the family's ``param_names`` order."""
        return np.array([getattr(self, f) for f in self.FIELDS], dtype=np.float64)

    def to_mapping(self) -> dict[str, Any]:
        """The gains-file layout: one ``name = value`` per parameter."""
        return self.flat()

    def to_toml(self) -> str:
        """Serialize in the gains-file format read by :func:`flexjoint.load_gains`."""
        import tomli_w

        return f"# flexjoint gains for controller {self.name}\n" + tomli_w.dumps(self.to_mapping())

    def with_flat(self, **values: float) -> Any:
        """A copy with some parameters replaced (validated)."""
        check_keys(f"{self.CONTROLLER} parameters", values, self.FIELDS)
        return type(self)(**{**self.flat(), **values})

    @property
    def mode(self) -> int:
        """Variant number in the family (each baseline family has one controller)."""
        return 0

    @classmethod
    def from_flat(cls, name: str, flat: Mapping[str, float]) -> Any:
        """Build from named parameters; every parameter must be given, unknown names are an error."""
        where = f"{cls.CONTROLLER} parameters"
        check_keys(where, flat, cls.FIELDS)
        missing = [f for f in cls.FIELDS if f not in flat]
        if missing:
            raise ConfigError(f"controller {cls.CONTROLLER!r} needs {', '.join(missing)}")
        return cls(name=name, **{f: flat[f] for f in cls.FIELDS})  # type: ignore[call-arg]

    @classmethod
    def from_array(cls, name: str, row: ArrayLike) -> Any:
        """The inverse of :meth:`to_array`."""
        vals = np.asarray(row, dtype=np.float64).reshape(-1)
        if vals.size != len(cls.FIELDS):
            raise ParameterError(f"{cls.CONTROLLER} needs {len(cls.FIELDS)} packed parameters, got {vals.size}")
        return cls(name=name, **dict(zip(cls.FIELDS, vals.tolist(), strict=True)))  # type: ignore[call-arg]

    @classmethod
    def from_mapping(cls, name: str, data: Mapping[str, Any], where: str = "gains") -> Any:
        """Build from the gains-file layout; unknown keys are an error, missing keys take the defaults."""
        check_keys(where, data, cls.FIELDS)
        if name != cls.CONTROLLER:
            raise ConfigError(f"{where}: these are {cls.CONTROLLER} parameters, not {name!r}")
        return cls(name=name, **dict(data))  # type: ignore[call-arg]


@dataclass(frozen=True)
class LQRSpec(_BaselineSpec):
    """Parameters of the ``lqr`` controller: diagonal weights on a base-10 log scale.

    The cost is ``Σ_n δxₙᵀ Q δxₙ + R δuₙ²`` over the control instants with
    ``Q = diag(10**log10_q1, …, 10**log10_q4)`` (weights of ``x1 … x4`` deviations, in
    1/rad², s²/rad², 1/rad², s²/rad²) and ``R = 10**log10_r`` (1/(N·m)²). Only the ratio
    ``Q/R`` matters, so the default search space holds ``log10_r`` at 0.

    Parameters
    ----------
    name : str
        ``"lqr"``.
    log10_q1, log10_q2, log10_q3, log10_q4, log10_r : float
        Base-10 logarithms of the weights (each in ``[-12, 12]``).

    Examples
    --------
    >>> spec = LQRSpec()
    >>> spec.Q.shape, spec.R > 0
    ((4, 4), True)
    """

    CONTROLLER: ClassVar[str] = "lqr"
    FIELDS: ClassVar[tuple[str, ...]] = LQR_FIELDS

    name: str = "lqr"
    log10_q1: float = 4.0
    log10_q2: float = 2.0
    log10_q3: float = 0.0
    log10_q4: float = 0.0
    log10_r: float = 0.0

    def __post_init__(self) -> None:
        self._check_common()
        for f in self.FIELDS:
            v = getattr(self, f)
            if not -12.0 <= v <= 12.0:
                raise ParameterError(f"lqr parameter {f} = {v} is outside [-12, 12] (weights 1e-12 … 1e12)")

    @property
    def Q(self) -> NDArray[np.float64]:
        """State weight ``diag(10**log10_q1 … 10**log10_q4)``."""
        return np.diag(10.0 ** np.array([self.log10_q1, self.log10_q2, self.log10_q3, self.log10_q4]))

    @property
    def R(self) -> float:
        """Input weight ``10**log10_r``."""
        return float(10.0**self.log10_r)

    @classmethod
    def from_weights(cls, q: ArrayLike, r: float = 1.0) -> LQRSpec:
        """The spec of the diagonal weights ``q`` (4 positive numbers) and ``r`` (> 0)."""
        qa = np.asarray(q, dtype=np.float64).reshape(-1)
        if qa.size != 4 or not np.all(np.isfinite(qa)) or np.any(qa <= 0) or not (math.isfinite(r) and r > 0):
            raise ParameterError("lqr weights must be four positive numbers q and a positive r")
        return cls(log10_q1=float(np.log10(qa[0])), log10_q2=float(np.log10(qa[1])),
                   log10_q3=float(np.log10(qa[2])), log10_q4=float(np.log10(qa[3])),
                   log10_r=float(math.log10(r)))


@dataclass(frozen=True)
class FeedbackLinearizationSpec(_BaselineSpec):
    """Parameters of ``feedback-linearization``: the poles of the tracking error.

    The error ``e = x1d − x1`` obeys ``(s² + 2 ζ1 ω1 s + ω1²)(s² + 2 ζ2 ω2 s + ω2²) e = 0``
    on the exact model in continuous time.

    Parameters
    ----------
    name : str
        ``"feedback-linearization"``.
    omega1, omega2 : float
        Natural frequencies, rad/s (> 0).
    zeta1, zeta2 : float
        Damping ratios (> 0).
    """

    CONTROLLER: ClassVar[str] = "feedback-linearization"
    FIELDS: ClassVar[tuple[str, ...]] = FL_FIELDS

    name: str = "feedback-linearization"
    omega1: float = 8.0
    zeta1: float = 0.7
    omega2: float = 10.0
    zeta2: float = 0.7

    def __post_init__(self) -> None:
        self._check_common()
        for f in self.FIELDS:
            if getattr(self, f) <= 0:
                raise ParameterError(f"feedback-linearization parameter {f} must be positive, got {getattr(self, f)}")

    @property
    def poles(self) -> tuple[complex, ...]:
        """The four error-dynamics poles, 1/s (roots of both quadratics)."""
        out: list[complex] = []
        for w, z in ((self.omega1, self.zeta1), (self.omega2, self.zeta2)):
            root = np.sqrt(complex(z * z - 1.0))
            out += [w * (-z + root), w * (-z - root)]
        return tuple(out)


@dataclass(frozen=True)
class CompositeSpec(_BaselineSpec):
    """Parameters of ``composite`` (singular-perturbation composite control).

    Parameters
    ----------
    name : str
        ``"composite"``.
    kp_s : float
        Slow proportional gain, 1/s² (>= 0): the rigid error obeys ``e'' + kd_s e' + kp_s e = 0``.
    kd_s : float
        Slow derivative gain, 1/s (>= 0).
    kv : float
        Fast damping gain on the deflection rate ``x4 − x2``, N·m·s/rad (>= 0).
    """

    CONTROLLER: ClassVar[str] = "composite"
    FIELDS: ClassVar[tuple[str, ...]] = COMPOSITE_FIELDS

    name: str = "composite"
    kp_s: float = 25.0
    kd_s: float = 8.0
    kv: float = 6.0

    def __post_init__(self) -> None:
        self._check_common()
        for f in self.FIELDS:
            if getattr(self, f) < 0:
                raise ParameterError(f"composite parameter {f} must be >= 0, got {getattr(self, f)}")


_SPECS: dict[str, type[_BaselineSpec]] = {
    "lqr": LQRSpec, "feedback-linearization": FeedbackLinearizationSpec, "composite": CompositeSpec,
}


def _spec_class(name: str) -> type[_BaselineSpec]:
    try:
        return _SPECS[name]
    except KeyError:
        raise ConfigError(f"{name!r} is not a baseline controller; choose one of {', '.join(BASELINES)}") from None


def default_spec(name: str) -> Any:
    """The documented default parameters of baseline ``name`` (docs/baselines.md)."""
    return _spec_class(name)()


# ------------------------------------------------------------------------------ LQR design

def design_set_point(reference: Any) -> float:
    """The link angle the LQR gain is designed at for a reference: its amplitude ``A``, rad.

    ``A`` is the value a step, a square wave's first half and a quintic move hold, and a
    sine's peak. The gain depends on it only through the gravity gradient
    ``(m g l / I_l) sin x1`` of the linearization.
    """
    return float(reference.amplitude)


def _plant_row(plant: PlantParams | ArrayLike | None) -> NDArray[np.float64]:
    if plant is None:
        return PlantParams().to_array()
    if isinstance(plant, PlantParams):
        return plant.to_array()
    row = np.asarray(plant, dtype=np.float64).reshape(-1)
    if row.size != len(PLANT_FIELDS) or not np.all(np.isfinite(row)):
        raise ParameterError(f"a packed plant row has {len(PLANT_FIELDS)} finite numbers ({', '.join(PLANT_FIELDS)})")
    return row


def plant_jacobians(
    x: ArrayLike, u: float | ArrayLike, plant: PlantParams | ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact ``(∂f/∂x, ∂f/∂u)`` of :func:`flexjoint.plant.plant_rhs` (complex-step derivatives).

    Parameters
    ----------
    x : array_like, shape (..., 4)
        States (rad, rad/s, rad, rad/s).
    u : float or array_like, shape (...)
        Torques, N·m.
    plant : PlantParams or packed row(s) (..., 7), optional
        Plant parameters (the paper's by default).

    Returns
    -------
    A : ndarray, shape (..., 4, 4)
    B : ndarray, shape (..., 4)
        Exact to rounding: ``Im f(x + i h e_j) / h`` with ``h = 1e-30``.
    """
    xa = np.asarray(x, dtype=np.float64)
    ua = np.asarray(u, dtype=np.float64)
    pa = _plant_row(plant) if plant is None or isinstance(plant, PlantParams) else np.asarray(plant, dtype=np.float64)
    p = tuple(pa[..., i] for i in range(len(PLANT_FIELDS)))
    rhs: Any = plant_rhs.py_func  # the one formula, evaluated on complex NumPy arrays
    h = 1e-30
    shape = np.broadcast_shapes(xa.shape[:-1], ua.shape, pa.shape[:-1])
    a = np.empty(shape + (4, 4))
    for j in range(4):
        xc = [xa[..., i].astype(np.complex128) for i in range(4)]
        xc[j] = xc[j] + 1j * h
        col = rhs(xc[0], xc[1], xc[2], xc[3], ua, 0.0, 0.0, p)
        for i in range(4):
            a[..., i, j] = np.imag(col[i]) / h
    uc = ua.astype(np.complex128) + 1j * h
    colb = rhs(*(xa[..., i] for i in range(4)), uc, 0.0, 0.0, p)
    b = np.empty(shape + (4,))
    for i in range(4):
        b[..., i] = np.imag(colb[i]) / h
    return a, b


@dataclass(frozen=True, eq=False)
class LQRDesign:
    """One LQR design: the model's loop at the design point and the discrete-time gain.

    Attributes
    ----------
    set_point : float
        Design link angle ``r``, rad.
    control_period : float
        ``Tc``, s.
    x_eq : ndarray, shape (4,)
        ``x*(r) = (r, 0, r + m g l cos(r)/k, 0)`` of the model.
    u_eq : float
        ``u*(r) = m g l cos(r)``, N·m.
    A, B : ndarray
        Continuous linearization of the model at ``(x*, u*)`` (shapes (4, 4), (4,)).
    Phi, Gamma : ndarray
        Its exact zero-order-hold map over ``Tc``: ``Φ = e^{A Tc}``, ``Γ = ∫₀^Tc e^{A s} ds B``.
    Q : ndarray, shape (4, 4)
    R : float
    K : ndarray, shape (4,)
        ``dlqr(Φ, Γ, Q, R)``: ``δu = −K δx`` minimizes ``Σ δxᵀ Q δx + R δu²``.
    S : ndarray, shape (4, 4)
        The solution of the discrete algebraic Riccati equation.
    eigs : ndarray of complex, shape (4,)
        Eigenvalues of ``Φ − Γ K`` (the design's closed-loop map).
    """

    set_point: float
    control_period: float
    x_eq: NDArray[np.float64]
    u_eq: float
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    Phi: NDArray[np.float64]
    Gamma: NDArray[np.float64]
    Q: NDArray[np.float64]
    R: float
    K: NDArray[np.float64]
    S: NDArray[np.float64]
    eigs: NDArray[np.complex128]


def _zoh(a: NDArray[np.float64], b: NDArray[np.float64], tc: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    import scipy.linalg

    aug = np.zeros((5, 5))
    aug[:4, :4] = a * tc
    aug[:4, 4] = b * tc
    e = scipy.linalg.expm(aug)
    return e[:4, :4], e[:4, 4]


@lru_cache(maxsize=4096)
def _lqr_cached(weights: tuple[float, ...], model: tuple[float, ...], set_point: float, tc: float) -> LQRDesign:
    import control

    p = np.array(model)
    g, m, l, _il, _im, k, _mu = model
    mgl = m * g * l
    x_eq = np.array([set_point, 0.0, set_point + mgl * math.cos(set_point) / k, 0.0])
    u_eq = mgl * math.cos(set_point)
    a, b = plant_jacobians(x_eq, u_eq, p)
    phi, gam = _zoh(a, b, tc)
    q = np.diag(10.0 ** np.array(weights[:4]))
    r = float(10.0 ** weights[4])
    try:
        kk, s, e = control.dlqr(phi, gam[:, None], q, np.array([[r]]))
    except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
        raise ParameterError(f"lqr: no stabilizing design for weights {list(weights)} ({exc}); "
                             "choose weights of a more moderate size") from None
    kv = np.asarray(kk, dtype=np.float64).reshape(4)
    if not np.all(np.isfinite(kv)):
        raise ParameterError(f"lqr: the design for weights {list(weights)} is not finite; choose moderate weights")
    for arr in (x_eq, a, b, phi, gam, q, kv, s):
        arr.setflags(write=False)
    eigs = np.asarray(e, dtype=np.complex128)
    eigs.setflags(write=False)
    return LQRDesign(set_point=float(set_point), control_period=float(tc), x_eq=x_eq, u_eq=float(u_eq),
                     A=a, B=b, Phi=phi, Gamma=gam, Q=q, R=r, K=kv, S=np.asarray(s), eigs=eigs)


def lqr_design(
    spec: LQRSpec, model: PlantParams | ArrayLike | None = None, set_point: float = 1.0,
    control_period: float = 0.05,
) -> LQRDesign:
    """Design the LQR gain of ``spec`` for a plant model, design point and control period (cached).

    Linearizes the model at its equilibrium ``x*(set_point)`` (gravity included; exact
    Jacobians of :func:`flexjoint.plant.plant_rhs`), discretizes it exactly with a
    zero-order hold over ``control_period`` and solves ``control.dlqr``.

    Raises
    ------
    ParameterError
        If the Riccati equation has no stabilizing solution for these weights.
    """
    if not isinstance(spec, LQRSpec):
        raise ConfigError(f"lqr_design needs an LQRSpec, got {type(spec).__name__}")
    row = _plant_row(model)
    sp = as_real("set_point", set_point)
    tc = as_real("control_period", control_period)
    if tc <= 0:
        raise ParameterError(f"control_period must be positive, got {tc}")
    return _lqr_cached(tuple(float(v) for v in spec.to_array()), tuple(float(v) for v in row), sp, tc)


@lru_cache(maxsize=256)
def _design_plant(model: tuple[float, ...], set_point: float, tc: float) -> tuple[NDArray[Any], NDArray[Any]]:
    """``(Φ, Γ)`` of the model's ZOH map at its equilibrium ``x*(set_point)`` (cached, read-only)."""
    g, m, l, _il, _im, k, _mu = model
    mgl = m * g * l
    x_eq = np.array([set_point, 0.0, set_point + mgl * math.cos(set_point) / k, 0.0])
    a, b = plant_jacobians(x_eq, mgl * math.cos(set_point), np.array(model))
    phi, gam = _zoh(a, b, tc)
    phi.setflags(write=False)
    gam.setflags(write=False)
    return phi, gam


def lqr_gains_batch(
    params: ArrayLike, model: PlantParams | ArrayLike | None = None, set_point: float = 1.0,
    control_period: float = 0.05,
) -> NDArray[np.float64]:
    """LQR gains ``K`` (B, 4) of many weight rows at once, for one plant model.

    The same design as :func:`lqr_design` (the model's exact ZOH map at ``x*(set_point)``,
    the discrete algebraic Riccati equation), with the Riccati equation of every row
    solved together by the structure-preserving doubling algorithm (Chu, Fan & Lin 2005:
    quadratic convergence, a few batched 4×4 solves per iteration), which is what makes
    certifying thousands of candidate weights cheap. Rows whose iteration does not converge
    (to 1e-13 relative) are NaN. The tests check it against ``control.dlqr``.

    Parameters
    ----------
    params : array_like, shape (B, 5) or (5,)
        Rows of :data:`LQR_FIELDS`.
    model : PlantParams or packed row, optional
    set_point, control_period : float
        Design point (rad) and ``Tc`` (s).
    """
    pa = np.atleast_2d(np.asarray(params, dtype=np.float64))
    if pa.shape[1] != len(LQR_FIELDS):
        raise ParameterError(f"lqr parameters need {len(LQR_FIELDS)} columns, got {pa.shape[1]}")
    phi, gam = _design_plant(tuple(float(v) for v in _plant_row(model)), as_real("set_point", set_point),
                             as_real("control_period", control_period))
    n = pa.shape[0]
    q = 10.0 ** pa[:, :4]
    r = 10.0 ** pa[:, 4]
    eye = np.eye(4)
    a = np.broadcast_to(phi, (n, 4, 4)).copy()
    gk = np.broadcast_to(np.outer(gam, gam), (n, 4, 4)) / r[:, None, None]
    hk = np.zeros((n, 4, 4))
    hk[:, np.arange(4), np.arange(4)] = q
    done = np.zeros(n, dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(80):
            w = eye + gk @ hk
            wa = np.linalg.solve(w, a)                       # W⁻¹ A
            wg = np.linalg.solve(w, gk)                      # W⁻¹ G
            h_new = hk + np.swapaxes(a, 1, 2) @ hk @ wa      # H + Aᵀ H W⁻¹ A
            gk = gk + a @ wg @ np.swapaxes(a, 1, 2)          # G + A W⁻¹ G Aᵀ
            a = a @ wa                                       # A W⁻¹ A
            change = np.max(np.abs(h_new - hk), axis=(1, 2)) / np.maximum(np.max(np.abs(h_new), axis=(1, 2)), 1e-300)
            hk = h_new
            done = np.isfinite(change) & (change <= 1e-13)
            if np.all(done | ~np.isfinite(change)):
                break
        x = 0.5 * (hk + np.swapaxes(hk, 1, 2))
        xg = x @ gam                                          # X Γ, (n, 4)
        denom = r + xg @ gam
        k = (xg @ phi) / denom[:, None]                       # (R + Γᵀ X Γ)⁻¹ Γᵀ X Φ
    k[~done] = np.nan
    return k


# ------------------------------------------------------------------------------ kernel rows

def kernel_rows(
    name: str, params: ArrayLike, model: ArrayLike, set_point: float, control_period: float,
) -> NDArray[np.float64]:
    """The rows the compiled law of baseline ``name`` reads, for packed parameters and models.

    ``params`` (1 or B rows of the family's parameters) and ``model`` (1 or B packed
    plant rows) broadcast. ``lqr`` appends the gain ``K`` designed for each distinct
    (parameters, model) pair at ``set_point`` and ``control_period``
    (:func:`lqr_design`); the other baselines read their parameters as they are.
    """
    fam = baseline_family(name)
    pa = np.atleast_2d(np.asarray(params, dtype=np.float64))
    ma = np.atleast_2d(np.asarray(model, dtype=np.float64))
    if pa.shape[1] != len(fam.param_names) or ma.shape[1] != len(PLANT_FIELDS):
        raise ParameterError(f"{name}: parameters need {len(fam.param_names)} columns and models "
                             f"{len(PLANT_FIELDS)}, got {pa.shape[1]} and {ma.shape[1]}")
    if name != "lqr":
        return pa
    n = max(pa.shape[0], ma.shape[0])
    if pa.shape[0] not in (1, n) or ma.shape[0] not in (1, n):
        raise ParameterError(f"lqr: {pa.shape[0]} parameter rows and {ma.shape[0]} model rows do not broadcast")
    keys = np.concatenate([np.broadcast_to(pa, (n, pa.shape[1])), np.broadcast_to(ma, (n, ma.shape[1]))], axis=1)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    gains = np.empty((uniq.shape[0], 4))
    for i, row in enumerate(uniq):
        spec = LQRSpec.from_array("lqr", row[: len(LQR_FIELDS)])
        gains[i] = lqr_design(spec, row[len(LQR_FIELDS):], set_point, control_period).K
    out = np.empty((n, len(LQR_FIELDS) + len(LQR_GAIN_FIELDS)))
    out[:, : len(LQR_FIELDS)] = keys[:, : len(LQR_FIELDS)]
    out[:, len(LQR_FIELDS):] = gains[np.asarray(inverse).reshape(-1)]
    return out


def _prepare(name: str) -> Any:
    def prepare(params: Any, model: Any, reference: Any, config: Any) -> NDArray[np.float64]:
        return kernel_rows(name, params, model, design_set_point(reference), float(config.control_period))

    prepare.__name__ = f"prepare_{name.replace('-', '_')}"
    return prepare


def law_output(
    spec: Any, x: ArrayLike, r: ArrayLike, model: PlantParams | ArrayLike | None = None, *,
    set_point: float | None = None, control_period: float = 0.05,
) -> tuple[float, dict[str, float]]:
    """Evaluate a baseline's compiled kernel law once (the Python-facing form).

    Parameters
    ----------
    spec : LQRSpec, FeedbackLinearizationSpec or CompositeSpec
    x : array_like, shape (4,)
        Measured state (rad, rad/s, rad, rad/s).
    r : array_like, shape (5,) or float
        Reference value and its first four derivatives (rad, rad/s, …); a float is a
        constant reference.
    model : PlantParams or packed row, optional
        The controller's plant model (the paper's by default).
    set_point : float, optional
        LQR design point, rad (default: ``r[0]``).
    control_period : float
        ``Tc`` of the LQR design, s.

    Returns
    -------
    (u, signals)
        Torque (N·m) and the family's signals by name.
    """
    fam = baseline_family(getattr(spec, "name", ""))
    xv = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(4))
    rv = np.zeros(5)
    ra = np.asarray(r, dtype=np.float64).reshape(-1)
    rv[: ra.size] = ra
    row = _plant_row(model)
    sp = float(rv[0]) if set_point is None else as_real("set_point", set_point)
    params = kernel_rows(spec.name, spec.to_array(), row, sp, control_period)[0]
    u = np.zeros(1)
    sig = np.zeros(len(fam.signal_names))
    fam.law(0, xv, rv.reshape(1, 5), np.ascontiguousarray(params), row, np.zeros(1), np.zeros(1), u, sig)
    return float(u[0]), dict(zip(fam.signal_names, sig.tolist(), strict=True))


# ------------------------------------------------------------------------------ families

def _family(name: str, law: Any, signals: tuple[str, ...], units: dict[str, str],
            bounds: dict[str, tuple[float, float]], fixed: dict[str, float]) -> ControllerFamily:
    cls = _SPECS[name]
    return ControllerFamily(
        name=name, controllers=(name,), param_names=cls.FIELDS, signal_names=signals, law=law,
        pack=lambda spec: spec.to_array(), unpack=cls.from_array,
        prepare=_prepare(name) if name == "lqr" else None,
        from_mapping=cls.from_mapping, default_spec=lambda _name: cls(),
        signal_units=units, search_bounds=bounds, search_fixed=fixed,
    )


#: ``lqr``: signals ``x3d`` (the equilibrium motor angle ``x3*(r)``) and ``u_ff`` (``u*(r)``).
LQR = register_controller_family(_family(
    "lqr", lqr_law, ("x3d", "u_ff"), {"x3d": "rad", "u_ff": "N·m"},
    {"log10_q1": (0.0, 6.0), "log10_q2": (-2.0, 4.0), "log10_q3": (-2.0, 4.0), "log10_q4": (-2.0, 4.0)},
    {"log10_r": 0.0},
))
#: ``feedback-linearization``: signals ``x3d`` (the model's motor angle for ``x1 = r``) and the
#: outer-loop command ``v`` (the demanded ``x1''''``, rad/s⁴).
FEEDBACK_LINEARIZATION = register_controller_family(_family(
    "feedback-linearization", fl_law, ("x3d", "v"), {"x3d": "rad", "v": "rad/s⁴"},
    {"omega1": (1.0, 15.0), "zeta1": (0.3, 1.2), "omega2": (1.0, 15.0), "zeta2": (0.3, 1.2)}, {},
))
#: ``composite``: signals ``u_slow`` and ``u_fast`` (N·m).
COMPOSITE = register_controller_family(_family(
    "composite", composite_law, ("u_slow", "u_fast"), {"u_slow": "N·m", "u_fast": "N·m"},
    {"kp_s": (0.0, 100.0), "kd_s": (0.0, 20.0), "kv": (0.0, 15.0)}, {},
))

_BY_NAME: dict[str, ControllerFamily] = {f.name: f for f in (LQR, FEEDBACK_LINEARIZATION, COMPOSITE)}


def baseline_family(name: str) -> ControllerFamily:
    """The family of baseline controller ``name``."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ConfigError(f"{name!r} is not a baseline controller; choose one of {', '.join(BASELINES)}") from None

