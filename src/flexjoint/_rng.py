"""Compiled reproduction of ``numpy.random.default_rng(seed)`` (internal).

The disturbance stream of an episode is ``numpy.random.default_rng(seed)``, that is
``Generator(PCG64(SeedSequence(seed)))``. Building a NumPy generator costs tens of
microseconds — more than a whole compiled episode — so the kernel draws from this
bit-exact copy: NumPy's ``SeedSequence`` entropy mixing for a non-negative integer
seed, PCG64 (128-bit LCG, XSL-RR output) and ``random()`` = ``(next64 >> 11) · 2⁻⁵³``.
The tests compare the two streams value for value.

The generator state is four ``uint64`` words (state high/low, increment high/low) held
in the caller's local variables, so the kernel keeps it in registers.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = [
    "NOISE_KEY", "RANDOMIZE_KEY", "normal_pair", "pcg64_doubles", "pcg64_doubles_key", "pcg64_draw",
    "pcg64_seed", "pcg64_seed_key",
]

#: Spawn key of an episode's sensor-noise stream: ``SeedSequence(seed, spawn_key=(1,))``.
NOISE_KEY = 1
#: Spawn key of an episode's plant-randomization stream: ``SeedSequence(seed, spawn_key=(2,))``.
RANDOMIZE_KEY = 2

_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S16 = np.uint64(16)
_S11 = np.uint64(11)
_S58 = np.uint64(58)
_C63 = np.uint64(63)
_C64 = np.uint64(64)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
# numpy/random/bit_generator.pyx (SeedSequence)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_MULT_L = np.uint64(0xCA01F9DD)
_MIX_MULT_R = np.uint64(0x4973F715)
# PCG_DEFAULT_MULTIPLIER_128
_MUL_HI = np.uint64(2549297995355413924)
_MUL_LO = np.uint64(4865540595714422341)
_INV53 = 1.0 / 9007199254740992.0


@intrinsic
def _mulhi_u128(typingctx: Any, a: Any, b: Any) -> Any:  # pragma: no cover - compiled
    """High 64 bits of the 128-bit product ``a * b``: one widening multiply in LLVM IR."""
    if a != types.uint64 or b != types.uint64:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        wide = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))

    return types.uint64(types.uint64, types.uint64), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def _mulhi(a: np.uint64, b: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    """High word of ``a * b`` (the compiled kernel uses :func:`_mulhi_u128`)."""
    return _mulhi_u128(a, b)  # type: ignore[call-arg]  # typingctx is Numba's


@numba.njit(cache=True, nogil=True, inline="always")
def _mulhi_32(a: np.uint64, b: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    """High word of ``a * b`` from four 32-bit products (portable check of :func:`_mulhi`)."""
    a_lo = a & _M32
    a_hi = a >> _S32
    b_lo = b & _M32
    b_hi = b >> _S32
    p_lh = a_lo * b_hi
    p_hl = a_hi * b_lo
    mid = ((a_lo * b_lo) >> _S32) + (p_lh & _M32) + (p_hl & _M32)
    return a_hi * b_hi + (p_lh >> _S32) + (p_hl >> _S32) + (mid >> _S32)


@numba.njit(cache=True, nogil=True, inline="always")
def _hashmix(value: np.uint64, h: np.uint64) -> tuple[np.uint64, np.uint64]:  # pragma: no cover
    """SeedSequence's hashmix on 32-bit words; returns ``(value, new hash constant)``."""
    value = (value ^ h) & _M32
    h = (h * _MULT_A) & _M32
    value = (value * h) & _M32
    value ^= value >> _S16
    return value, h


