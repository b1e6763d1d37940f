"""Type-1 Sugeno fuzzy logic regulators (docs/method.md §4.3).

Each regulator reads an error ``e`` (angle, rad) and its rate ``de`` (rad/s) and
returns the gain adjustments ``(Δkp, Δkd)``.

* Inputs are clipped to their domains: ``e`` to ``[-π, π]`` rad, ``de`` to
  ``[-5, 5]`` rad/s (see :data:`E_DOMAIN`, :data:`DE_DOMAIN`).
* Five triangular terms NB, NS, ZE, PS, PB per input, peaks evenly spaced from the
  domain's lower end to its upper end, each falling to zero at its neighbours' peaks:
  every clipped input fires one or two adjacent terms with grades summing to 1.
* Rule strength: product of the two grades, normalised over the 25 rules.
* Consequents: singletons ``c_j = l + j (u - l) / 4`` for bounds ``(l, u)``, j = 0 (NB) … 4 (PB).
  No ordering of ``l`` and ``u`` is assumed.
* Output: ``Δk = Σ_i w_i c_rule(i)``.

The compiled scalar :func:`flr_scalar` is the one implementation; the NumPy-facing
functions below loop over it.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DE_DOMAIN",
    "E_DOMAIN",
    "KD_RULES",
    "KP_RULES",
    "TERMS",
    "consequents",
    "flr",
    "flr_scalar",
    "membership",
    "rule_weights",
]

#: Linguistic terms, index 0 … 4.
TERMS: tuple[str, ...] = ("NB", "NS", "ZE", "PS", "PB")
#: Domain of angle-error inputs (e1, e3), rad.
E_DOMAIN: tuple[float, float] = (-math.pi, math.pi)
#: Domain of velocity-error inputs (e2, e4), rad/s.
DE_DOMAIN: tuple[float, float] = (-5.0, 5.0)

NB, NS, ZE, PS, PB = 0, 1, 2, 3, 4
#: Rule table for Δkp: ``KP_RULES[term(e), term(de)]`` is the output term.
KP_RULES: NDArray[np.int64] = np.array(
    [
        [NB, NB, NS, NS, ZE],
        [NB, NS, NS, ZE, PS],
        [NS, NS, ZE, PS, PS],
        [NS, ZE, PS, PS, PB],
        [ZE, PS, PS, PB, PB],
    ],
    dtype=np.int64,
)
#: Rule table for Δkd: ``KD_RULES[term(e), term(de)]`` is the output term.
KD_RULES: NDArray[np.int64] = np.array(
    [
        [PB, PB, PS, PS, ZE],
        [PB, PS, PS, ZE, NS],
        [PS, PS, ZE, NS, NS],
        [PS, ZE, NS, NS, NB],
        [ZE, NS, NS, NB, NB],
    ],
    dtype=np.int64,
)
KP_RULES.setflags(write=False)
KD_RULES.setflags(write=False)
_KP = KP_RULES.copy()
_KD = KD_RULES.copy()


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fire(x: float, lo: float, hi: float) -> tuple[int, float]:  # pragma: no cover - compiled
    """Return ``(i, g)``: the input fires term ``i`` with grade ``1 - g`` and ``i + 1`` with ``g``."""
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    s = (x - lo) / (hi - lo) * 4.0
    i = int(math.floor(s))  # noqa: RUF046 - an explicit int for Numba typing
    if i > 3:
        i = 3
    elif i < 0:
        i = 0
    return i, s - i


@numba.njit(cache=True, nogil=True, error_model="numpy")
def flr_scalar(
    e: float, de: float,
    e_lo: float, e_hi: float, de_lo: float, de_hi: float,
    kp_l: float, kp_u: float, kd_l: float, kd_u: float,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Evaluate one fuzzy regulator, compiled.

    Parameters
    ----------
    e, de : float
        Error (rad) and error rate (rad/s).
    e_lo, e_hi, de_lo, de_hi : float
        Input domains.
    kp_l, kp_u, kd_l, kd_u : float
        Output bounds ``Δk^l`` (NB singleton) and ``Δk^u`` (PB singleton) of Δkp and Δkd.

    Returns
    -------
    tuple of float
        ``(Δkp, Δkd)``.
    """
    i, gi = _fire(e, e_lo, e_hi)
    j, gj = _fire(de, de_lo, de_hi)
    sp = (kp_u - kp_l) / 4.0
    sd = (kd_u - kd_l) / 4.0
    dkp = 0.0
    dkd = 0.0
    for a in range(2):
        wa = gi if a == 1 else 1.0 - gi
        if wa == 0.0:
            continue
        for b in range(2):
            wb = gj if b == 1 else 1.0 - gj
            if wb == 0.0:
                continue
            w = wa * wb
            dkp += w * (kp_l + _KP[i + a, j + b] * sp)
            dkd += w * (kd_l + _KD[i + a, j + b] * sd)
    return dkp, dkd


