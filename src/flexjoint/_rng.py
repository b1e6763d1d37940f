"""Compiled reproduction of NumPy's Philox4x64-10 bit generator (internal).

``numpy.random.Generator(numpy.random.Philox(key=seed))`` is the disturbance stream
of an episode. Building a NumPy generator costs tens of microseconds, more than a
whole compiled episode, so the kernel draws from this bit-exact copy instead; the
tests compare the two streams value for value.

State layout (``uint64[11]``): counter ``[0:4]``, key ``[4:6]``, buffer ``[6:10]``,
buffer position ``[10]`` — as NumPy's ``philox_state``.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_MUL0 = np.uint64(0xD2E7470EE14C6C93)
_MUL1 = np.uint64(0xCA5A826395121157)
_W0 = np.uint64(0x9E3779B97F4A7C15)
_W1 = np.uint64(0xBB67AE8584CAA73B)
_INV53 = 1.0 / 9007199254740992.0
_ROUNDS = 10
STATE_SIZE = 11


@numba.njit(cache=True, nogil=True, inline="always")
def _mulhilo(a: np.uint64, b: np.uint64) -> tuple[np.uint64, np.uint64]:  # pragma: no cover
    a_lo = a & _M32
    a_hi = a >> _S32
    b_lo = b & _M32
    b_hi = b >> _S32
    p_ll = a_lo * b_lo
    p_lh = a_lo * b_hi
    p_hl = a_hi * b_lo
    p_hh = a_hi * b_hi
    mid = (p_ll >> _S32) + (p_lh & _M32) + (p_hl & _M32)
    hi = p_hh + (p_lh >> _S32) + (p_hl >> _S32) + (mid >> _S32)
    return hi, a * b


@numba.njit(cache=True, nogil=True)
def philox_init(state: NDArray[np.uint64], seed: np.uint64) -> None:  # pragma: no cover
    """Set ``state`` to ``Philox(key=seed)`` with a zero counter (NumPy's initial state)."""
    for i in range(4):
        state[i] = _ZERO
    state[4] = seed
    state[5] = _ZERO
    state[10] = np.uint64(4)


@numba.njit(cache=True, nogil=True)
def philox_next64(state: NDArray[np.uint64]) -> np.uint64:  # pragma: no cover
    """Next 64-bit output of the stream."""
    pos = state[10]
    if pos < np.uint64(4):
        state[10] = pos + _ONE
        return state[6 + int(pos)]
    state[0] += _ONE
    if state[0] == _ZERO:
        state[1] += _ONE
        if state[1] == _ZERO:
            state[2] += _ONE
            if state[2] == _ZERO:
                state[3] += _ONE
    c0, c1, c2, c3 = state[0], state[1], state[2], state[3]
    k0, k1 = state[4], state[5]
    for r in range(_ROUNDS):
        if r > 0:
            k0 = k0 + _W0
            k1 = k1 + _W1
        hi0, lo0 = _mulhilo(_MUL0, c0)
        hi1, lo1 = _mulhilo(_MUL1, c2)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    state[6] = c0
    state[7] = c1
    state[8] = c2
    state[9] = c3
    state[10] = _ONE
    return c0


@numba.njit(cache=True, nogil=True)
def philox_double(state: NDArray[np.uint64]) -> float:  # pragma: no cover
    """Next double in [0, 1), as ``Generator.random()``."""
    return float(philox_next64(state) >> _S11) * _INV53


@numba.njit(cache=True)
def philox_doubles(seed: np.uint64, n: int) -> NDArray[np.float64]:  # pragma: no cover
    """The first ``n`` doubles of stream ``seed`` (used by the tests)."""
    state = np.empty(STATE_SIZE, dtype=np.uint64)
    philox_init(state, seed)
    out = np.empty(n)
    for i in range(n):
        out[i] = philox_double(state)
    return out
