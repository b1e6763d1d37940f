"""Integrators of the plant over one integration step ``dt``, with ``u`` and ``d`` held.

Three integrators, in kernel order (:data:`INTEGRATORS`):

* ``euler`` — the paper's forward Euler, every component from the old state:
  ``x[j+1] = x[j] + dt f(x[j], u, d[j])``;
* ``rk4`` — classical Runge–Kutta over each ``dt``;
* ``exact`` — the exact zero-order-hold response: each ``dt`` interval, with ``u`` and ``d``
  held, integrated by adaptive Dormand–Prince 5(4) to :data:`EXACT_RTOL` / :data:`EXACT_ATOL`.

Two forms exist. The single link's steps work on four scalars (:func:`step_link`,
:func:`exact_step_link`), which keeps the state in registers. Plants whose state is an array
of any size (the n-link arm) get the same three integrators from their right-hand side
``rhs(x, u, d, p, work, xdot)`` through :func:`array_plant_steps`. Either way the plant's
right-hand side is the one formula; nothing here repeats it.
"""

from __future__ import annotations

import math
import types as pytypes
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from .plant import plant_rhs

__all__ = [
    "EXACT",
    "EXACT_ATOL",
    "EXACT_MAX_SUBSTEPS",
    "EXACT_RTOL",
    "INTEGRATORS",
    "array_init",
    "array_plant_steps",
    "euler_step_link",
    "exact_step_link",
    "rebind",
    "rk4_step_link",
    "step_any_link",
    "step_link",
]

#: Integrators, in kernel order.
INTEGRATORS: tuple[str, ...] = ("euler", "rk4", "exact")
#: Kernel index of the ``exact`` integrator (compiled as its own episode loop).
EXACT = INTEGRATORS.index("exact")
#: Relative and absolute local tolerances of the ``exact`` integrator.
EXACT_RTOL = 1e-10
EXACT_ATOL = 1e-12
#: Sub-steps the ``exact`` integrator may take in one ``dt`` before it reports divergence.
EXACT_MAX_SUBSTEPS = 100_000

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


def rebind(func: Any, name: str, **bindings: Any) -> Any:
    """``func``'s code as a new function named ``name`` whose globals include ``bindings``.

    This is how one source is compiled several times against different building blocks
    (an integrator, a plant's right-hand side, a control law): each copy has its own name
    (and so its own Numba cache entry) and Numba inlines the bound functions into it. A
    function passed as an argument, or a runtime branch to a rarely used path, costs the
    episode loop about 15 %.
    """
    glb = dict(func.__globals__)
    glb.update(bindings)
    code = func.__code__
    code = code.replace(co_name=name, co_qualname=name) if hasattr(code, "co_qualname") \
        else code.replace(co_name=name)
    out = pytypes.FunctionType(code, glb, name, func.__defaults__, func.__closure__)
    out.__qualname__ = name
    out.__module__ = func.__module__
    out.__doc__ = func.__doc__
    out.__annotations__ = dict(func.__annotations__)
    return out


# ----------------------------------------------------------------------------- single link

