"""Controllers (docs/method.md §4): single PD, cascaded PD and its fuzzy variants.

The control laws exist once, as the compiled pure function :func:`control_law`;
the batch kernel, the Gymnasium-facing per-step API, the analysis and
:func:`control` (the Python-facing wrapper) all call it.

Gains are held in :class:`ControllerSpec` (frozen, validated). The kernel reads
them packed as a float vector in :data:`GAIN_FIELDS` order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numba
import numpy as np
import tomllib
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, check_keys, read_toml_file
from .errors import ConfigError, ParameterError
from .families import ControllerFamily, register_controller_family
from .fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from .integrators import rebind
from .plant import PlantParams

__all__ = [
    "CASCADE",
    "CONTROLLERS",
    "GAIN_FIELDS",
    "ControlOutput",
    "ControllerSpec",
    "FLRBounds",
    "control",
    "control_law",
    "controller_mode",
    "fuzzy_domain_array",
    "load_gains",
    "paper_preset",
]

#: Controller names, in kernel mode order (mode = index).
CONTROLLERS: tuple[str, ...] = ("single-pd", "pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")

#: Layout of the packed gain vector read by the kernel.
GAIN_FIELDS: tuple[str, ...] = (
    "kp1", "kd1", "kp2", "kd2",
    "flr1_kp_l", "flr1_kp_u", "flr1_kd_l", "flr1_kd_u",
    "flr2_kp_l", "flr2_kp_u", "flr2_kd_l", "flr2_kd_u",
    "kp", "kd",
)
N_GAINS = len(GAIN_FIELDS)


def _flr_keys(flr: str) -> tuple[str, str, str, str]:
    """Flat names of one regulator's bounds (``flr1`` -> ``flr1_kp_l``, …, ``flr1_kd_u``)."""
    return (f"{flr}_kp_l", f"{flr}_kp_u", f"{flr}_kd_l", f"{flr}_kd_u")


#: Which fuzzy regulators each controller uses: name -> (FLR1, FLR2).
USES_FLR: dict[str, tuple[bool, bool]] = {
    "single-pd": (False, False),
    "pd-pd": (False, False),
    "fuzzy-fuzzy": (True, True),
    "fuzzy-pd": (True, False),
    "pd-fuzzy": (False, True),
}


def controller_mode(name: str) -> int:
    """Kernel mode number of a controller name; :class:`ConfigError` if unknown."""
    try:
        return CONTROLLERS.index(name)
    except ValueError:
        raise ConfigError(
            f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}"
        ) from None


def fuzzy_domain_array(
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN
) -> NDArray[np.float64]:
    """Pack the FLR input domains ``[e_lo, e_hi, de_lo, de_hi]`` for the kernel."""
    return np.array([*e_domain, *de_domain], dtype=np.float64)


def _flr_pair(which: str | None, name: str, pair: Any) -> tuple[float, float]:
    """Check one FLR bound pair ``[l, u]``; messages name the regulator (``flr1``/``flr2``) if known."""
    label = f"FLR bound {name}" if which is None else f"{which} bound {name}"
    where = name if which is None else f"{name} in [{which}]"
    if not isinstance(pair, (list, tuple)) or len(pair) != 2:
        raise ConfigError(f"{label} must be a pair [l, u], got {pair!r}; give {where} as [l, u]")
    try:
        return as_real(f"{label}[0]", pair[0]), as_real(f"{label}[1]", pair[1])
    except ParameterError as exc:
        raise ParameterError(f"{exc}; give {where} as two finite numbers [l, u]") from None


