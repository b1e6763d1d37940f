"""Parameters of the n-link planar flexible-joint arm and their packed layout.

:class:`ArmParams` holds, per link ``i = 1 … n``, the mass ``m_i``, length ``l_i``,
distance from joint ``i`` to the link's centre of mass ``lc_i``, inertia about the
centre of mass ``I_i``, motor (rotor) inertia ``J_i``, joint stiffness ``K_i`` and motor
viscous friction ``B_i``, and the gravity acceleration ``g``. See ``docs/arm.md``.

Packed layout (the compiled code's view, :meth:`ArmParams.to_array`)::

    [n, g, m_1 … m_n, l_1 … l_n, lc_1 … lc_n, I_1 … I_n, J_1 … J_n, K_1 … K_n, B_1 … B_n]

that is :data:`ARM_HEADER` followed by the :data:`ARM_FIELDS` blocks of ``n`` values
each: field number ``f`` (its index in :data:`ARM_FIELDS`) of link ``i`` (0-based) sits at
``arm_offset(f, n) + i``. The field numbers are exported as :data:`M`, :data:`L`,
:data:`LC`, :data:`I`, :data:`J`, :data:`K`, :data:`B` for compiled code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from .._validate import as_real, check_keys, positive, read_toml_file
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams

__all__ = [
    "ARM_FIELDS",
    "ARM_HEADER",
    "ARM_PRESETS",
    "LC",
    "ArmParams",
    "B",
    "I",
    "J",
    "K",
    "L",
    "M",
    "arm_offset",
    "arm_param_size",
    "load_arm",
]

#: Per-link fields of :class:`ArmParams`, in packed order (each a block of ``n`` values).
ARM_FIELDS: tuple[str, ...] = ("m", "l", "lc", "I", "J", "K", "B")
#: Scalars at the head of the packed array: the number of links and gravity.
ARM_HEADER: tuple[str, ...] = ("n", "g")
#: Field numbers (indices into :data:`ARM_FIELDS`) for compiled code.
M, L, LC, I, J, K, B = (ARM_FIELDS.index(f) for f in ("m", "l", "lc", "I", "J", "K", "B"))
#: Fields that may be zero (motor friction); every other per-link field must be positive.
_ZERO_OK = ("B",)
#: Names accepted by :meth:`ArmParams.preset` and :func:`load_arm`.
ARM_PRESETS: tuple[str, ...] = ("two-link",)
_HEAD = len(ARM_HEADER)
_UNITS = {"m": "kg", "l": "m", "lc": "m", "I": "kg·m²", "J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad"}


def arm_param_size(n: int) -> int:
    """Length of the packed parameter array of an ``n``-link arm: ``2 + 7 n``."""
    return _HEAD + len(ARM_FIELDS) * n


@numba.njit(cache=True, nogil=True, inline="always")
def arm_offset(field: int, n: int) -> int:  # pragma: no cover - compiled
    """Index of link 1's value of field number ``field`` in the packed array (compiled)."""
    return 2 + field * n


