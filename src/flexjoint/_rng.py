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
    "NOISE_KEY", "RANDOMIZE_KEY", "ZIG_R", "ZIG_RATIO", "ZIG_X", "normal", "normals_key", "pcg64_doubles",
    "pcg64_doubles_key", "pcg64_draw", "pcg64_next", "pcg64_seed", "pcg64_seed_key",
]

#: Spawn key of an episode's sensor-noise stream: ``SeedSequence(seed, spawn_key=(1,))``.
NOISE_KEY = 1
#: Spawn key of an episode's plant-randomization stream: ``SeedSequence(seed, spawn_key=(2,))``.
RANDOMIZE_KEY = 2

_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S16 = np.uint64(16)
_S11 = np.uint64(11)
_M7 = np.uint64(0x7F)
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


#: Ziggurat of the standard normal density (Doornik's 128-block form of Marsaglia and
#: Tsang's method): block edges ``x_0 = V / f(R)``, ``x_1 = R``,
#: ``x_{i+1} = sqrt(-2 ln(V / x_i + f(x_i)))``, ``x_128 = 0`` with ``f(x) = exp(-x²/2)``,
#: ``R = 3.442619855899`` and block area ``V = 9.91256303526217e-3`` (Doornik, "An improved
#: ziggurat method to generate normal random samples", 2005). Written out so every machine
#: uses the same bits.
ZIG_R = 3.442619855899
_ZIG_X_TUPLE: tuple[float, ...] = (
    3.7130862467425505,
    3.442619855899,
    3.2230849845811416,
    3.0832288582168683,
    2.9786962526477803,
    2.894344007021529,
    2.8231253505489105,
    2.761169372387177,
    2.7061135731218195,
    2.6564064112613597,
    2.6109722484318474,
    2.569033625924938,
    2.5300096723888275,
    2.493454522095372,
    2.4590181774118305,
    2.42642064553375,
    2.3954342780110625,
    2.3658713701176386,
    2.3375752413392368,
    2.310413683698763,
    2.2842740596774718,
    2.2590595738691985,
    2.2346863955909795,
    2.2110814088787034,
    2.188180432076049,
    2.165926793748922,
    2.1442701823603953,
    2.1231657086739766,
    2.1025731351892385,
    2.082456237992017,
    2.0627822745083084,
    2.0435215366550676,
    2.0246469733773855,
    2.006133869963472,
    1.98795957412762,
    1.9701032608543265,
    1.9525457295535567,
    1.9352692282966228,
    1.9182573008645099,
    1.901494653105151,
    1.884967035707759,
    1.8686611409944887,
    1.8525645117280911,
    1.836665460258446,
    1.8209529965961255,
    1.8054167642192285,
    1.7900469825998586,
    1.7748343955860695,
    1.7597702248995934,
    1.7448461281138004,
    1.7300541605637305,
    1.7153867407136676,
    1.7008366185699169,
    1.6863968467791681,
    1.672060754097601,
    1.6578219209540241,
    1.6436741568628686,
    1.6296114794706347,
    1.615628095043161,
    1.6017183802213781,
    1.5878768648905761,
    1.5740982160230008,
    1.560377222366169,
    1.5467087798599104,
    1.5330878776740433,
    1.5195095847659401,
    1.5059690368632033,
    1.492461423781354,
    1.4789819769899242,
    1.4655259573427108,
    1.4520886428892246,
    1.4386653166845635,
    1.42525125451406,
    1.4118417124470577,
    1.3984319141310053,
    1.3850170377326518,
    1.3715922024273426,
    1.3581524543301435,
    1.344692751753547,
    1.3312079496656273,
    1.317692783209414,
    1.3041418501286168,
    1.2905495919261964,
    1.2769102735601556,
    1.263217961454621,
    1.2494664995730682,
    1.2356494832633627,
    1.2217602305399964,
    1.2077917504159497,
    1.1937367078331287,
    1.1795873846639882,
    1.1653356361647524,
    1.1509728421488674,
    1.1364898520131608,
    1.1218769225825422,
    1.107123647534036,
    1.0922188769072774,
    1.0771506248928957,
    1.0619059636948243,
    1.0464709007640454,
    1.0308302360681956,
    1.0149673952513305,
    0.9988642334929836,
    0.982500803515429,
    0.9658550794011499,
    0.9489026255113064,
    0.9316161966151508,
    0.9139652510230323,
    0.8959153525809377,
    0.8774274291129234,
    0.8584568431938132,
    0.8389522142975774,
    0.8188539067003573,
    0.7980920606440569,
    0.7765839878947599,
    0.7542306644540556,
    0.7309119106424888,
    0.7064796113354365,
    0.6807479186691546,
    0.6534786387399752,
    0.6243585973360507,
    0.5929629424714483,
    0.5586921784081852,
    0.5206560387620606,
    0.4774378372966898,
    0.4265479863554235,
    0.36287143109703196,
    0.27232086481396467,
    0.0,
)
ZIG_X = np.array(_ZIG_X_TUPLE)
#: ``x_{i+1} / x_i``: a draw ``u x_i`` with ``|u|`` below it lies inside the density.
ZIG_RATIO = ZIG_X[1:] / ZIG_X[:-1]
ZIG_X.setflags(write=False)
ZIG_RATIO.setflags(write=False)