@dataclass(frozen=True)
class FLRBounds:
    """Output bounds of one fuzzy regulator.

    Parameters
    ----------
    kp : (float, float)
        ``(Δkp^l, Δkp^u)``: the NB and PB singletons of Δkp.
    kd : (float, float)
        ``(Δkd^l, Δkd^u)``: the NB and PB singletons of Δkd.
    """

    kp: tuple[float, float]
    kd: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            object.__setattr__(self, name, _flr_pair(None, name, getattr(self, name)))

    @property
    def worst_case(self) -> tuple[float, float]:
        """``(min(l, u) for kp, min(l, u) for kd)``: the most negative adjustments."""
        return min(self.kp), min(self.kd)

    def to_dict(self) -> dict[str, list[float]]:
        """Return ``{"kp": [l, u], "kd": [l, u]}``."""
        return {"kp": list(self.kp), "kd": list(self.kd)}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller and its gains.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    kp1, kd1 : float
        Sub-plant 1 (link) PD gains, 1/s² and 1/s.
    kp2, kd2 : float
        Sub-plant 2 (motor) PD gains, N·m/rad and N·m·s/rad.
    flr1, flr2 : FLRBounds, optional
        Fuzzy regulator bounds; required by the variants that use them.
    kp, kd : float, optional
        Single-PD gains (N·m/rad, N·m·s/rad); required by ``single-pd``.

    Notes
    -----
    Fields a controller does not use may still be set (so one gains file serves
    the whole ablation); they are ignored by the control law.
    """

    name: str
    kp1: float | None = None
    kd1: float | None = None
    kp2: float | None = None
    kd2: float | None = None
    flr1: FLRBounds | None = None
    flr2: FLRBounds | None = None
    kp: float | None = None
    kd: float | None = None
    _required: tuple[str, ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        controller_mode(self.name)
        for f in ("kp1", "kd1", "kp2", "kd2", "kp", "kd"):
            v = getattr(self, f)
            if v is not None:
                object.__setattr__(self, f, as_real(f"gain {f}", v))
        for f in ("flr1", "flr2"):
            v = getattr(self, f)
            if v is not None and not isinstance(v, FLRBounds):
                if isinstance(v, Mapping):
                    check_keys(f"[{f}]", v, ("kp", "kd"))
                    missing = [k for k in ("kp", "kd") if k not in v]
                    if missing:
                        raise ConfigError(f"[{f}] is missing {', '.join(missing)}")
                    object.__setattr__(self, f, FLRBounds(kp=_flr_pair(f, "kp", v["kp"]),
                                                          kd=_flr_pair(f, "kd", v["kd"])))
                else:
                    raise ConfigError(f"{f} must be FLRBounds or a table, got {type(v).__name__}")
        need = self.required_fields(self.name)
        missing = [f for f in need if getattr(self, f) is None]
        if missing:
            raise ConfigError(
                f"controller {self.name!r} needs {', '.join(missing)}; add them to the gains"
            )

    @staticmethod
    def required_fields(name: str) -> tuple[str, ...]:
        """Fields a controller needs."""
        controller_mode(name)
        if name == "single-pd":
            return ("kp", "kd")
        flr1, flr2 = USES_FLR[name]
        return ("kp1", "kd1", "kp2", "kd2") + (("flr1",) if flr1 else ()) + (("flr2",) if flr2 else ())

    @staticmethod
    def flat_fields(name: str) -> tuple[str, ...]:
        """The :data:`GAIN_FIELDS` names a controller uses, in :data:`GAIN_FIELDS` order.

        Examples
        --------
        >>> ControllerSpec.flat_fields("fuzzy-pd")
        ('kp1', 'kd1', 'kp2', 'kd2', 'flr1_kp_l', 'flr1_kp_u', 'flr1_kd_l', 'flr1_kd_u')
        """
        need: set[str] = set()
        for f in ControllerSpec.required_fields(name):
            need.update(_flr_keys(f) if f.startswith("flr") else (f,))
        return tuple(n for n in GAIN_FIELDS if n in need)

    @property
    def mode(self) -> int:
        """Kernel mode number."""
        return controller_mode(self.name)

    def with_controller(self, name: str) -> ControllerSpec:
        """The same gains under another controller name (validated)."""
        return replace(self, name=name)

    def to_array(self) -> NDArray[np.float64]:
        """Pack into the kernel's gain vector (:data:`GAIN_FIELDS`); unused slots are 0."""
        flat = self.flat()
        return np.array([flat.get(k, 0.0) for k in GAIN_FIELDS], dtype=np.float64)

    def flat(self) -> dict[str, float]:
        """Set gains keyed by :data:`GAIN_FIELDS` names (e.g. ``flr1_kp_l``)."""
        out: dict[str, float] = {}
        for f in ("kp1", "kd1", "kp2", "kd2", "kp", "kd"):
            v = getattr(self, f)
            if v is not None:
                out[f] = v
        for f in ("flr1", "flr2"):
            b = getattr(self, f)
            if b is not None:
                out[f"{f}_kp_l"], out[f"{f}_kp_u"] = b.kp
                out[f"{f}_kd_l"], out[f"{f}_kd_u"] = b.kd
        return out

    def with_flat(self, **values: float) -> ControllerSpec:
        """Return a copy with gains replaced by :data:`GAIN_FIELDS`-named values."""
        check_keys("gain names", values, GAIN_FIELDS)
        flat = {**self.flat(), **values}
        return ControllerSpec.from_flat(self.name, flat)

    @classmethod
    def from_flat(cls, name: str, flat: Mapping[str, float]) -> ControllerSpec:
        """Build from :data:`GAIN_FIELDS`-named values (a tuner's parameter dict)."""
        check_keys("gain names", flat, GAIN_FIELDS)
        kwargs: dict[str, Any] = {f: flat[f] for f in ("kp1", "kd1", "kp2", "kd2", "kp", "kd") if f in flat}
        for f in ("flr1", "flr2"):
            keys = _flr_keys(f)
            present = [k in flat for k in keys]
            if all(present):
                kwargs[f] = FLRBounds(kp=_flr_pair(f, "kp", (flat[keys[0]], flat[keys[1]])),
                                      kd=_flr_pair(f, "kd", (flat[keys[2]], flat[keys[3]])))
            elif any(present):
                raise ConfigError(f"{f} needs all of {', '.join(keys)}")
        return cls(name=name, **kwargs)

    def to_mapping(self) -> dict[str, Any]:
        """The gains-file layout of docs/method.md §8 (``kp1 … kd2``, ``[flr1]``, ``[flr2]``, ``kp``, ``kd``)."""
        out: dict[str, Any] = {}
        for f in ("kp1", "kd1", "kp2", "kd2", "kp", "kd"):
            v = getattr(self, f)
            if v is not None:
                out[f] = v
        for f in ("flr1", "flr2"):
            b = getattr(self, f)
            if b is not None:
                out[f] = b.to_dict()
        return out

    def to_toml(self) -> str:
        """Serialize in the gains-file format read by :func:`load_gains`."""
        import tomli_w

        return f"# flexjoint gains for controller {self.name}\n" + tomli_w.dumps(self.to_mapping())

    @classmethod
    def from_mapping(cls, name: str, data: Mapping[str, Any], where: str = "gains") -> ControllerSpec:
        """Build from the TOML layout; unknown keys are an error."""
        check_keys(where, data, ("kp1", "kd1", "kp2", "kd2", "kp", "kd", "flr1", "flr2"))
        return cls(name=name, **dict(data))