def _per_link(name: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ParameterError(
            f"arm {name} must be a sequence of numbers (one per link), got {type(value).__name__} {value!r}"
        )
    arr = list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) else list(value)
    if not arr:
        raise ParameterError(f"arm {name} is empty; give one value per link")
    allow_zero = name in _ZERO_OK
    return tuple(
        positive(f"arm {name}[{i + 1}] ({_UNITS[name]})", v, allow_zero=allow_zero) for i, v in enumerate(arr)
    )


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of an n-link planar flexible-joint arm (Spong's reduced model).

    Link ``i`` turns about joint ``i``; ``q_1`` is measured from the horizontal, ``q_i``
    (``i ≥ 2``) relative to link ``i − 1``. Every per-link field is a tuple of ``n`` floats.

    Parameters
    ----------
    m : sequence of float
        Link masses, kg (> 0).
    l : sequence of float
        Link lengths (joint ``i`` to joint ``i + 1``), m (> 0, ``≥ lc_i``).
    lc : sequence of float
        Distance from joint ``i`` to link ``i``'s centre of mass, m (> 0).
    I : sequence of float
        Link inertias about their centres of mass, kg·m² (> 0).
    J : sequence of float
        Motor (rotor) inertias, kg·m² (> 0).
    K : sequence of float
        Joint stiffnesses, N·m/rad (> 0).
    B : sequence of float
        Motor viscous friction, N·m·s/rad (≥ 0).
    g : float
        Gravity acceleration, m/s² (≥ 0). Default 9.8 (the paper's).

    Raises
    ------
    ParameterError
        A value that is not a finite number, not positive (``B``, ``g``: negative), an
        ``lc_i > l_i``, an empty field, or fields of different lengths.

    Examples
    --------
    >>> arm = ArmParams.preset("two-link")
    >>> arm.n, arm.K
    (2, (100.0, 100.0))
    >>> ArmParams(m=(1.0,), l=(0.5,), lc=(0.6,), I=(0.1,), J=(0.1,), K=(10.0,), B=(0.0,))
    Traceback (most recent call last):
    ...
    flexjoint.errors.ParameterError: arm lc[1] = 0.6 m exceeds l[1] = 0.5 m; the centre of mass lies on the link
    """

    m: tuple[float, ...]
    l: tuple[float, ...]
    lc: tuple[float, ...]
    I: tuple[float, ...]
    J: tuple[float, ...]
    K: tuple[float, ...]
    B: tuple[float, ...]
    g: float = 9.8

    def __post_init__(self) -> None:
        values = {name: _per_link(name, getattr(self, name)) for name in ARM_FIELDS}
        lengths = {name: len(v) for name, v in values.items()}
        if len(set(lengths.values())) != 1:
            listing = ", ".join(f"{k}: {v}" for k, v in lengths.items())
            raise ParameterError(f"arm fields must all have one value per link; got lengths {listing}")
        for i, (lc, l) in enumerate(zip(values["lc"], values["l"], strict=True)):
            if lc > l:
                raise ParameterError(
                    f"arm lc[{i + 1}] = {lc!r} m exceeds l[{i + 1}] = {l!r} m; the centre of mass lies on the link"
                )
        for name, v in values.items():
            object.__setattr__(self, name, v)
        object.__setattr__(self, "g", positive("arm g (m/s²)", self.g, allow_zero=True))

    @property
    def n(self) -> int:
        """Number of links."""
        return len(self.m)

    def to_array(self) -> NDArray[np.float64]:
        """Pack as ``[n, g, m_1..m_n, l_1..l_n, lc.., I.., J.., K.., B..]`` (the compiled layout)."""
        out = np.empty(arm_param_size(self.n), dtype=np.float64)
        out[0] = self.n
        out[1] = self.g
        for f, name in enumerate(ARM_FIELDS):
            start = _HEAD + f * self.n
            out[start:start + self.n] = getattr(self, name)
        return out

    @classmethod
    def from_array(cls, packed: Any) -> ArmParams:
        """Inverse of :meth:`to_array` (validated)."""
        a = np.asarray(packed, dtype=np.float64).ravel()
        if a.size < _HEAD + len(ARM_FIELDS):
            raise ParameterError(f"packed arm parameters too short ({a.size} values)")
        n = round(float(a[0]))
        if n < 1 or a[0] != n or a.size != arm_param_size(n):
            raise ParameterError(f"packed arm parameters: n = {a[0]!r} does not match {a.size} values (2 + 7 n)")
        kw = {name: tuple(float(v) for v in a[_HEAD + f * n:_HEAD + (f + 1) * n]) for f, name in enumerate(ARM_FIELDS)}
        return cls(g=float(a[1]), **kw)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a plain dictionary (lists per link, ``g`` a float): an ``[arm]`` table."""
        out: dict[str, Any] = {name: list(getattr(self, name)) for name in ARM_FIELDS}
        out["g"] = self.g
        return out

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "arm parameters") -> ArmParams:
        """Build from a mapping with keys ``m, l, lc, I, J, K, B`` (arrays) and ``g`` (optional).

        Raises
        ------
        ConfigError
            Unknown or missing keys.
        ParameterError
            Bad values (the message names ``where``).
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where} must be a table, got {type(data).__name__}")
        check_keys(where, data, (*ARM_FIELDS, "g"))
        missing = [k for k in ARM_FIELDS if k not in data]
        if missing:
            raise ConfigError(f"{where} is missing {', '.join(missing)}; give one value per link for each")
        try:
            return cls(**dict(data))
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None

    def replace(self, **changes: Any) -> ArmParams:
        """Return a copy with some fields changed (validated)."""
        check_keys("ArmParams.replace", changes, (*ARM_FIELDS, "g"))
        return ArmParams(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})

    def link(self, i: int) -> dict[str, float]:
        """Parameters of link ``i`` (1-based) as ``{"m": …, …, "B": …}``."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= i <= self.n:
            raise ParameterError(f"link index must be an integer in 1..{self.n}, got {i!r}")
        return {name: getattr(self, name)[i - 1] for name in ARM_FIELDS}

    @classmethod
    def stack(cls, *arms: ArmParams) -> ArmParams:
        """The links of several arms in series (link order kept); all must share ``g``."""
        if not arms:
            raise ParameterError("stack needs at least one arm")
        if len({a.g for a in arms}) != 1:
            raise ParameterError(f"stacked arms must share g, got {sorted({a.g for a in arms})}")
        kw = {name: tuple(v for a in arms for v in getattr(a, name)) for name in ARM_FIELDS}
        return cls(g=arms[0].g, **kw)

    @classmethod
    def from_single_link(cls, plant: PlantParams | None = None, l: float | None = None) -> ArmParams:
        """The one-link arm equal to the paper's single-link plant ``plant``.

        ``lc_1 = plant.l`` (the paper's ``l`` is the distance to the centre of mass),
        ``J = I_m``, ``K = k``, ``B = mu``, ``g = g``, and ``I_1`` such that
        ``I_1 + m_1 lc_1² = I_l``. Of the doubles next to ``I_l − m lc²`` the one for which
        the compiled sum ``I_1 + m_1 lc_1 lc_1`` rounds to ``I_l`` exactly is chosen, so the
        arm reproduces the plant bit for bit. When no double does (every candidate sum is
        a rounding tie that lands on the neighbours of ``I_l``: rare, never for the
        paper's plant) the sum is one unit in the last place off and the arm agrees with
        the plant to about 1e-16 relative (``docs/arm.md``, "The single link as n = 1").

        Parameters
        ----------
        plant : PlantParams, optional
            The single-link plant (the paper's by default).
        l : float, optional
            Link length ``l_1 ≥ lc_1``, m; it does not enter the dynamics of one link.
            Default ``2 lc_1`` (centre of mass at mid-length).

        Raises
        ------
        ParameterError
            If ``I_l ≤ m lc²`` (no positive inertia about the centre of mass) or ``l < lc``.
        """
        p = plant if plant is not None else PlantParams()
        if not isinstance(p, PlantParams):
            raise ConfigError(f"plant must be PlantParams, got {type(p).__name__}")
        lc = p.l
        a = p.m * lc * lc  # the compiled code's order: (m * lc) * lc
        if not p.I_l > a:
            raise ParameterError(
                f"plant I_l = {p.I_l!r} kg·m² is not larger than m l² = {a!r} kg·m²: "
                "no positive inertia about the centre of mass"
            )
        i1 = _inertia_about_centre(p.I_l, a)
        length = 2.0 * lc if l is None else as_real("link length l", l)
        return cls(m=(p.m,), l=(length,), lc=(lc,), I=(i1,), J=(p.I_m,), K=(p.k,), B=(p.mu,), g=p.g)

    @classmethod
    def preset(cls, name: str) -> ArmParams:
        """A named arm (:data:`ARM_PRESETS`).

        ``"two-link"``: two of the paper's joints in series. Each link is the paper's
        link (``m = 1.2756 kg``, centre of mass ``lc = 0.4 m`` from its joint, inertia
        ``I_l = 1 kg·m²`` about the joint, so ``I = I_l − m lc²`` about the centre of mass)
        with length ``l = 2 lc = 0.8 m`` (centre of mass at mid-length; the paper gives no
        length), each joint the paper's drive (``J = I_m = 0.3 kg·m²``, ``K = k = 100
        N·m/rad``, ``B = mu = 0.1 N·m·s/rad``), ``g = 9.8 m/s²``. Built from
        :class:`flexjoint.plant.PlantParams`'s defaults by :meth:`from_single_link`.

        Raises
        ------
        ConfigError
            Unknown name.
        """
        if name == "two-link":
            link = cls.from_single_link(PlantParams())
            return cls.stack(link, link)
        raise ConfigError(f"unknown arm preset {name!r}; choose one of {', '.join(ARM_PRESETS)} or give a .toml file")


def _inertia_about_centre(i_joint: float, a: float) -> float:
    """The double ``I`` nearest ``i_joint − a`` with ``I + a == i_joint`` if one exists, else nearest ``i_joint − a``.

    Scans 16 units in the last place either way: a step of ``I`` moves the rounded sum by
    at most one unit, so an ``I`` reproducing ``i_joint`` lies within a few steps if any does.
    """
    start = i_joint - a
    candidates = [start]
    for toward in (math.inf, 0.0):
        v = start
        for _ in range(16):
            v = math.nextafter(v, toward)
            candidates.append(v)
    exact = [c for c in candidates if c > 0.0 and c + a == i_joint]
    return min(exact, key=lambda c: abs(c - start)) if exact else start


def load_arm(source: str | Path) -> ArmParams:
    """Read an arm from a preset name (:data:`ARM_PRESETS`) or a TOML file.

    The file holds one ``[arm]`` table with arrays ``m, l, lc, I, J, K, B`` (one value
    per link) and optionally ``g`` (default 9.8)::

        [arm]
        g = 9.8
        m = [1.2756, 1.2756]
        l = [0.8, 0.8]
        lc = [0.4, 0.4]
        I = [0.795904, 0.795904]
        J = [0.3, 0.3]
        K = [100.0, 100.0]
        B = [0.1, 0.1]

    Raises
    ------
    ConfigError
        Missing or unreadable file, invalid TOML, no ``[arm]`` table, unknown keys (at
        the top level or in ``[arm]``), missing fields.
    ParameterError
        Values that are not finite numbers or not physical (see :class:`ArmParams`).
    """
    if str(source) in ARM_PRESETS:
        return ArmParams.preset(str(source))
    path = Path(source)
    data = read_toml_file(path, "arm file", f"give one of {', '.join(ARM_PRESETS)} or a .toml path")
    where = f"arm file {str(path)!r}"
    check_keys(where, data, ("arm",))
    if "arm" not in data:
        raise ConfigError(f"{where} has no [arm] table; put m, l, lc, I, J, K, B (arrays) and g under [arm]")
    return ArmParams.from_mapping(data["arm"], where=f"[arm] of {where}")