@numba.njit(cache=True, nogil=True, error_model="numpy")
def exact_step_link(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """The single link's response over ``dt`` with ``u, d`` held: adaptive Dormand–Prince 5(4).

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
def euler_step_link(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One forward-Euler step of the single link, ``u, d`` held."""
    f1, f2, f3, f4 = plant_rhs(x1, x2, x3, x4, u, d1, d2, p)
    return x1 + dt * f1, x2 + dt * f2, x3 + dt * f3, x4 + dt * f4


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def rk4_step_link(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One classical RK4 step of the single link, ``u, d`` held."""
    f1, f2, f3, f4 = plant_rhs(x1, x2, x3, x4, u, d1, d2, p)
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
def step_link(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float, integrator: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One Euler (``integrator == 0``) or RK4 step of the single link, ``u, d`` held."""
    if integrator == 0:
        return euler_step_link(x1, x2, x3, x4, u, d1, d2, p, dt)
    return rk4_step_link(x1, x2, x3, x4, u, d1, d2, p, dt)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def step_any_link(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64], dt: float, integrator: int,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Any integrator by index (the per-step API; the batch kernel specializes instead)."""
    if integrator == EXACT:
        return exact_step_link(x1, x2, x3, x4, u, d1, d2, p, dt)
    return step_link(x1, x2, x3, x4, u, d1, d2, p, dt, integrator)


# ------------------------------------------------------------------ array-state plants

def _euler_rk4_py(
    x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64], p: NDArray[np.float64],
    dt: float, limit: float, work: NDArray[np.float64],
) -> tuple[NDArray[np.float64], bool]:  # pragma: no cover - compiled
    """Euler (``_RK4`` false) or RK4 step of an array-state plant in place; True (``x`` kept) if it diverged.

    ``work`` holds ``6 nx`` floats for the stages, then the right-hand side's own scratch.
    """
    nx = x.shape[0]
    f = work[0:nx]
    g = work[nx:2 * nx]
    k = work[2 * nx:3 * nx]
    m = work[3 * nx:4 * nx]
    z = work[4 * nx:5 * nx]
    y = work[5 * nx:6 * nx]
    scratch = work[6 * nx:]
    _RHS(x, u, d, p, scratch, f)
    if not _RK4:
        for i in range(nx):
            y[i] = x[i] + dt * f[i]
    else:
        h = 0.5 * dt
        for i in range(nx):
            z[i] = x[i] + h * f[i]
        _RHS(z, u, d, p, scratch, g)
        for i in range(nx):
            z[i] = x[i] + h * g[i]
        _RHS(z, u, d, p, scratch, k)
        for i in range(nx):
            z[i] = x[i] + dt * k[i]
        _RHS(z, u, d, p, scratch, m)
        s = dt / 6.0
        for i in range(nx):
            y[i] = x[i] + s * (f[i] + 2.0 * g[i] + 2.0 * k[i] + m[i])
    ok = True
    for i in range(nx):
        ok &= abs(y[i]) <= limit
    if not ok:
        return x, True
    for i in range(nx):
        x[i] = y[i]
    return x, False


def _exact_py(
    x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64], p: NDArray[np.float64],
    dt: float, limit: float, work: NDArray[np.float64],
) -> tuple[NDArray[np.float64], bool]:  # pragma: no cover - compiled
    """Adaptive Dormand–Prince 5(4) over ``dt`` of an array-state plant (as :func:`exact_step_link`).

    ``work`` holds ``9 nx`` floats (seven stages, ``y``, ``z``), then the right-hand side's
    own scratch.
    """
    nx = x.shape[0]
    kk = work[0:7 * nx]
    y = work[7 * nx:8 * nx]
    z = work[8 * nx:9 * nx]
    scratch = work[9 * nx:]
    for i in range(nx):
        y[i] = x[i]
    t = 0.0
    h = dt
    done = False
    for _ in range(EXACT_MAX_SUBSTEPS):
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        _RHS(y, u, d, p, scratch, kk[0:nx])
        for s in range(1, 7):
            for i in range(nx):
                acc = 0.0
                for r in range(s):
                    acc += _DP_A[s, r] * kk[r * nx + i]
                z[i] = y[i] + h * acc
            _RHS(z, u, d, p, scratch, kk[s * nx:(s + 1) * nx])
        err = 0.0
        for i in range(nx):
            e = 0.0
            for r in range(7):
                e += _DP_E[r] * kk[r * nx + i]
            scale = EXACT_ATOL + EXACT_RTOL * max(abs(y[i]), abs(z[i]))
            err += (h * e / scale) ** 2
        err = math.sqrt(err / nx)
        if not math.isfinite(err):
            break
        if err <= 1.0:
            for i in range(nx):
                y[i] = z[i]
            t += h
            if last:
                done = True
                break
        fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        h *= min(fac, 1.0) if err > 1.0 else fac
    if not done:
        return x, True
    ok = True
    for i in range(nx):
        ok &= abs(y[i]) <= limit
    if not ok:
        return x, True
    for i in range(nx):
        x[i] = y[i]
    return x, False


#: Floats of integrator scratch per state component that :func:`array_plant_steps` needs.
ARRAY_STEP_WORK = 9


def array_plant_steps(rhs: Callable[..., None], name: str, inline: bool = False) -> dict[str, Any]:
    """Compile the three integrator steps of an array-state plant with right-hand side ``rhs``.

    Parameters
    ----------
    rhs : Numba-compiled function
        ``rhs(x, u, d, p, work, xdot)``: fills ``xdot`` with the state derivative at state
        ``x`` (shape ``(nx,)``), torques ``u``, disturbance accelerations ``d`` and packed
        parameters ``p``, using ``work`` as scratch (no allocation).
    name : str
        Plant-family name (names the compiled copies and their cache entries).
    inline : bool
        Compile the Euler and RK4 steps ``inline="always"`` (Numba inlines them into the
        episode loop, which for a small state saves a call with array arguments per
        integration step); the adaptive ``exact`` step is always a real call.

    Returns
    -------
    dict
        ``{"euler": step, "rk4": step, "exact": step}``, each
        ``step(x, u, d, p, dt, limit, work) -> (x, diverged)``: advances ``x`` in place, or
        leaves it unchanged and returns ``diverged`` True if the new state is non-finite
        or exceeds ``limit``.
        ``work`` must hold ``ARRAY_STEP_WORK * nx`` floats followed by the right-hand
        side's scratch.
    """
    jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    fixed = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always") if inline else jit
    return {
        "euler": fixed(rebind(_euler_rk4_py, f"_step_euler_{name}", _RHS=rhs, _RK4=False)),
        "rk4": fixed(rebind(_euler_rk4_py, f"_step_rk4_{name}", _RHS=rhs, _RK4=True)),
        "exact": jit(rebind(_exact_py, f"_step_exact_{name}", _RHS=rhs)),
    }


def _unbound_rhs(*args: Any) -> None:  # pragma: no cover - placeholder replaced by rebind
    raise NotImplementedError("array_plant_steps binds _RHS")


_RHS = _unbound_rhs
_RK4 = False


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def array_init(x0: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """The loop state of an array plant: a copy of the initial-state row."""
    return x0.copy()