def paper_preset(name: str = "fuzzy-fuzzy") -> ControllerSpec:
    """The paper's tuned values (docs/method.md §4.5) for controller ``name``."""
    text = resources.files("flexjoint").joinpath("presets/paper.toml").read_text("utf-8")
    return ControllerSpec.from_mapping(name, tomllib.loads(text), where="preset 'paper'")


def load_gains(source: str | Path, name: str) -> Any:
    """Read gains for controller ``name`` from ``"paper"``, ``"default"`` or a TOML file.

    For the paper's controllers ``"paper"`` and ``"default"`` are the paper's tuned values
    and the file holds the layout of :meth:`ControllerSpec.to_mapping`. For another
    registered family (the classical baselines of :mod:`flexjoint.baselines`) both give
    the family's documented default parameters and the file is read by the family's
    ``from_mapping`` (e.g. ``log10_q1 = 3.0`` … for ``lqr``).

    Returns
    -------
    ControllerSpec or the family's spec object

    Raises
    ------
    ConfigError
        If the controller is unknown, the file is missing, unreadable, not valid TOML,
        holds unknown keys, wrong types, or lacks a gain the controller needs.
    """
    from .families import controller_family

    family = controller_family(name)
    if family is not CASCADE:
        return _load_family_gains(family, source, name)
    if str(source) in ("paper", "default"):
        return paper_preset(name)
    path = Path(source)
    data = read_toml_file(path, "gains file", "give 'paper' or a .toml path")
    try:
        return ControllerSpec.from_mapping(name, data, where=f"gains file {str(path)!r}")
    except ConfigError:
        raise
    except ValueError as exc:  # ParameterError from a non-finite or non-numeric value
        raise ConfigError(f"gains file {str(path)!r}: {exc}") from None
    except TypeError as exc:
        raise ConfigError(f"gains file {str(path)!r}: {exc}") from None


def _load_family_gains(family: ControllerFamily, source: str | Path, name: str) -> Any:
    """``load_gains`` for a family other than the paper's: its defaults or its gains-file layout."""
    if str(source) in ("paper", "default"):
        if family.default_spec is None:
            raise ConfigError(f"controller {name!r} has no default gains; give a gains file")
        return family.default_spec(name)
    if family.from_mapping is None:
        raise ConfigError(f"controller family {family.name!r} cannot read gains files")
    path = Path(source)
    data = read_toml_file(path, "gains file", "give 'default' or a .toml path")
    where = f"gains file {str(path)!r}"
    try:
        return family.from_mapping(name, data, where)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