@numba.njit(cache=True)
def _membership_many(x: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64]:  # pragma: no cover
    out = np.zeros((x.size, 5))
    for n in range(x.size):
        i, g = _fire(x[n], lo, hi)
        out[n, i] += 1.0 - g
        out[n, i + 1] += g
    return out


@numba.njit(cache=True)
def _flr_many(
    e: NDArray[np.float64], de: NDArray[np.float64], dom: NDArray[np.float64],
    bounds: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    dkp = np.empty(e.size)
    dkd = np.empty(e.size)
    for n in range(e.size):
        dkp[n], dkd[n] = flr_scalar(
            e[n], de[n], dom[0], dom[1], dom[2], dom[3],
            bounds[0], bounds[1], bounds[2], bounds[3],
        )
    return dkp, dkd


def _domain(domain: tuple[float, float]) -> tuple[float, float]:
    lo, hi = float(domain[0]), float(domain[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        from .errors import ParameterError

        raise ParameterError(f"fuzzy input domain must be finite with lower < upper, got {domain}")
    return lo, hi


def membership(x: ArrayLike, domain: tuple[float, float] = E_DOMAIN) -> NDArray[np.float64]:
    """Membership grades of the five terms NB … PB.

    Parameters
    ----------
    x : array_like
        Input values (clipped to ``domain``).
    domain : (float, float)
        Input domain; :data:`E_DOMAIN` (rad) or :data:`DE_DOMAIN` (rad/s).

    Returns
    -------
    ndarray, shape ``x.shape + (5,)``
        Grades in [0, 1]; each row sums to 1.
    """
    lo, hi = _domain(domain)
    xa = np.asarray(x, dtype=np.float64)
    return _membership_many(xa.ravel(), lo, hi).reshape(xa.shape + (5,))


def rule_weights(
    e: ArrayLike, de: ArrayLike,
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> NDArray[np.float64]:
    """Normalised rule strengths ``w[..., term(e), term(de)]`` (product t-norm)."""
    me = membership(e, e_domain)
    md = membership(de, de_domain)
    w = me[..., :, None] * md[..., None, :]
    return w / w.sum(axis=(-2, -1), keepdims=True)


def consequents(lower: float, upper: float) -> NDArray[np.float64]:
    """The five singletons ``c_j = l + j (u - l) / 4`` from NB (``l``) to PB (``u``)."""
    out: NDArray[np.float64] = lower + np.arange(5, dtype=np.float64) * ((upper - lower) / 4.0)
    return out


def flr(
    e: ArrayLike, de: ArrayLike,
    kp_bounds: tuple[float, float], kd_bounds: tuple[float, float],
    e_domain: tuple[float, float] = E_DOMAIN, de_domain: tuple[float, float] = DE_DOMAIN,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Evaluate a fuzzy regulator over arrays of inputs.

    Parameters
    ----------
    e, de : array_like
        Error (rad) and error rate (rad/s); broadcast together.
    kp_bounds, kd_bounds : (float, float)
        ``(Δk^l, Δk^u)`` for Δkp and Δkd.
    e_domain, de_domain : (float, float)
        Input domains.

    Returns
    -------
    (ndarray, ndarray)
        ``Δkp`` and ``Δkd`` with the broadcast shape of the inputs.

    Examples
    --------
    >>> dkp, dkd = flr(0.0, 0.0, (15.27, -11.61), (0.1, -3.228))
    >>> float(dkp), float(dkd)  # the ZE singletons
    (1.83, -1.564)
    """
    ea, da = np.broadcast_arrays(np.asarray(e, dtype=np.float64), np.asarray(de, dtype=np.float64))
    dom = np.array([*_domain(e_domain), *_domain(de_domain)])
    bounds = np.array([kp_bounds[0], kp_bounds[1], kd_bounds[0], kd_bounds[1]], dtype=np.float64)
    dkp, dkd = _flr_many(np.ascontiguousarray(ea).ravel(), np.ascontiguousarray(da).ravel(), dom, bounds)
    return dkp.reshape(ea.shape), dkd.reshape(ea.shape)
