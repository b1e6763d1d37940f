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
from .fuzzy_it2 import (
    DEFAULT_BLUR,
    DEFAULT_HEIGHT,
    DEFAULT_TYPE_REDUCTION,
    TYPE_REDUCTIONS,
    Footprint,
    check_blur,
    check_height,
    check_type_reduction,
    flr_it2_scalar,
)
from .integrators import rebind
from .plant import PlantParams

__all__ = [
    "CASCADE",
    "CASCADE_PARAMS",
    "CONTROLLERS",
    "FOU_FIELDS",
    "FOU_SHARED",
    "FOU_TYPE1",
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


def _fou_keys(flr: str) -> tuple[str, str, str, str, str]:
    """Packed footprint names of one regulator (``flr1`` -> ``flr1_it2``, ``flr1_blur_e``, …)."""
    return (f"{flr}_it2", f"{flr}_blur_e", f"{flr}_blur_de", f"{flr}_height_e", f"{flr}_height_de")


#: Footprint columns of the packed row, after :data:`GAIN_FIELDS` (docs/type2.md): per regulator
#: its type code ``flrN_it2`` (0 = type-1, 1 = interval type-2 with Karnik–Mendel, 2 = with
#: Nie–Tan type reduction), the blur ``β`` and lower height ``h`` of its ``e`` and ``de`` inputs.
FOU_FIELDS: tuple[str, ...] = _fou_keys("flr1") + _fou_keys("flr2")
#: The cascade family's full packed layout: a row holds :data:`GAIN_FIELDS` (type-1 regulators)
#: or :data:`GAIN_FIELDS` followed by :data:`FOU_FIELDS`.
CASCADE_PARAMS: tuple[str, ...] = GAIN_FIELDS + FOU_FIELDS
#: :data:`FOU_FIELDS` values of type-1 regulators (what a 14-column row means).
FOU_TYPE1: dict[str, float] = {
    n: (1.0 if "_height_" in n else 0.0) for n in FOU_FIELDS
}
#: Shared names (tuning spaces, flat dicts): one blur or height for both inputs of a regulator.
FOU_SHARED: dict[str, tuple[str, str]] = {
    f"{flr}_{what}": (f"{flr}_{what}_e", f"{flr}_{what}_de") for flr in ("flr1", "flr2") for what in ("blur", "height")
}
#: Keys of a gains file's ``[fou]`` and ``[flrN.fou]`` tables.
FOU_KEYS: tuple[str, ...] = ("blur", "height", "type_reduction")


def it2_code(fou: Footprint | None) -> float:
    """The packed ``flrN_it2`` code of a regulator's footprint (``None``: type-1, 0)."""
    return 0.0 if fou is None else float(1 + TYPE_REDUCTIONS.index(fou.type_reduction))


def _fou_pair(name: str, value: Any) -> tuple[Any, Any]:
    """A number (both inputs) or an ``[e, de]`` pair from a gains file."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ConfigError(f"{name} must be one number or a pair [e input, de input], got {value!r}")
        return value[0], value[1]
    return value, value


def footprint_from_mapping(where: str, table: Any) -> Footprint:
    """A :class:`Footprint` from a gains-file ``[fou]`` table (``blur``, ``height``, ``type_reduction``).

    Missing keys take the documented defaults (docs/type2.md); ``blur`` and ``height`` are one
    number for both inputs or an ``[e, de]`` pair. Unknown keys are a :class:`ConfigError`, values
    out of range a :class:`ParameterError` naming the table and key.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table with keys {', '.join(FOU_KEYS)}, got {table!r}")
    check_keys(where, table, FOU_KEYS)
    be, bd = _fou_pair(f"{where} blur", table.get("blur", DEFAULT_BLUR))
    he, hd = _fou_pair(f"{where} height", table.get("height", DEFAULT_HEIGHT))
    return Footprint(
        check_blur(f"{where} blur", be), check_blur(f"{where} blur", bd),
        check_height(f"{where} height", he), check_height(f"{where} height", hd),
        check_type_reduction(f"{where} type_reduction", table.get("type_reduction", DEFAULT_TYPE_REDUCTION)),
    )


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
    fou : Footprint, optional
        Footprint of uncertainty and type reduction of an interval type-2 regulator
        (docs/type2.md); ``None`` (default): the type-1 regulator.
    """

    kp: tuple[float, float]
    kd: tuple[float, float]
    fou: Footprint | None = None

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            object.__setattr__(self, name, _flr_pair(None, name, getattr(self, name)))
        if self.fou is not None and not isinstance(self.fou, Footprint):
            raise ConfigError(f"FLRBounds.fou must be a Footprint or None, got {type(self.fou).__name__}")

    @property
    def worst_case(self) -> tuple[float, float]:
        """``(min(l, u) for kp, min(l, u) for kd)``: the most negative adjustments."""
        return min(self.kp), min(self.kd)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kp": [l, u], "kd": [l, u]}`` (and ``"fou"``: the footprint, for an IT2 regulator)."""
        out: dict[str, Any] = {"kp": list(self.kp), "kd": list(self.kd)}
        if self.fou is not None:
            out["fou"] = self.fou.to_dict()
        return out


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
                    check_keys(f"[{f}]", v, ("kp", "kd", "fou"))
                    missing = [k for k in ("kp", "kd") if k not in v]
                    if missing:
                        raise ConfigError(f"[{f}] is missing {', '.join(missing)}")
                    fou = v.get("fou")
                    if fou is not None and not isinstance(fou, Footprint):
                        fou = footprint_from_mapping(f"[{f}.fou]", fou)
                    object.__setattr__(self, f, FLRBounds(kp=_flr_pair(f, "kp", v["kp"]),
                                                          kd=_flr_pair(f, "kd", v["kd"]), fou=fou))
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
        """Pack the gains into :data:`GAIN_FIELDS` order (14 values; unused slots 0).

        The footprints of interval type-2 regulators are not in it: see :meth:`to_params`.
        """
        flat = self.flat()
        return np.array([flat.get(k, 0.0) for k in GAIN_FIELDS], dtype=np.float64)

    def to_params(self) -> NDArray[np.float64]:
        """The kernel's packed row: :meth:`to_array` for type-1 regulators, else :data:`CASCADE_PARAMS`.

        With an interval type-2 regulator (a footprint set) the row has the 24 columns of
        :data:`CASCADE_PARAMS`; a regulator without a footprint takes :data:`FOU_TYPE1`.
        """
        if not self.is_it2_any:
            return self.to_array()
        flat = {**FOU_TYPE1, **self.flat()}
        return np.array([flat.get(k, 0.0) for k in CASCADE_PARAMS], dtype=np.float64)

    @property
    def is_it2_any(self) -> bool:
        """Whether any regulator set on this spec (used or not) has a footprint."""
        return any(b is not None and b.fou is not None for b in (self.flr1, self.flr2))

    def footprints(self) -> dict[str, Footprint]:
        """The footprints of the regulators this controller *uses* that are interval type-2."""
        out: dict[str, Footprint] = {}
        for f, used in zip(("flr1", "flr2"), USES_FLR[self.name], strict=True):
            b = getattr(self, f)
            if used and b is not None and b.fou is not None:
                out[f] = b.fou
        return out

    @property
    def flr_type(self) -> str:
        """``"t1"``, or ``"it2-km"`` / ``"it2-nt"`` when the regulators it uses are interval type-2.

        Mixed regulators name each: ``"flr1-it2-km,flr2-t1"``.
        """
        fps = self.footprints()
        if not fps:
            return "t1"
        used = [f for f, u in zip(("flr1", "flr2"), USES_FLR[self.name], strict=True) if u]
        kinds = [f"it2-{fps[f].type_reduction}" if f in fps else "t1" for f in used]
        if len(set(kinds)) == 1:
            return kinds[0]
        return ",".join(f"{f}-{k}" for f, k in zip(used, kinds, strict=True))

    @property
    def label(self) -> str:
        """Row name: the controller name, with ``/it2-km`` or ``/it2-nt`` for IT2 regulators.

        Examples
        --------
        >>> paper_preset("fuzzy-fuzzy").with_footprint(Footprint.of(0.25, 0.75, "nt")).label
        'fuzzy-fuzzy/it2-nt'
        """
        kind = self.flr_type
        return self.name if kind == "t1" else f"{self.name}/{kind}"

    def with_footprint(self, fou: Footprint | None, regulators: tuple[str, ...] = ("flr1", "flr2")) -> ControllerSpec:
        """A copy whose regulators (those set among ``regulators``) get footprint ``fou`` (``None``: type-1)."""
        changes: dict[str, Any] = {}
        for f in regulators:
            if f not in ("flr1", "flr2"):
                raise ConfigError(f"regulators are 'flr1' and 'flr2', got {f!r}")
            b = getattr(self, f)
            if b is not None:
                changes[f] = replace(b, fou=fou)
        return replace(self, **changes)

    def flat(self) -> dict[str, float]:
        """Set gains keyed by :data:`CASCADE_PARAMS` names (e.g. ``flr1_kp_l``, ``flr1_blur_e``).

        The footprint names appear for interval type-2 regulators only.
        """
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
                if b.fou is not None:
                    code, be, bd, he, hd = _fou_keys(f)
                    out[code] = it2_code(b.fou)
                    out[be], out[bd] = b.fou.blur_e, b.fou.blur_de
                    out[he], out[hd] = b.fou.height_e, b.fou.height_de
        return out

    def with_flat(self, **values: float) -> ControllerSpec:
        """Return a copy with gains replaced by :data:`CASCADE_PARAMS` (or :data:`FOU_SHARED`) names."""
        check_keys("gain names", values, CASCADE_PARAMS + tuple(FOU_SHARED))
        flat = self.flat()
        for shared, pair in FOU_SHARED.items():  # a shared value replaces both per-input values
            if shared in values:
                for n in pair:
                    flat.pop(n, None)
        return ControllerSpec.from_flat(self.name, {**flat, **values})

    @classmethod
    def from_flat(cls, name: str, flat: Mapping[str, float]) -> ControllerSpec:
        """Build from :data:`CASCADE_PARAMS`-named values (a tuner's parameter dict).

        ``flrN_blur`` / ``flrN_height`` (:data:`FOU_SHARED`) set both inputs of a regulator.
        A regulator is interval type-2 when its ``flrN_it2`` code is 1 (km) or 2 (nt); it then
        needs its blur and height, and a type-1 code (0) admits only the type-1 values.
        """
        check_keys("gain names", flat, CASCADE_PARAMS + tuple(FOU_SHARED))
        vals = dict(flat)
        for shared, pair in FOU_SHARED.items():
            if shared in vals:
                both = [n for n in pair if n in vals]
                if both:
                    raise ConfigError(f"give {shared} or {', '.join(pair)}, not both")
                v = vals.pop(shared)
                vals[pair[0]] = vals[pair[1]] = v
        kwargs: dict[str, Any] = {f: vals[f] for f in ("kp1", "kd1", "kp2", "kd2", "kp", "kd") if f in vals}
        for f in ("flr1", "flr2"):
            keys = _flr_keys(f)
            present = [k in vals for k in keys]
            fou = _footprint_from_flat(f, vals)
            if all(present):
                kwargs[f] = FLRBounds(kp=_flr_pair(f, "kp", (vals[keys[0]], vals[keys[1]])),
                                      kd=_flr_pair(f, "kd", (vals[keys[2]], vals[keys[3]])), fou=fou)
            elif any(present) or fou is not None:
                raise ConfigError(f"{f} needs all of {', '.join(keys)}")
        return cls(name=name, **kwargs)

    def to_mapping(self) -> dict[str, Any]:
        """The gains-file layout of docs/method.md §8 (``kp1 … kd2``, ``[flr1]``, ``[flr2]``, ``kp``, ``kd``).

        An interval type-2 regulator adds its ``[flrN.fou]`` table (per-input ``blur`` and
        ``height`` pairs, ``type_reduction``; docs/type2.md).
        """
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
        """Build from the TOML layout; unknown keys are an error.

        A top-level ``[fou]`` table (``blur``, ``height``, ``type_reduction``) makes every
        regulator interval type-2; a regulator's ``[flrN.fou]`` table overrides its keys for
        that regulator (docs/type2.md).
        """
        check_keys(where, data, ("kp1", "kd1", "kp2", "kd2", "kp", "kd", "flr1", "flr2", "fou"))
        kwargs = {k: v for k, v in data.items() if k != "fou"}
        top = data.get("fou")
        if top is not None:
            if not isinstance(top, Mapping):
                raise ConfigError(f"[fou] in {where} must be a table with keys {', '.join(FOU_KEYS)}")
            check_keys(f"[fou] in {where}", top, FOU_KEYS)
        for f in ("flr1", "flr2"):
            table = kwargs.get(f)
            if not isinstance(table, Mapping):
                continue
            own = table.get("fou")
            if own is not None and not isinstance(own, Mapping):
                raise ConfigError(f"[{f}.fou] in {where} must be a table with keys {', '.join(FOU_KEYS)}")
            if top is None and own is None:
                continue
            label = f"[{f}.fou]" if own is not None else "[fou]"
            fou = footprint_from_mapping(f"{label} in {where}", {**(top or {}), **(own or {})})
            kwargs[f] = {**table, "fou": fou}
        return cls(name=name, **kwargs)


def _footprint_from_flat(flr: str, vals: Mapping[str, float]) -> Footprint | None:
    """The footprint of regulator ``flr`` in a flat dict (``None``: type-1)."""
    code_key, *keys = _fou_keys(flr)
    given = [k for k in keys if k in vals]
    if code_key not in vals:
        if given:
            raise ConfigError(f"{', '.join(given)} need {code_key} (1: IT2 with km, 2: IT2 with nt)")
        return None
    code = as_real(code_key, vals[code_key])
    if code not in (0.0, 1.0, 2.0):
        raise ConfigError(f"{code_key} must be 0 (type-1), 1 (IT2, km) or 2 (IT2, nt), got {code!r}")
    if code == 0.0:
        off = [k for k in given if as_real(k, vals[k]) != FOU_TYPE1[k]]
        if off:
            raise ConfigError(f"{code_key} = 0 is a type-1 regulator; {', '.join(off)} need {code_key} 1 or 2")
        return None
    missing = [k for k in keys if k not in vals]
    if missing:
        raise ConfigError(f"an interval type-2 {flr} needs {', '.join(missing)}")
    return Footprint(vals[keys[0]], vals[keys[1]], vals[keys[2]], vals[keys[3]],
                     TYPE_REDUCTIONS[int(code) - 1])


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
    gains : ndarray, shape (14,) or (24,)
        Packed gains (:data:`GAIN_FIELDS`: type-1 regulators), or :data:`CASCADE_PARAMS`:
        a regulator whose ``flrN_it2`` code is 1 or 2 is then the interval type-2 regulator
        (:func:`flexjoint.fuzzy_it2.flr_it2_scalar`) with its footprint columns.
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
    it2 = gains.shape[0] > 14  # footprint columns present (CASCADE_PARAMS)
    if mode == 2 or mode == 3:
        if it2 and gains[14] != 0.0:
            dkp1, dkd1 = flr_it2_scalar(e1, e2, dom[0], dom[1], dom[2], dom[3],
                                        gains[4], gains[5], gains[6], gains[7],
                                        gains[15], gains[16], gains[17], gains[18], int(gains[14]) - 1)
        else:
            dkp1, dkd1 = flr_scalar(e1, e2, dom[0], dom[1], dom[2], dom[3],
                                    gains[4], gains[5], gains[6], gains[7])
    u1 = (gains[0] + dkp1) * e1 + (gains[1] + dkd1) * e2
    gravity = mgl * math.cos(x1)
    x3d = u1 * il / k + x1 + gravity / k
    e3 = x3d - x3
    e4 = -x4
    if mode == 2 or mode == 4:
        if it2 and gains[19] != 0.0:
            dkp2, dkd2 = flr_it2_scalar(e3, e4, dom[0], dom[1], dom[2], dom[3],
                                        gains[8], gains[9], gains[10], gains[11],
                                        gains[20], gains[21], gains[22], gains[23], int(gains[19]) - 1)
        else:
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
        spec.to_params(), p, fuzzy_domain_array(e_domain, de_domain),
    )
    return ControlOutput(*(float(v) for v in res))