@numba.njit(cache=True, nogil=True, inline="always")
def pcg64_next(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64
) -> tuple[np.uint64, np.uint64, np.uint64]:  # pragma: no cover - compiled
    """Step the state and return ``(state_hi, state_lo, next 64-bit output)`` (``PCG64.random_raw()``)."""
    sh, sl = _advance(sh, sl, ih, il)
    v = sh ^ sl
    rot = sh >> _S58
    return sh, sl, (v >> rot) | (v << ((_C64 - rot) & _C63))


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def normal(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64
) -> tuple[np.uint64, np.uint64, float]:  # pragma: no cover - compiled
    """One standard normal draw by the ziggurat method (about one 64-bit output per draw).

    Each try takes the next output ``w``: block ``i = w & 127`` and ``u = 2 U - 1`` with
    ``U = (w >> 11) 2⁻⁵³`` (disjoint bits). ``|u| < x_{i+1}/x_i``: return ``u x_i``. Block 0
    (the base, with the tail): draw ``a, b`` (the next two ``random()`` doubles) until
    ``-2 ln(1 - b) >= (ln(1 - a) / R)²`` and return ``±(R - ln(1 - a) / R)`` with the sign of
    ``u``. Otherwise ``x = u x_i`` is kept when ``f1 + c (f0 - f1) < 1``, with ``c`` the next
    double and ``f0, f1 = exp(-(x_i² - x²)/2), exp(-(x_{i+1}² - x²)/2)``.
    """
    while True:
        sh, sl, w = pcg64_next(sh, sl, ih, il)
        i = int(w & _M7)
        u = 2.0 * (float(w >> _S11) * _INV53) - 1.0
        xi = ZIG_X[i]
        if abs(u) < ZIG_RATIO[i]:
            return sh, sl, u * xi
        if i == 0:
            while True:
                sh, sl, a = pcg64_draw(sh, sl, ih, il)
                sh, sl, b = pcg64_draw(sh, sl, ih, il)
                t = math.log(1.0 - a) / ZIG_R
                if -2.0 * math.log(1.0 - b) >= t * t:
                    break
            return sh, sl, (t - ZIG_R) if u < 0.0 else (ZIG_R - t)
        x = u * xi
        xj = ZIG_X[i + 1]
        f0 = math.exp(-0.5 * (xi * xi - x * x))
        f1 = math.exp(-0.5 * (xj * xj - x * x))
        sh, sl, c = pcg64_draw(sh, sl, ih, il)
        if f1 + c * (f0 - f1) < 1.0:
            return sh, sl, x


@numba.njit(cache=True)
def normals_key(seed: np.uint64, key: np.uint64, n: int) -> NDArray[np.float64]:  # pragma: no cover
    """The first ``n`` draws of :func:`normal` on ``SeedSequence(seed, spawn_key=(key,))`` (tests)."""
    sh, sl, ih, il = pcg64_seed_key(seed, key, True)
    out = np.empty(n)
    for i in range(n):
        sh, sl, out[i] = normal(sh, sl, ih, il)
    return out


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