@numba.njit(cache=True, nogil=True, inline="always")
def _mix(x: np.uint64, y: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    result = ((_MIX_MULT_L * x) - (_MIX_MULT_R * y)) & _M32
    return result ^ (result >> _S16)


@numba.njit(cache=True, nogil=True, inline="always")
def _advance(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64
) -> tuple[np.uint64, np.uint64]:  # pragma: no cover - compiled
    """``state * MULT + inc`` modulo 2**128, as (high, low) words."""
    lo = sl * _MUL_LO
    hi = _mulhi(sl, _MUL_LO) + sh * _MUL_LO + sl * _MUL_HI
    lo2 = lo + il
    carry = _ONE if lo2 < lo else _ZERO
    return hi + ih + carry, lo2


@numba.njit(cache=True, nogil=True)
def pcg64_seed_key(
    seed: np.uint64, key: np.uint64, has_key: bool
) -> tuple[np.uint64, np.uint64, np.uint64, np.uint64]:  # pragma: no cover - compiled
    """State of ``Generator(PCG64(SeedSequence(seed, spawn_key=(key,) if has_key else ())))``.

    ``SeedSequence`` assembles its entropy as the seed's little-endian 32-bit words (padded
    with zeros to the pool size of four words when a spawn key is given) followed by the
    spawn key's words, hashes the first four into the pool, mixes the pool, then mixes each
    remaining word into every pool word. ``key`` must be below 2**32 (one word).
    """
    words = np.zeros(2, dtype=np.uint64)
    words[0] = seed & _M32
    words[1] = seed >> _S32
    n_words = 2 if words[1] != _ZERO else 1
    pool = np.zeros(4, dtype=np.uint64)
    h = _INIT_A
    for i in range(4):
        pool[i], h = _hashmix(words[i] if i < n_words else _ZERO, h)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                v, h = _hashmix(pool[i_src], h)
                pool[i_dst] = _mix(pool[i_dst], v)
    if has_key:
        for i_dst in range(4):
            v, h = _hashmix(key & _M32, h)
            pool[i_dst] = _mix(pool[i_dst], v)
    # generate_state(4, uint64): 8 32-bit words, paired little-endian.
    out = np.zeros(8, dtype=np.uint64)
    hb = _INIT_B
    for i in range(8):
        v = pool[i % 4] ^ hb
        hb = (hb * _MULT_B) & _M32
        v = (v * hb) & _M32
        v ^= v >> _S16
        out[i] = v
    s_hi = out[0] | (out[1] << _S32)
    s_lo = out[2] | (out[3] << _S32)
    i_hi = out[4] | (out[5] << _S32)
    i_lo = out[6] | (out[7] << _S32)
    # pcg_setseq_128_srandom_r(initstate = (s_hi, s_lo), initseq = (i_hi, i_lo))
    ih = (i_hi << _ONE) | (i_lo >> _C63)
    il = (i_lo << _ONE) | _ONE
    sh, sl = _advance(_ZERO, _ZERO, ih, il)
    lo = sl + s_lo
    carry = _ONE if lo < sl else _ZERO
    sh, sl = _advance(sh + s_hi + carry, lo, ih, il)
    return sh, sl, ih, il


@numba.njit(cache=True, nogil=True)
def pcg64_seed(seed: np.uint64) -> tuple[np.uint64, np.uint64, np.uint64, np.uint64]:  # pragma: no cover
    """State ``(state_hi, state_lo, inc_hi, inc_lo)`` of ``numpy.random.default_rng(seed)``."""
    return pcg64_seed_key(seed, _ZERO, False)


@numba.njit(cache=True, nogil=True, inline="always")
def pcg64_draw(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64
) -> tuple[np.uint64, np.uint64, float]:  # pragma: no cover - compiled
    """Step the state and return ``(state_hi, state_lo, double in [0, 1))`` as ``Generator.random()``.

    The state lives in the caller's local variables (registers), not in memory.
    """
    sh, sl = _advance(sh, sl, ih, il)
    v = sh ^ sl
    rot = sh >> _S58
    out = (v >> rot) | (v << ((_C64 - rot) & _C63))
    return sh, sl, float(out >> _S11) * _INV53


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def normal_pair(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64
) -> tuple[np.uint64, np.uint64, float, float]:  # pragma: no cover - compiled
    """Two independent standard normal draws by Marsaglia's polar method.

    Repeatedly takes the next two ``random()`` doubles ``r1, r2``, sets ``v1 = 2 r1 - 1``,
    ``v2 = 2 r2 - 1`` and ``s = v1² + v2²`` until ``0 < s < 1``; then
    ``f = sqrt(-2 log(s) / s)`` and the draws are ``(v1 f, v2 f)``. No trigonometric
    function is needed (about 1.27 pairs of doubles per pair of normals).
    """
    while True:
        sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
        sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
        v1 = 2.0 * r1 - 1.0
        v2 = 2.0 * r2 - 1.0
        s = v1 * v1 + v2 * v2
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return sh, sl, v1 * f, v2 * f


@numba.njit(cache=True)
def pcg64_doubles_key(
    seed: np.uint64, key: np.uint64, has_key: bool, n: int
) -> NDArray[np.float64]:  # pragma: no cover
    """The first ``n`` doubles of ``Generator(PCG64(SeedSequence(seed, spawn_key=(key,))))`` (tests)."""
    sh, sl, ih, il = pcg64_seed_key(seed, key, has_key)
    out = np.empty(n)
    for i in range(n):
        sh, sl, out[i] = pcg64_draw(sh, sl, ih, il)
    return out


@numba.njit(cache=True)
def pcg64_doubles(seed: np.uint64, n: int) -> NDArray[np.float64]:  # pragma: no cover
    """The first ``n`` doubles of ``default_rng(seed).random(n)`` (used by the tests)."""
    sh, sl, ih, il = pcg64_seed(seed)
    out = np.empty(n)
    for i in range(n):
        sh, sl, out[i] = pcg64_draw(sh, sl, ih, il)
    return out