#: Signals the cascade family records per control step (``x3d`` is NaN for ``single-pd``).
CASCADE_SIGNALS: tuple[str, ...] = ("x3d", "dkp1", "dkd1", "dkp2", "dkd2")


# The batch kernel inlines its whole control step (a call with array arguments, or an inlined
# function that itself calls one, costs the episode about 25 %): inline copies of the one
# source of the regulator and of the law.
_flr_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(
    rebind(flr_scalar.py_func, "_flr_inline"))
# The interval type-2 regulator is called, not inlined: it runs only for IT2 rows, and inlining
# its Karnik-Mendel search into every specialization of the loop multiplied the compile time.
_control_law_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(
    rebind(control_law.py_func, "_control_law_inline", flr_scalar=_flr_inline, flr_it2_scalar=flr_it2_scalar))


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
#: parameters in :data:`GAIN_FIELDS` order (then, optionally, the :data:`FOU_FIELDS` of
#: interval type-2 regulators), per-batch constants the FLR input domains.
CASCADE = register_controller_family(ControllerFamily(
    name="cascade", controllers=CONTROLLERS, param_names=GAIN_FIELDS, signal_names=CASCADE_SIGNALS,
    law=cascade_law, pack=lambda spec: spec.to_params(), optional_params=FOU_TYPE1,
))
