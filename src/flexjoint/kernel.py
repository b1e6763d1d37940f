"""The compiled simulation kernel (SPEC.md §2), batched over episodes.

One episode: ``n_control`` control steps of ``steps_per_control`` integration steps
of size ``dt``. At ``t_n = n Tc`` the cost sample ``|e1(t_n)|`` is taken, the control
law runs on ``x(t_n)`` and the reference at ``t_n``, and its torque is held (ZOH) for
the next ``steps_per_control`` steps. Forward Euler updates every component from the
old state: ``x[j+1] = x[j] + dt f(x[j], u, d[j])``; RK4 and the exact zero-order-hold
response (adaptive Dormand–Prince over each ``dt``, ``exact``) are offered as options.

An episode stops at the first integration step whose state is non-finite or exceeds
``limit`` in magnitude; it is then marked diverged with cost ``+inf``.

Everything here calls :func:`flexjoint.plant.plant_rhs` and
:func:`flexjoint.controllers.control_law`: no formula is repeated. The same
:func:`integrate` serves the per-step API used by the Gymnasium environment.

Packed inputs: ``ref = [kind, A, a, b]`` (:class:`flexjoint.references.Reference`),
``dist = [kind, A1, A2, per_control, a, b]`` (:class:`flexjoint.disturbances.Disturbance`).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import prange
from numpy.typing import NDArray

from ._rng import pcg64_draw, pcg64_seed
from .controllers import control_law
from .plant import plant_rhs
from .references import reference_value

__all__ = ["EXACT_ATOL", "EXACT_RTOL", "INTEGRATORS", "N_CONTROL_SIGNALS", "integrate", "run_batch", "run_batch_serial"]

#: Integrators, in kernel order: the paper's forward Euler, classical RK4 over each ``dt``,
#: and ``exact``, the exact zero-order-hold response (each ``dt`` interval, with ``u`` and
#: ``d`` held, integrated by adaptive Dormand–Prince 5(4) to :data:`EXACT_RTOL`).
INTEGRATORS: tuple[str, ...] = ("euler", "rk4", "exact")
#: Kernel index of the ``exact`` integrator (compiled as its own episode loop).
_EXACT = INTEGRATORS.index("exact")
#: Relative and absolute local tolerances of the ``exact`` integrator.
EXACT_RTOL = 1e-10
EXACT_ATOL = 1e-12
#: Sub-steps the ``exact`` integrator may take in one ``dt`` before it reports divergence.
EXACT_MAX_SUBSTEPS = 100_000
#: Columns of the per-control-step record: x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2.
CONTROL_SIGNALS: tuple[str, ...] = (
    "x1d", "x1d_dot", "e1", "x3d", "u", "dkp1", "dkd1", "dkp2", "dkd2",
)
N_CONTROL_SIGNALS = len(CONTROL_SIGNALS)


# Dormand–Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Nørsett & Wanner, Table 5.2).
_DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
#: Fifth-order weights (the last row of ``_DP_A``) minus the embedded fourth-order ones.
_DP_E = np.array([
    35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
    -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40,
])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _exact_step(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """The plant's response over ``dt`` with ``u, d`` held: adaptive Dormand–Prince 5(4).

    Local error per sub-step below ``EXACT_ATOL + EXACT_RTOL |x_i|`` (RMS norm), step
    size control ``h ← h · clip(0.9 err^(-1/5), 0.2, 5)``; the last sub-step ends exactly
    at ``dt``. Returns NaN (which the caller reports as divergence) if the error is not
    finite or more than ``EXACT_MAX_SUBSTEPS`` sub-steps would be needed.
    """
    y = np.array([x1, x2, x3, x4])
    z = np.empty(4)
    k = np.empty((7, 4))
    t = 0.0
    h = dt
    for _ in range(EXACT_MAX_SUBSTEPS):
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        k[0, 0], k[0, 1], k[0, 2], k[0, 3] = plant_rhs(y[0], y[1], y[2], y[3], u, d1, d2, p)
        for s in range(1, 7):
            for i in range(4):
                acc = 0.0
                for r in range(s):
                    acc += _DP_A[s, r] * k[r, i]
                z[i] = y[i] + h * acc
            k[s, 0], k[s, 1], k[s, 2], k[s, 3] = plant_rhs(z[0], z[1], z[2], z[3], u, d1, d2, p)
        err = 0.0
        for i in range(4):
            e = 0.0
            for r in range(7):
                e += _DP_E[r] * k[r, i]
            scale = EXACT_ATOL + EXACT_RTOL * max(abs(y[i]), abs(z[i]))
            err += (h * e / scale) ** 2
        err = math.sqrt(err / 4.0)
        if not math.isfinite(err):
            break
        if err <= 1.0:
            y[0], y[1], y[2], y[3] = z[0], z[1], z[2], z[3]  # stage 7 is the 5th-order solution
            t += h
            if last:
                return y[0], y[1], y[2], y[3]
        fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        h *= min(fac, 1.0) if err > 1.0 else fac
    return math.nan, math.nan, math.nan, math.nan


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _step(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float, integrator: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One Euler (``integrator == 0``) or RK4 step of size ``dt`` with ``u, d`` held."""
    f1, f2, f3, f4 = plant_rhs(x1, x2, x3, x4, u, d1, d2, p)
    if integrator == 0:
        return x1 + dt * f1, x2 + dt * f2, x3 + dt * f3, x4 + dt * f4
    h = 0.5 * dt
    g1, g2, g3, g4 = plant_rhs(x1 + h * f1, x2 + h * f2, x3 + h * f3, x4 + h * f4, u, d1, d2, p)
    k1, k2, k3, k4 = plant_rhs(x1 + h * g1, x2 + h * g2, x3 + h * g3, x4 + h * g4, u, d1, d2, p)
    m1, m2, m3, m4 = plant_rhs(x1 + dt * k1, x2 + dt * k2, x3 + dt * k3, x4 + dt * k4, u, d1, d2, p)
    s = dt / 6.0
    return (
        x1 + s * (f1 + 2.0 * g1 + 2.0 * k1 + m1),
        x2 + s * (f2 + 2.0 * g2 + 2.0 * k2 + m2),
        x3 + s * (f3 + 2.0 * g3 + 2.0 * k3 + m3),
        x4 + s * (f4 + 2.0 * g4 + 2.0 * k4 + m4),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _step_exact(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float, integrator: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """:func:`_exact_step` with :func:`_step`'s signature (the ``exact`` integrator)."""
    return _exact_step(x1, x2, x3, x4, u, d1, d2, p, dt)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _step_any(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float, integrator: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Any integrator by index (the per-step API; the batch kernel specializes instead)."""
    if integrator == _EXACT:
        return _exact_step(x1, x2, x3, x4, u, d1, d2, p, dt)
    return _step(x1, x2, x3, x4, u, d1, d2, p, dt, integrator)


def _with_step(func: Any, name: str, step: Any) -> Any:
    """``func`` compiled against another step function: same source, its own name and cache.

    The episode loop is written once (:func:`_episode`) and refers to ``_step``. For the
    adaptive ``exact`` integrator the same code is rebuilt with ``_step`` bound to
    :func:`_step_exact`, so Numba inlines each step function into its own loop. (A branch
    to the adaptive integrator inside the Euler loop, or a step function passed as an
    argument, costs the Euler episode about 15 %.)
    """
    import types as pytypes

    glb = dict(func.__globals__)
    glb["_step"] = step
    code = func.__code__.replace(co_name=name, co_qualname=name) if hasattr(func.__code__, "co_qualname") \
        else func.__code__.replace(co_name=name)
    out = pytypes.FunctionType(code, glb, name, func.__defaults__, func.__closure__)
    out.__qualname__ = name
    out.__module__ = func.__module__
    out.__doc__ = func.__doc__
    out.__annotations__ = dict(func.__annotations__)
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bad(x1: float, x2: float, x3: float, x4: float, limit: float) -> bool:  # pragma: no cover
    # NaN fails every comparison, so "not (|x| <= limit)" catches NaN and inf too; "&" (not
    # "and") keeps it branch-free.
    return not ((abs(x1) <= limit) & (abs(x2) <= limit) & (abs(x3) <= limit) & (abs(x4) <= limit))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _deterministic_disturbance(t: float, dist: NDArray[np.float64]) -> tuple[float, float]:  # pragma: no cover
    kind = int(dist[0])
    if kind == 2:  # step
        if t >= dist[4]:
            return dist[1], dist[2]
        return 0.0, 0.0
    if kind == 3:  # sine
        s = math.sin(2.0 * math.pi * dist[4] * t + dist[5])
        return dist[1] * s, dist[2] * s
    if kind == 4:  # pulse
        if dist[4] <= t < dist[4] + dist[5]:
            return dist[1], dist[2]
        return 0.0, 0.0
    return 0.0, 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def integrate(
    x: NDArray[np.float64], u: float, d: NDArray[np.float64], p: NDArray[np.float64],
    dt: float, integrator: int, limit: float,
) -> bool:  # pragma: no cover - compiled
    """Advance ``x`` in place over ``len(d)`` steps with torque ``u`` held (per-step API).

    Parameters
    ----------
    x : ndarray, shape (4,)
        State, overwritten with the new state.
    u : float
        Torque held over the steps, N·m.
    d : ndarray, shape (steps, 2)
        Disturbance ``(d1, d2)`` of each step, rad/s².
    p : ndarray, shape (7,)
        Packed plant parameters.
    dt : float
        Integration step, s.
    integrator : int
        Index into :data:`INTEGRATORS`.
    limit : float
        Divergence threshold on ``|x_i|``.

    Returns
    -------
    bool
        True if the state diverged (``x`` then holds the last valid state).
    """
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    for j in range(d.shape[0]):
        y1, y2, y3, y4 = _step_any(x1, x2, x3, x4, u, d[j, 0], d[j, 1], p, dt, integrator)
        if _bad(y1, y2, y3, y4, limit):
            x[0], x[1], x[2], x[3] = x1, x2, x3, x4
            return True
        x1, x2, x3, x4 = y1, y2, y3, y4
    x[0], x[1], x[2], x[3] = x1, x2, x3, x4
    return False


def _episode_py(
    mode: int, gains: NDArray[np.float64], p: NDArray[np.float64], dom: NDArray[np.float64],
    x0: NDArray[np.float64], seed: np.uint64, ref: NDArray[np.float64], dist: NDArray[np.float64],
    dt: float, spc: int, n_control: int, integrator: int, limit: float,
    record: bool, rec_x: NDArray[np.float64], rec_c: NDArray[np.float64], rec_d: NDArray[np.float64],
    final: NDArray[np.float64],
) -> tuple[float, bool, int, int]:  # pragma: no cover - compiled
    """Run one episode; return ``(cost, diverged, n_control_done, n_states)``.

    The one source of the episode loop: compiled as :func:`_episode` (Euler and RK4
    through ``_step``) and, with ``_step`` bound to :func:`_step_exact`, as
    :func:`_episode_exact` (see :func:`_with_step`).
    """
    kind = int(dist[0])
    uniform = kind == 1
    per_control = dist[3] != 0.0
    sh, sl, ih, il = pcg64_seed(seed if uniform else np.uint64(0))
    a1, a2 = dist[1], dist[2]
    w1, w2 = a1 - (-a1), a2 - (-a2)
    tc = spc * dt
    x1, x2, x3, x4 = x0[0], x0[1], x0[2], x0[3]
    if record:
        rec_x[0, 0], rec_x[0, 1], rec_x[0, 2], rec_x[0, 3] = x1, x2, x3, x4
    cost = 0.0
    d1 = 0.0
    d2 = 0.0
    j = 0
    for n in range(n_control):
        t = n * tc
        x1d, x1d_dot = reference_value(t, ref)
        e1 = x1d - x1
        cost += abs(e1)
        u, x3d, dkp1, dkd1, dkp2, dkd2 = control_law(
            mode, x1, x2, x3, x4, x1d, x1d_dot, gains, p, dom
        )
        if record:
            rec_c[n, 0], rec_c[n, 1], rec_c[n, 2], rec_c[n, 3] = x1d, x1d_dot, e1, x3d
            rec_c[n, 4], rec_c[n, 5], rec_c[n, 6] = u, dkp1, dkd1
            rec_c[n, 7], rec_c[n, 8] = dkp2, dkd2
        if uniform and per_control:
            sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
            sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
            d1 = -a1 + w1 * r1
            d2 = -a2 + w2 * r2
        for _ in range(spc):
            if uniform:
                if not per_control:
                    sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
                    sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
                    d1 = -a1 + w1 * r1
                    d2 = -a2 + w2 * r2
            elif kind != 0:
                d1, d2 = _deterministic_disturbance(j * dt, dist)
            y1, y2, y3, y4 = _step(x1, x2, x3, x4, u, d1, d2, p, dt, integrator)
            if record:
                rec_d[j, 0], rec_d[j, 1] = d1, d2
            if _bad(y1, y2, y3, y4, limit):
                final[0], final[1], final[2], final[3] = x1, x2, x3, x4
                return math.inf, True, n + 1, j + 1
            x1, x2, x3, x4 = y1, y2, y3, y4
            j += 1
            if record:
                rec_x[j, 0], rec_x[j, 1], rec_x[j, 2], rec_x[j, 3] = x1, x2, x3, x4
    final[0], final[1], final[2], final[3] = x1, x2, x3, x4
    return cost, False, n_control, j + 1


_episode = numba.njit(cache=True, nogil=True, error_model="numpy")(_episode_py)
_episode_exact = numba.njit(cache=True, nogil=True, error_model="numpy")(
    _with_step(_episode_py, "_episode_exact", _step_exact)
)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _episode_into(
    b: int, modes: NDArray[np.int64], gains: NDArray[np.float64], plants: NDArray[np.float64],
    dom: NDArray[np.float64], x0: NDArray[np.float64], seeds: NDArray[np.uint64],
    ref: NDArray[np.float64], dist: NDArray[np.float64],
    dt: float, spc: int, n_control: int, integrator: int, limit: float, record: bool,
    rec_x: NDArray[np.float64], rec_c: NDArray[np.float64], rec_d: NDArray[np.float64],
    cost: NDArray[np.float64], diverged: NDArray[np.bool_], n_done: NDArray[np.int64],
    n_states: NDArray[np.int64], final: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """Run episode ``b`` of a batch and store its outputs (shared by both batch kernels)."""
    i = np.int64(b)  # a prange index may arrive unsigned; keep every index signed
    r = i * np.int64(1 if record else 0)
    if integrator == _EXACT:
        c, dv, nd, ns = _episode_exact(
            modes[i], gains[i], plants[i], dom, x0[i], seeds[i], ref, dist,
            dt, spc, n_control, integrator, limit, record, rec_x[r], rec_c[r], rec_d[r], final[i],
        )
    else:
        c, dv, nd, ns = _episode(
            modes[i], gains[i], plants[i], dom, x0[i], seeds[i], ref, dist,
            dt, spc, n_control, integrator, limit, record, rec_x[r], rec_c[r], rec_d[r], final[i],
        )
    cost[i] = c
    diverged[i] = dv
    n_done[i] = nd
    n_states[i] = ns


@numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def run_batch(
    modes: NDArray[np.int64], gains: NDArray[np.float64], plants: NDArray[np.float64],
    dom: NDArray[np.float64], x0: NDArray[np.float64], seeds: NDArray[np.uint64],
    ref: NDArray[np.float64], dist: NDArray[np.float64],
    dt: float, spc: int, n_control: int, integrator: int, limit: float, record: bool,
    rec_x: NDArray[np.float64], rec_c: NDArray[np.float64], rec_d: NDArray[np.float64],
    cost: NDArray[np.float64], diverged: NDArray[np.bool_], n_done: NDArray[np.int64],
    n_states: NDArray[np.int64], final: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """Run ``B = len(modes)`` episodes, spread over Numba's threads; outputs in place.

    Episode ``b`` uses ``modes[b]``, ``gains[b]``, ``plants[b]``, ``x0[b]`` and the
    disturbance stream ``default_rng(seeds[b])``; with ``record`` its trajectory goes
    to ``rec_x[b]`` (states), ``rec_c[b]`` (:data:`CONTROL_SIGNALS`) and ``rec_d[b]``.
    """
    for b in prange(modes.shape[0]):
        _episode_into(b, modes, gains, plants, dom, x0, seeds, ref, dist, dt, spc, n_control, integrator,
                      limit, record, rec_x, rec_c, rec_d, cost, diverged, n_done, n_states, final)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def run_batch_serial(
    modes: NDArray[np.int64], gains: NDArray[np.float64], plants: NDArray[np.float64],
    dom: NDArray[np.float64], x0: NDArray[np.float64], seeds: NDArray[np.uint64],
    ref: NDArray[np.float64], dist: NDArray[np.float64],
    dt: float, spc: int, n_control: int, integrator: int, limit: float, record: bool,
    rec_x: NDArray[np.float64], rec_c: NDArray[np.float64], rec_d: NDArray[np.float64],
    cost: NDArray[np.float64], diverged: NDArray[np.bool_], n_done: NDArray[np.int64],
    n_states: NDArray[np.int64], final: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """:func:`run_batch` on the calling thread only (its own compiled function and cache entry)."""
    for b in range(modes.shape[0]):
        _episode_into(b, modes, gains, plants, dom, x0, seeds, ref, dist, dt, spc, n_control, integrator,
                      limit, record, rec_x, rec_c, rec_d, cost, diverged, n_done, n_states, final)
