"""Interval type-2 Sugeno fuzzy logic regulators (see ``docs/type2.md``).

Each regulator reads an error ``e`` (angle, rad) and its rate ``de`` (rad/s) and
returns the gain adjustments ``(Δkp, Δkd)``, like the type-1 regulators of
:mod:`flexjoint.fuzzy`, whose input domains, clipping, term peaks, rule tables and
consequent singletons it shares.

* Terms. For the five type-1 triangles of an input (peak ``p_j``, spacing ``s``
  between peaks), the interval type-2 term ``j`` has the upper and lower memberships

  ``μ̄_j(x) = max(0, 1 − |x − p_j| / (s (1 + β)))``,
  ``μ̲_j(x) = h · max(0, 1 − |x − p_j| / (s (1 − β)))``,

  with blur ``β ∈ [0, 1)`` and lower height ``h ∈ (0, 1]`` (per input); ``x`` is
  clipped to the input's domain first.
* Rule ``i`` fires over ``[f̲_i, f̄_i]``: the products of the lower, and of the upper,
  grades of its two terms.
* Consequents: the type-1 singletons ``c_j = Δk^l + j (Δk^u − Δk^l) / 4``.
* Type reduction ``km`` (Karnik–Mendel): the end points ``y_l``, ``y_r`` of the
  centroid interval, computed exactly; output ``(y_l + y_r) / 2``.
  ``nt`` (Nie–Tan): ``Σ (f̲_i + f̄_i) c_i / Σ (f̲_i + f̄_i)``.
* With ``β = 0`` and ``h = 1`` on both inputs every term is its type-1 triangle and
  the regulator *is* the type-1 regulator: :func:`flr_it2_scalar` then returns
  :func:`flexjoint.fuzzy.flr_scalar` itself (bit for bit).

The compiled scalars :func:`flr_it2_scalar` (the kernel's entry point) and
:func:`flr_it2_interval_scalar` are the one implementation; the NumPy-facing
functions below loop over them. :func:`km_centroid` and :func:`nt_centroid` expose
the two type reductions for arbitrary firing intervals and consequents; the regulator
calls the same compiled Karnik–Mendel routine on its five merged consequents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real
from .errors import ConfigError, ParameterError
from .fuzzy import _KD, _KP, DE_DOMAIN, E_DOMAIN, _domain, _fire, flr_scalar, membership

__all__ = [
    "DEFAULT_BLUR",
    "DEFAULT_HEIGHT",
    "DEFAULT_TYPE_REDUCTION",
    "TR_KM",
    "TR_NT",
    "TYPE_REDUCTIONS",
    "Footprint",
    "check_blur",
    "check_height",
    "check_type_reduction",
    "flr_it2",
    "flr_it2_interval",
    "flr_it2_interval_scalar",
    "flr_it2_scalar",
    "km_centroid",
    "membership_it2",
    "nt_centroid",
    "rule_firing_it2",
    "type_reduction_code",
]

#: Type-reduction names; the compiled functions take the index (``method`` code).
TYPE_REDUCTIONS: tuple[str, ...] = ("km", "nt")
#: ``method`` code of Karnik–Mendel type reduction.
TR_KM: int = TYPE_REDUCTIONS.index("km")
#: ``method`` code of Nie–Tan type reduction.
TR_NT: int = TYPE_REDUCTIONS.index("nt")
#: Default blur ``β`` of every input (see ``docs/type2.md`` for the reasons).
DEFAULT_BLUR: float = 0.25
#: Default lower-membership height ``h`` of every input.
DEFAULT_HEIGHT: float = 0.75
#: Default type reduction.
DEFAULT_TYPE_REDUCTION: str = "km"

# Consequent positions in index space: the singleton of term j is Δk^l + j (Δk^u − Δk^l) / 4.
_INDEX = (0.0, 1.0, 2.0, 3.0, 4.0)
#: The Δkd rule table is the mirror image of the Δkp table (``KD_RULES == 4 − KP_RULES``):
#: every rule's Δkd term is NB ↔ PB, NS ↔ PS of its Δkp term. The engine merges the rules
#: once for both outputs and relies on this; the check below makes a change of the tables
#: that breaks it fail at import instead of silently.
_KD_MIRRORS_KP = bool(np.array_equal(_KD, 4 - _KP))
# Δkp term indices with a border of zeros: entry [a + 1, b + 1] is KP_RULES[a, b], so the
# terms i - 1 … i + 2 of both inputs index it without bounds checks.
_KP_PADDED = np.zeros((7, 7))
_KP_PADDED[1:6, 1:6] = _KP
if not _KD_MIRRORS_KP:  # pragma: no cover - the tables are fixed
    raise ImportError("flexjoint.fuzzy_it2 needs KD_RULES == 4 - KP_RULES; the rule tables changed")


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def check_blur(name: str, value: Any) -> float:
    """Return ``value`` as a blur ``β`` in ``[0, 1)`` or raise :class:`ParameterError` naming ``name``."""
    out = as_real(name, value)
    if not 0.0 <= out < 1.0:
        raise ParameterError(f"{name} (footprint blur β) must be in [0, 1), got {out!r}")
    return out


def check_height(name: str, value: Any) -> float:
    """Return ``value`` as a lower height ``h`` in ``(0, 1]`` or raise :class:`ParameterError` naming ``name``."""
    out = as_real(name, value)
    if not 0.0 < out <= 1.0:
        raise ParameterError(f"{name} (lower-membership height h) must be in (0, 1], got {out!r}")
    return out


def check_type_reduction(name: str, value: Any) -> str:
    """Return ``value`` if it names a type reduction, else raise :class:`ConfigError` naming ``name``."""
    if not isinstance(value, str) or value not in TYPE_REDUCTIONS:
        raise ConfigError(
            f"{name} must be one of {', '.join(map(repr, TYPE_REDUCTIONS))}, got {value!r}"
        )
    return value


def type_reduction_code(name: str) -> int:
    """The compiled ``method`` code (:data:`TR_KM` or :data:`TR_NT`) of a type-reduction name."""
    return TYPE_REDUCTIONS.index(check_type_reduction("type_reduction", name))


def _is_pair(value: Any) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def _per_input(name: str, value: Any) -> tuple[Any, Any]:
    """Split a number or an ``(e, de)`` pair into the values of the two inputs."""
    if not _is_pair(value):
        return value, value
    items = list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) else list(value)
    if len(items) != 2:
        raise ParameterError(f"{name} must be one number or a pair (e input, de input), got {len(items)} values")
    return items[0], items[1]


@dataclass(frozen=True)
class Footprint:
    """Footprint of uncertainty and type reduction of one interval type-2 regulator.

    Parameters
    ----------
    blur_e, blur_de : float
        Blur ``β ∈ [0, 1)`` of the error and error-rate terms: the upper triangles reach
        ``s (1 + β)`` from their peaks, the lower ones ``s (1 − β)`` (``s``: peak spacing).
    height_e, height_de : float
        Height ``h ∈ (0, 1]`` of the lower triangles of the two inputs.
    type_reduction : {"km", "nt"}
        Karnik–Mendel or Nie–Tan.

    Raises
    ------
    ParameterError
        A blur or height outside its range, or not a finite number (the message names it).
    ConfigError
        An unknown type reduction.

    Examples
    --------
    >>> Footprint.of(0.2, (0.9, 0.7), "nt")
    Footprint(blur_e=0.2, blur_de=0.2, height_e=0.9, height_de=0.7, type_reduction='nt')
    >>> Footprint(0.0, 0.0, 1.0, 1.0).is_type1
    True
    """

    blur_e: float = DEFAULT_BLUR
    blur_de: float = DEFAULT_BLUR
    height_e: float = DEFAULT_HEIGHT
    height_de: float = DEFAULT_HEIGHT
    type_reduction: str = DEFAULT_TYPE_REDUCTION

    def __post_init__(self) -> None:
        for name in ("blur_e", "blur_de"):
            object.__setattr__(self, name, check_blur(name, getattr(self, name)))
        for name in ("height_e", "height_de"):
            object.__setattr__(self, name, check_height(name, getattr(self, name)))
        check_type_reduction("type_reduction", self.type_reduction)

    @classmethod
    def of(
        cls, blur: Any = DEFAULT_BLUR, height: Any = DEFAULT_HEIGHT,
        type_reduction: str = DEFAULT_TYPE_REDUCTION,
    ) -> Footprint:
        """Build a footprint from one blur and one height (each a number or an ``(e, de)`` pair)."""
        be, bd = _per_input("blur", blur)
        he, hd = _per_input("height", height)
        bn = ("blur (e input)", "blur (de input)") if _is_pair(blur) else ("blur", "blur")
        hn = ("height (e input)", "height (de input)") if _is_pair(height) else ("height", "height")
        return cls(check_blur(bn[0], be), check_blur(bn[1], bd), check_height(hn[0], he),
                   check_height(hn[1], hd), check_type_reduction("type_reduction", type_reduction))

    @property
    def method(self) -> int:
        """The compiled ``method`` code of :attr:`type_reduction`."""
        return TYPE_REDUCTIONS.index(self.type_reduction)

    @property
    def is_type1(self) -> bool:
        """True when every term is its type-1 triangle (``β = 0`` and ``h = 1`` on both inputs)."""
        return self.blur_e == 0.0 and self.blur_de == 0.0 and self.height_e == 1.0 and self.height_de == 1.0

    def to_dict(self) -> dict[str, Any]:
        """``{"blur": [β_e, β_de], "height": [h_e, h_de], "type_reduction": name}``."""
        return {"blur": [self.blur_e, self.blur_de], "height": [self.height_e, self.height_de],
                "type_reduction": self.type_reduction}


# ---------------------------------------------------------------------------------------------
# Compiled core
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pos(v: float) -> float:  # pragma: no cover - compiled
    return v if v > 0.0 else 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _grades_it2(
    x: float, lo: float, hi: float, ru: float, rl: float, height: float,
) -> tuple[int, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """Upper and lower grades of the terms that can fire.

    ``ru = 1 / (1 + β)``, ``rl = 1 / (1 − β)`` (:func:`_scales`). Returns
    ``(i, u0, u1, u2, u3, l1, l2)``: ``u0 … u3`` are the upper grades of terms
    ``i − 1 … i + 2`` (0 for a term outside NB … PB), ``l1``, ``l2`` the lower grades of
    terms ``i`` and ``i + 1``; every other grade is 0 (a lower triangle reaches less than
    one spacing from its peak).

    The clipped input sits ``t ∈ [0, 1]`` spacings above peak ``i`` (type-1's
    :func:`flexjoint.fuzzy._fire`), so its distances to peaks ``i − 1 … i + 2`` are
    ``d = 1 + t, t, 1 − t, 2 − t`` spacings, and the grades are the definition's
    ``max(0, 1 − d / (1 + β))`` and ``h · max(0, 1 − d / (1 − β))``. Each term's two
    grades use the same ``d``, so ``0 ≤ lower ≤ h``, ``lower ≤ upper ≤ 1`` hold exactly in
    floating point (rounding is monotone), and a grade is exactly 1 (``h``) at its peak.
    """
    i, t = _fire(x, lo, hi)
    d2 = 1.0 - t
    u0 = _pos(1.0 - (1.0 + t) * ru) if i > 0 else 0.0
    u1 = 1.0 - t * ru
    u2 = 1.0 - d2 * ru
    u3 = _pos(1.0 - (2.0 - t) * ru) if i < 3 else 0.0
    l1 = height * _pos(1.0 - t * rl)
    l2 = height * _pos(1.0 - d2 * rl)
    return i, u0, u1, u2, u3, l1, l2


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _scales(blur: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """``(1 / (1 + β), 1 / (1 − β))`` from one division, ``r = 1 / ((1 − β)(1 + β))``.

    ``1 / (1 + β) = (1 − β) r`` and ``1 / (1 − β) = (1 + β) r``: both exactly 1 when
    ``β = 0``, and the second never below the first.
    """
    r = 1.0 / ((1.0 - blur) * (1.0 + blur))
    return (1.0 - blur) * r, (1.0 + blur) * r


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bump(b: tuple[float, float, float, float, float], k: int, v: float,
          ) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """``b`` with ``v`` added to element ``k`` (a 5-tuple kept in registers)."""
    return (b[0] + v if k == 0 else b[0], b[1] + v if k == 1 else b[1], b[2] + v if k == 2 else b[2],
            b[3] + v if k == 3 else b[3], b[4] + v if k == 4 else b[4])


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _km_sorted(lower: Any, upper: Any, c: Any) -> tuple[float, float]:  # pragma: no cover - compiled
    """Exact Karnik–Mendel end points for consequents ``c`` sorted ascending.

    ``lower``, ``upper`` and ``c`` are sequences (arrays or tuples) of one length
    ``n``, with ``0 ≤ lower ≤ upper`` and ``Σ upper > 0``. ``y_l`` is the least, ``y_r``
    the greatest, of the weighted means ``Σ w c / Σ w`` over ``w ∈ [lower, upper]``,
    ``Σ w > 0``; both are attained with the weights at switch form (``y_l``: ``upper`` on
    a prefix of the sorted points, ``lower`` on the rest; ``y_r``: the reverse), so the
    ``n + 1`` switch points of each are enumerated (no iteration, no tolerance). A switch
    point whose weights sum to 0 is no weighted mean and is skipped: with every lower
    grade 0, ``[y_l, y_r]`` is the span of the consequents with positive upper grade.
    """
    n = len(c)
    sl = 0.0
    slc = 0.0
    su = 0.0
    suc = 0.0
    for k in range(n):
        sl += lower[k]
        slc += lower[k] * c[k]
        su += upper[k]
        suc += upper[k] * c[k]
    # The all-upper and all-lower weights are switch points of both end points; they
    # enter both (computed once), so y_l <= y_r holds in floating point too.
    y_l = suc / su
    y_r = y_l
    if sl > 0.0:
        y = slc / sl
        y_l = min(y_l, y)
        y_r = max(y_r, y)
    num = slc
    den = sl
    for k in range(n - 1):  # upper on c[0 … k], lower on c[k+1 …]
        d = upper[k] - lower[k]
        num += d * c[k]
        den += d
        if den > 0.0:
            y_l = min(y_l, num / den)
    num = slc
    den = sl
    for k in range(n - 1, 0, -1):  # lower on c[… k-1], upper on c[k …]
        d = upper[k] - lower[k]
        num += d * c[k]
        den += d
        if den > 0.0:
            y_r = max(y_r, num / den)
    return y_l, y_r


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _it2_core(
    e: float, de: float, e_lo: float, e_hi: float, de_lo: float, de_hi: float,
    blur_e: float, blur_de: float, height_e: float, height_de: float, method: int,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Type-reduced output in consequent-index space (the general path, no type-1 shortcut).

    Returns ``(z_l, z_r)``: for ``method = TR_NT`` both are the Nie–Tan index
    ``Σ (f̲ + f̄) k / Σ (f̲ + f̄)``; otherwise the Karnik–Mendel end points of the centroid
    of the rules' Δkp term indices ``k ∈ {0 … 4}``. Δkp's consequent of index ``k`` is
    ``Δkp^l + k (Δkp^u − Δkp^l) / 4``; Δkd's is ``Δkd^u − k (Δkd^u − Δkd^l) / 4`` because
    the Δkd table mirrors the Δkp table (:data:`_KD_MIRRORS_KP`), so one type reduction
    serves both outputs (the centroid of an affine image of the consequents is the
    affine image of the centroid).
    """
    rue, rle = _scales(blur_e)
    rud, rld = _scales(blur_de)
    i, a0, a1, a2, a3, al1, al2 = _grades_it2(e, e_lo, e_hi, rue, rle, height_e)
    j, b0, b1, b2, b3, bl1, bl2 = _grades_it2(de, de_lo, de_hi, rud, rld, height_de)
    ua = (a0, a1, a2, a3)
    la = (0.0, al1, al2, 0.0)
    ub = (b0, b1, b2, b3)
    lb = (0.0, bl1, bl2, 0.0)
    # Slots 1, 2 (terms i, i + 1) fire; slots 0, 3 only where their upper grade is positive
    # (a zero upper grade implies a zero lower grade). The loops have constant trip counts so
    # that Numba unrolls them and the tuples stay in registers.
    if method == TR_NT:
        # Σ (f̲ + f̄) k = la·K·lb + ua·K·ub over the 4 × 4 block K of Δkp term indices around
        # (i, j) (the padded table needs no bounds checks; its border meets zero grades),
        # and Σ (f̲ + f̄) = Σla Σlb + Σua Σub.
        swk = 0.0
        for qa in range(1, 3):
            for qb in range(1, 3):
                swk += (la[qa] * lb[qb]) * _KP_PADDED[i + qa, j + qb]
        for qa in range(4):
            row = 0.0
            for qb in range(4):
                row += ub[qb] * _KP_PADDED[i + qa, j + qb]
            swk += ua[qa] * row
        z = swk / ((al1 + al2) * (bl1 + bl2) + ((a0 + a1) + (a2 + a3)) * ((b0 + b1) + (b2 + b3)))
        return z, z
    # Karnik–Mendel. Rules with the same consequent merge exactly (their firing
    # intervals add), so KM runs over the five consequent indices 0 … 4.
    lk = (0.0, 0.0, 0.0, 0.0, 0.0)
    uk = lk
    for qa in range(4):
        if ua[qa] == 0.0:
            continue
        for qb in range(4):
            if ub[qb] == 0.0:
                continue
            k = _KP[i - 1 + qa, j - 1 + qb]
            uk = _bump(uk, k, ua[qa] * ub[qb])
            if 0 < qa < 3 and 0 < qb < 3:  # only terms i, i + 1 have lower grades
                lk = _bump(lk, k, la[qa] * lb[qb])
    return _km_sorted(lk, uk, _INDEX)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _interval_ends(
    z_l: float, z_r: float, kp_l: float, kp_u: float, kd_l: float, kd_u: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Map index-space end points to ``(Δkp_l, Δkp_r, Δkd_l, Δkd_r)`` (a negative slope swaps ends)."""
    sp = (kp_u - kp_l) / 4.0
    sd = (kd_u - kd_l) / 4.0
    p1 = kp_l + z_l * sp
    p2 = kp_l + z_r * sp
    d1 = kd_u - z_l * sd
    d2 = kd_u - z_r * sd
    return min(p1, p2), max(p1, p2), min(d1, d2), max(d1, d2)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def flr_it2_scalar(
    e: float, de: float,
    e_lo: float, e_hi: float, de_lo: float, de_hi: float,
    kp_l: float, kp_u: float, kd_l: float, kd_u: float,
    blur_e: float, blur_de: float, height_e: float, height_de: float, method: int,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Evaluate one interval type-2 fuzzy regulator, compiled (no allocation).

    Parameters
    ----------
    e, de : float
        Error (rad) and error rate (rad/s).
    e_lo, e_hi, de_lo, de_hi : float
        Input domains (as :func:`flexjoint.fuzzy.flr_scalar`).
    kp_l, kp_u, kd_l, kd_u : float
        Output bounds ``Δk^l`` (NB singleton) and ``Δk^u`` (PB singleton) of Δkp and Δkd.
    blur_e, blur_de : float
        Blur ``β ∈ [0, 1)`` of each input (not checked here; see :class:`Footprint`).
    height_e, height_de : float
        Lower height ``h ∈ (0, 1]`` of each input (not checked here).
    method : int
        :data:`TR_KM` (output ``(y_l + y_r) / 2``) or :data:`TR_NT`. Any other code
        returns ``(nan, nan)``.

    Returns
    -------
    tuple of float
        ``(Δkp, Δkd)``. With ``β = 0`` and ``h = 1`` on both inputs this is
        :func:`flexjoint.fuzzy.flr_scalar`'s result, bit for bit.
    """
    if method != TR_KM and method != TR_NT:
        return math.nan, math.nan
    if blur_e == 0.0 and blur_de == 0.0 and height_e == 1.0 and height_de == 1.0:
        # Exact reduction: every IT2 term is its type-1 triangle, every firing interval a
        # point, and both type reductions are the type-1 weighted average.
        return flr_scalar(e, de, e_lo, e_hi, de_lo, de_hi, kp_l, kp_u, kd_l, kd_u)
    z_l, z_r = _it2_core(e, de, e_lo, e_hi, de_lo, de_hi, blur_e, blur_de, height_e, height_de, method)
    z = 0.5 * (z_l + z_r)  # Nie–Tan: z_l == z_r, so z is exact
    return kp_l + z * ((kp_u - kp_l) / 4.0), kd_u - z * ((kd_u - kd_l) / 4.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def flr_it2_interval_scalar(
    e: float, de: float,
    e_lo: float, e_hi: float, de_lo: float, de_hi: float,
    kp_l: float, kp_u: float, kd_l: float, kd_u: float,
    blur_e: float, blur_de: float, height_e: float, height_de: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Karnik–Mendel centroid intervals of one IT2 regulator, compiled.

    Same parameters as :func:`flr_it2_scalar` without ``method``. Returns
    ``(Δkp_l, Δkp_r, Δkd_l, Δkd_r)``: the left and right end points (left ≤ right) of
    the centroid intervals; the ``km`` output is their midpoint.
    """
    if blur_e == 0.0 and blur_de == 0.0 and height_e == 1.0 and height_de == 1.0:
        dkp, dkd = flr_scalar(e, de, e_lo, e_hi, de_lo, de_hi, kp_l, kp_u, kd_l, kd_u)
        return dkp, dkp, dkd, dkd
    z_l, z_r = _it2_core(e, de, e_lo, e_hi, de_lo, de_hi, blur_e, blur_de, height_e, height_de, TR_KM)
    return _interval_ends(z_l, z_r, kp_l, kp_u, kd_l, kd_u)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _flr_it2_general(
    e: float, de: float,
    e_lo: float, e_hi: float, de_lo: float, de_hi: float,
    kp_l: float, kp_u: float, kd_l: float, kd_u: float,
    blur_e: float, blur_de: float, height_e: float, height_de: float, method: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """The general path even at ``β = 0, h = 1`` (for tests): ``(Δkp_l, Δkp_r, Δkd_l, Δkd_r)``.

    For ``method = TR_NT`` both ends of each pair are the Nie–Tan output.
    """
    z_l, z_r = _it2_core(e, de, e_lo, e_hi, de_lo, de_hi, blur_e, blur_de, height_e, height_de, method)
    return _interval_ends(z_l, z_r, kp_l, kp_u, kd_l, kd_u)


@numba.njit(cache=True)
def _membership_it2_many(
    x: NDArray[np.float64], lo: float, hi: float, blur: float, height: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    lower = np.zeros((x.size, 5))
    upper = np.zeros((x.size, 5))
    ru, rl = _scales(blur)
    for n in range(x.size):
        i, u0, u1, u2, u3, l1, l2 = _grades_it2(x[n], lo, hi, ru, rl, height)
        if i > 0:
            upper[n, i - 1] = u0
        upper[n, i] = u1
        upper[n, i + 1] = u2
        if i < 3:
            upper[n, i + 2] = u3
        lower[n, i] = l1
        lower[n, i + 1] = l2
    return lower, upper


@numba.njit(cache=True)
def _flr_it2_many(
    e: NDArray[np.float64], de: NDArray[np.float64], dom: NDArray[np.float64],
    bounds: NDArray[np.float64], fou: NDArray[np.float64], method: int, interval: bool,
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    out = np.empty((e.size, 4))
    for n in range(e.size):
        if interval:
            out[n, 0], out[n, 1], out[n, 2], out[n, 3] = flr_it2_interval_scalar(
                e[n], de[n], dom[0], dom[1], dom[2], dom[3],
                bounds[0], bounds[1], bounds[2], bounds[3], fou[0], fou[1], fou[2], fou[3])
        else:
            out[n, 0], out[n, 1] = flr_it2_scalar(
                e[n], de[n], dom[0], dom[1], dom[2], dom[3],
                bounds[0], bounds[1], bounds[2], bounds[3], fou[0], fou[1], fou[2], fou[3], method)
    return out


@numba.njit(cache=True)
def _flr_it2_rows(
    e: float, de: float, dom: NDArray[np.float64], bounds: NDArray[np.float64],
    fou: NDArray[np.float64], method: NDArray[np.int64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``(Δkp, Δkd)`` at one input for many regulators: rows of ``bounds`` (B, 4), ``fou`` (B, 4), ``method`` (B,)."""
    out = np.empty((bounds.shape[0], 2))
    for n in range(bounds.shape[0]):
        out[n, 0], out[n, 1] = flr_it2_scalar(
            e, de, dom[0], dom[1], dom[2], dom[3], bounds[n, 0], bounds[n, 1], bounds[n, 2], bounds[n, 3],
            fou[n, 0], fou[n, 1], fou[n, 2], fou[n, 3], method[n])
    return out


@numba.njit(cache=True)
def _km_many(
    lower: NDArray[np.float64], upper: NDArray[np.float64], c: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    out = np.empty((c.shape[0], 2))
    for m in range(c.shape[0]):
        order = np.argsort(c[m], kind="mergesort")
        out[m, 0], out[m, 1] = _km_sorted(lower[m][order], upper[m][order], c[m][order])
    return out


# ---------------------------------------------------------------------------------------------
# NumPy-facing functions
# ---------------------------------------------------------------------------------------------


def membership_it2(
    x: ArrayLike, domain: tuple[float, float] = E_DOMAIN,
    blur: float = DEFAULT_BLUR, height: float = DEFAULT_HEIGHT,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper membership grades of the five IT2 terms NB … PB.

    Parameters
    ----------
    x : array_like
        Input values (clipped to ``domain``), rad or rad/s.
    domain : (float, float)
        Input domain; :data:`flexjoint.fuzzy.E_DOMAIN` (rad) or
        :data:`flexjoint.fuzzy.DE_DOMAIN` (rad/s).
    blur : float
        Blur ``β ∈ [0, 1)``.
    height : float
        Lower height ``h ∈ (0, 1]``.

    Returns
    -------
    (ndarray, ndarray)
        ``lower`` and ``upper``, each of shape ``x.shape + (5,)``, with
        ``0 ≤ lower ≤ upper ≤ 1``. With ``β = 0, h = 1`` both equal
        :func:`flexjoint.fuzzy.membership`.

    Examples
    --------
    >>> lower, upper = membership_it2(0.0, blur=0.5, height=0.8)  # the ZE peak
    >>> lower.round(3).tolist(), upper.round(3).tolist()
    ([0.0, 0.0, 0.8, 0.0, 0.0], [0.0, 0.333, 1.0, 0.333, 0.0])
    """
    lo, hi = _domain(domain)
    b = check_blur("blur", blur)
    h = check_height("height", height)
    xa = np.asarray(x, dtype=np.float64)
    if b == 0.0 and h == 1.0:  # the type-1 triangles, exactly (as the regulator's reduction)
        t1 = membership(xa, (lo, hi))
        return t1, t1.copy()
    lower, upper = _membership_it2_many(np.ascontiguousarray(xa).ravel(), lo, hi, b, h)
    return lower.reshape(xa.shape + (5,)), upper.reshape(xa.shape + (5,))


def rule_firing_it2(
    e: ArrayLike, de: ArrayLike, blur: Any = DEFAULT_BLUR, height: Any = DEFAULT_HEIGHT,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rule firing intervals ``[f̲, f̄][..., term(e), term(de)]`` (product t-norm, not normalised).

    ``blur`` and ``height`` are numbers or ``(e input, de input)`` pairs.
    """
    fp = Footprint.of(blur, height)
    le, ue = membership_it2(e, e_domain, fp.blur_e, fp.height_e)
    ld, ud = membership_it2(de, de_domain, fp.blur_de, fp.height_de)
    return le[..., :, None] * ld[..., None, :], ue[..., :, None] * ud[..., None, :]


def _regulator_args(
    e: ArrayLike, de: ArrayLike, kp_bounds: tuple[float, float], kd_bounds: tuple[float, float],
    e_domain: tuple[float, float], de_domain: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    ea, da = np.broadcast_arrays(np.asarray(e, dtype=np.float64), np.asarray(de, dtype=np.float64))
    dom = np.array([*_domain(e_domain), *_domain(de_domain)])
    bounds = np.empty(4)
    for k, (name, pair) in enumerate((("kp_bounds", kp_bounds), ("kd_bounds", kd_bounds))):
        if len(pair) != 2:
            raise ParameterError(f"{name} must be a pair (Δk^l, Δk^u), got {len(pair)} values")
        bounds[2 * k] = as_real(f"{name}[0]", pair[0])
        bounds[2 * k + 1] = as_real(f"{name}[1]", pair[1])
    return ea, da, dom, bounds


def _fou_array(fp: Footprint) -> NDArray[np.float64]:
    return np.array([fp.blur_e, fp.blur_de, fp.height_e, fp.height_de])


def flr_it2(
    e: ArrayLike, de: ArrayLike,
    kp_bounds: tuple[float, float], kd_bounds: tuple[float, float],
    blur: Any = DEFAULT_BLUR, height: Any = DEFAULT_HEIGHT,
    type_reduction: str = DEFAULT_TYPE_REDUCTION,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Evaluate an interval type-2 fuzzy regulator over arrays of inputs.

    Parameters
    ----------
    e, de : array_like
        Error (rad) and error rate (rad/s); broadcast together.
    kp_bounds, kd_bounds : (float, float)
        ``(Δk^l, Δk^u)`` for Δkp and Δkd (no ordering assumed).
    blur : float or (float, float)
        Blur ``β ∈ [0, 1)``, for both inputs or as ``(e input, de input)``.
    height : float or (float, float)
        Lower height ``h ∈ (0, 1]``, likewise.
    type_reduction : {"km", "nt"}
        Karnik–Mendel (midpoint of the centroid interval) or Nie–Tan.
    e_domain, de_domain : (float, float)
        Input domains.

    Returns
    -------
    (ndarray, ndarray)
        ``Δkp`` and ``Δkd`` with the broadcast shape of the inputs.

    Raises
    ------
    ParameterError
        Blur, height, bounds or domains out of range or not finite.
    ConfigError
        Unknown ``type_reduction``.

    Examples
    --------
    >>> dkp, dkd = flr_it2(0.0, 0.0, (15.27, -11.61), (0.1, -3.228))
    >>> round(float(dkp), 12), round(float(dkd), 12)  # symmetric footprints: the ZE singletons
    (1.83, -1.564)
    """
    fp = Footprint.of(blur, height, type_reduction)
    ea, da, dom, bounds = _regulator_args(e, de, kp_bounds, kd_bounds, e_domain, de_domain)
    out = _flr_it2_many(np.ascontiguousarray(ea).ravel(), np.ascontiguousarray(da).ravel(), dom,
                        bounds, _fou_array(fp), fp.method, False)
    return out[:, 0].reshape(ea.shape), out[:, 1].reshape(ea.shape)


def flr_it2_interval(
    e: ArrayLike, de: ArrayLike,
    kp_bounds: tuple[float, float], kd_bounds: tuple[float, float],
    blur: Any = DEFAULT_BLUR, height: Any = DEFAULT_HEIGHT,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Karnik–Mendel centroid intervals of an IT2 regulator over arrays of inputs.

    Parameters are those of :func:`flr_it2` (without ``type_reduction``).

    Returns
    -------
    (ndarray, ndarray)
        ``Δkp`` and ``Δkd`` intervals, each of shape ``broadcast shape + (2,)`` holding
        ``[y_l, y_r]`` (``y_l ≤ y_r``); the ``km`` output is their midpoint.
    """
    fp = Footprint.of(blur, height)
    ea, da, dom, bounds = _regulator_args(e, de, kp_bounds, kd_bounds, e_domain, de_domain)
    out = _flr_it2_many(np.ascontiguousarray(ea).ravel(), np.ascontiguousarray(da).ravel(), dom,
                        bounds, _fou_array(fp), TR_KM, True)
    return out[:, 0:2].reshape(ea.shape + (2,)), out[:, 2:4].reshape(ea.shape + (2,))


def _centroid_args(
    lower: ArrayLike, upper: ArrayLike, c: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], tuple[int, ...]]:
    try:
        lo, up, cc = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (lower, upper, c)))
    except ValueError as exc:
        raise ParameterError(f"lower, upper and c must broadcast together: {exc}") from None
    if lo.ndim == 0 or lo.shape[-1] == 0:
        raise ParameterError("lower, upper and c need at least one rule along their last axis")
    for name, a in (("lower", lo), ("upper", up), ("c", cc)):
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"{name} must be finite")
    if np.any(lo < 0):
        raise ParameterError("lower firing grades must be non-negative")
    if np.any(lo > up):
        raise ParameterError("each lower firing grade must be at most its upper grade")
    if np.any(up.sum(axis=-1) <= 0):
        raise ParameterError("the upper firing grades of a case must not all be 0 (no rule fires)")
    shape = lo.shape[:-1]
    n = lo.shape[-1]
    return (np.ascontiguousarray(lo).reshape(-1, n), np.ascontiguousarray(up).reshape(-1, n),
            np.ascontiguousarray(cc).reshape(-1, n), shape)


def km_centroid(
    lower: ArrayLike, upper: ArrayLike, c: ArrayLike,
) -> tuple[Any, Any]:
    """Karnik–Mendel centroid interval ``[y_l, y_r]`` of firing intervals and singleton consequents.

    Parameters
    ----------
    lower, upper : array_like, shape (..., N)
        Lower and upper firing grades of ``N`` rules (``0 ≤ lower ≤ upper``, some
        ``upper > 0`` in each case); leading axes are independent cases.
    c : array_like, shape (..., N)
        The rules' consequents, in any order; broadcast against ``lower``.

    Returns
    -------
    (float, float) or (ndarray, ndarray)
        ``y_l = min Σ w c / Σ w`` and ``y_r = max Σ w c / Σ w`` over ``w ∈ [lower, upper]``
        (``Σ w > 0``), exact (switch points enumerated, no iteration tolerance). Floats for
        a single case, arrays of the leading shape otherwise. With every lower grade 0 the
        interval spans the consequents of the rules with positive upper grade.

    Raises
    ------
    ParameterError
        Non-finite values, ``lower < 0``, ``lower > upper``, or no positive upper grade.

    Examples
    --------
    >>> km_centroid([0.5, 0.5], [1.0, 1.0], [0.0, 3.0])
    (1.0, 2.0)
    """
    lo, up, cc, shape = _centroid_args(lower, upper, c)
    out = _km_many(lo, up, cc)
    if shape == ():
        return float(out[0, 0]), float(out[0, 1])
    return out[:, 0].reshape(shape), out[:, 1].reshape(shape)


def nt_centroid(lower: ArrayLike, upper: ArrayLike, c: ArrayLike) -> Any:
    """Nie–Tan output ``Σ (f̲ + f̄) c / Σ (f̲ + f̄)`` (same arguments as :func:`km_centroid`).

    Returns
    -------
    float or ndarray
        A float for a single case, an array of the leading shape otherwise.

    Examples
    --------
    >>> nt_centroid([0.5, 0.5], [1.0, 1.0], [0.0, 3.0])
    1.5
    """
    lo, up, cc, shape = _centroid_args(lower, upper, c)
    w = lo + up
    out = (w * cc).sum(axis=-1) / w.sum(axis=-1)
    if shape == ():
        return float(out[0])
    return out.reshape(shape)