@numba.njit(cache=True, nogil=True, error_model="numpy")
def control_law(
    mode: int,
    x1: float, x2: float, x3: float, x4: float,
    x1d: float, x1d_dot: float,
    gains: NDArray[np.float64], p: NDArray[np.float64], dom: NDArray[np.float64],
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """Evaluate a control law at one control instant, compiled.

    Parameters
    ----------
    mode : int
        Index into :data:`CONTROLLERS`.
    x1, x2, x3, x4 : float
        Plant state.
    x1d, x1d_dot : float
        Link-angle reference (rad) and its derivative (rad/s).
    gains : ndarray, shape (14,)
        Packed gains (:data:`GAIN_FIELDS`).
    p : ndarray, shape (7,)
        Packed plant parameters (:data:`flexjoint.plant.PLANT_FIELDS`).
    dom : ndarray, shape (4,)
        FLR input domains ``[e_lo, e_hi, de_lo, de_hi]``.

    Returns
    -------
    tuple of float
        ``(u, x3d, Δkp1, Δkd1, Δkp2, Δkd2)``; ``x3d`` is NaN for ``single-pd``.
    """
    e1 = x1d - x1
    e2 = x1d_dot - x2
    if mode == 0:
        return gains[12] * e1 + gains[13] * e2, math.nan, 0.0, 0.0, 0.0, 0.0
    mgl = p[1] * p[0] * p[2]
    il = p[3]
    k = p[5]
    dkp1 = 0.0
    dkd1 = 0.0
    dkp2 = 0.0
    dkd2 = 0.0
    if mode == 2 or mode == 3:
        dkp1, dkd1 = flr_scalar(e1, e2, dom[0], dom[1], dom[2], dom[3],
                                gains[4], gains[5], gains[6], gains[7])
    u1 = (gains[0] + dkp1) * e1 + (gains[1] + dkd1) * e2
    gravity = mgl * math.cos(x1)
    x3d = u1 * il / k + x1 + gravity / k
    e3 = x3d - x3
    e4 = -x4
    if mode == 2 or mode == 4:
        dkp2, dkd2 = flr_scalar(e3, e4, dom[0], dom[1], dom[2], dom[3],
                                gains[8], gains[9], gains[10], gains[11])
    u2 = (gains[2] + dkp2) * e3 + (gains[3] + dkd2) * e4
    u = u2 + u1 * il + gravity
    return u, x3d, dkp1, dkd1, dkp2, dkd2


@dataclass(frozen=True)
class ControlOutput:
    """One evaluation of a control law.

    Attributes
    ----------
    u : float
        Motor torque, N·m.
    x3d : float
        Motor-angle reference, rad (NaN for ``single-pd``).
    dkp1, dkd1, dkp2, dkd2 : float
        FLR gain adjustments (0 where a regulator is not used).
    """

    u: float
    x3d: float
    dkp1: float
    dkd1: float
    dkp2: float
    dkd2: float


def control(
    x: ArrayLike,
    x1d: float,
    x1d_dot: float,
    spec: ControllerSpec,
    params: PlantParams | None = None,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> ControlOutput:
    """Evaluate controller ``spec`` at state ``x`` and reference ``(x1d, x1d_dot)``.

    Examples
    --------
    >>> out = control([0, 0, 0, 0], 1.0, 0.0, paper_preset("pd-pd"))
    >>> round(out.u, 3)
    139.83
    """
    xv = np.asarray(x, dtype=np.float64).reshape(4)
    p = (params or PlantParams()).to_array()
    res = control_law(
        spec.mode, xv[0], xv[1], xv[2], xv[3], float(x1d), float(x1d_dot),
        spec.to_array(), p, fuzzy_domain_array(e_domain, de_domain),
    )
    return ControlOutput(*(float(v) for v in res))



#: Signals the cascade family records per control step (``x3d`` is NaN for ``single-pd``).
CASCADE_SIGNALS: tuple[str, ...] = ("x3d", "dkp1", "dkd1", "dkp2", "dkd2")


# The batch kernel inlines its whole control step (a call with array arguments, or an inlined
# function that itself calls one, costs the episode about 25 %): inline copies of the one
# source of the regulator and of the law.
_flr_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(
    rebind(flr_scalar.py_func, "_flr_inline"))
_control_law_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(
    rebind(control_law.py_func, "_control_law_inline", flr_scalar=_flr_inline))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def cascade_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """:func:`control_law` in the kernel's controller-family form (``aux`` = FLR domains)."""
    uu, x3d, dkp1, dkd1, dkp2, dkd2 = _control_law_inline(
        variant, xm[0], xm[1], xm[2], xm[3], r[0, 0], r[0, 1], params, model, aux
    )
    u[0] = uu
    sig[0] = x3d
    sig[1] = dkp1
    sig[2] = dkd1
    sig[3] = dkp2
    sig[4] = dkd2


#: The paper's controllers as one kernel family: variants in :data:`CONTROLLERS` order,
#: parameters in :data:`GAIN_FIELDS` order, per-batch constants the FLR input domains.
CASCADE = register_controller_family(ControllerFamily(
    name="cascade", controllers=CONTROLLERS, param_names=GAIN_FIELDS, signal_names=CASCADE_SIGNALS,
    law=cascade_law, pack=lambda spec: spec.to_array(),
))
