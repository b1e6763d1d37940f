"""The compiled simulation kernel, batched over episodes (docs/conventions.md).

One episode: ``n_control`` control steps of ``steps_per_control`` integration steps of
size ``dt``. At each control instant ``t_n = n Tc`` the loop runs four stages:

1. **cost** — the sample ``Σ_joints |e1(t_n)|`` of the *true* state;
2. **measurement** — the state the controller sees: the true state plus Gaussian sensor
   noise (its own stream, see below) and encoder quantization of the measured angles;
3. **control** — the controller family's law on the measured state, the reference at
   ``t_n`` (value and four derivatives per joint) and the controller's own plant model;
4. **actuation** — an input delay of ``N`` control periods (zero torque before), then
   saturation ``|u| ≤ u_max`` and a slew-rate limit ``|Δu| ≤ rate · Tc``;

then the applied torque is held (zero-order hold) for ``steps_per_control`` integration
steps of the plant family's integrator, with the disturbance redrawn or evaluated per step
(or per control step). Each real-machine stage is a branch on a per-episode setting that is
off by default, so an episode without them runs the paper's loop exactly.

An episode stops at the first integration step whose state is non-finite or exceeds
``limit`` in magnitude; it is then marked diverged with cost ``+inf``.

**One loop source.** :func:`_episode_py` is written once against building blocks named
``_P_*`` (plant family) and ``_LAW`` (controller family); :func:`compiled_kernel` compiles
a copy of it per ``(plant family, controller family, exact integrator or not)`` with those
names bound (:func:`flexjoint.integrators.rebind`), so Numba inlines each family's code into
its own loop, and caches the result.

**Packed episode spec.** A batch is three records (:class:`EpisodeInputs`,
:class:`BatchSettings`, :class:`EpisodeOutputs`). Every per-episode input has a leading
batch axis of length ``B``, or of length 1 for a row shared by every episode.

**Random streams** of an episode with seed ``s`` (all bit-exact NumPy streams,
:mod:`flexjoint._rng`): the disturbance draws from ``numpy.random.default_rng(s)``; the
sensor noise from ``Generator(PCG64(SeedSequence(s, spawn_key=(1,))))`` (one ziggurat normal,
:func:`flexjoint._rng.normal`, per state component in order at every control instant when any
noise level is non-zero); plant randomization (done before the kernel, by
:mod:`flexjoint.scenarios`) from ``spawn_key=(2,)``. Turning one on never shifts another.
"""

from __future__ import annotations

import hashlib
import math
from functools import cache, lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from ._rng import NOISE_KEY, normal, pcg64_draw, pcg64_seed, pcg64_seed_key
from .families import ControllerFamily, PlantFamily
from .integrators import (
    EXACT,
    EXACT_ATOL,
    EXACT_RTOL,
    INTEGRATORS,
    euler_step_link,
    exact_step_link,
    rebind,
    rk4_step_link,
    step_any_link,
)
from .references import reference_derivatives_row

__all__ = [
    "EFFECT_FIELDS",
    "EXACT_ATOL",
    "EXACT_RTOL",
    "INTEGRATORS",
    "SINGLE_LINK",
    "BatchSettings",
    "EpisodeInputs",
    "EpisodeOutputs",
    "compiled_kernel",
    "effect_names",
    "integrate",
]

#: Per-episode real-machine settings, in the packed ``effects`` row (then one noise standard
#: deviation per state component): torque limit (N·m, ``inf`` = off), slew-rate limit
#: (N·m/s, ``inf`` = off), encoder quantization of the measured angles (rad, 0 = off) and
#: input delay (control periods, 0 = off).
EFFECT_FIELDS: tuple[str, ...] = ("torque_limit", "slew_limit", "quantization", "delay")
_N_EFFECT_FIXED = len(EFFECT_FIELDS)


def effect_names(state_names: tuple[str, ...]) -> tuple[str, ...]:
    """Names of a packed ``effects`` row for a plant with these state names."""
    return EFFECT_FIELDS + tuple(f"noise_{s}" for s in state_names)


class EpisodeInputs(NamedTuple):
    """Per-episode inputs; each has a leading axis of length ``B`` (or 1: shared).

    Attributes
    ----------
    variant : ndarray of int64, (B,)
        Controller variant within its family.
    params : ndarray, (B, P)
        Packed controller parameters (the family's ``param_names``).
    plant : ndarray, (B, Q)
        Packed parameters of the simulated plant.
    model : ndarray, (B, Q)
        Packed parameters of the controller's own plant model.
    x0 : ndarray, (B, nx)
        Initial states.
    seed : ndarray of uint64, (B,)
        Episode seeds.
    ref : ndarray, (B, n_joints, 6)
        Packed reference row per joint (:meth:`flexjoint.references.Reference.to_array`).
    effects : ndarray, (B, 4 + nx)
        Real-machine settings (:func:`effect_names`).
    """

    variant: NDArray[np.int64]
    params: NDArray[np.float64]
    plant: NDArray[np.float64]
    model: NDArray[np.float64]
    x0: NDArray[np.float64]
    seed: NDArray[np.uint64]
    ref: NDArray[np.float64]
    effects: NDArray[np.float64]


class BatchSettings(NamedTuple):
    """Settings shared by every episode of a batch.

    Attributes
    ----------
    dist : ndarray, (6,)
        Packed disturbance (:meth:`flexjoint.disturbances.Disturbance.to_array`).
    aux : ndarray
        The controller family's per-batch constants (e.g. fuzzy input domains).
    dt : float
        Integration step, s.
    spc : int
        Integration steps per control period.
    n_control : int
        Control steps per episode.
    integrator : int
        Index into :data:`INTEGRATORS`.
    limit : float
        Divergence threshold on ``|x_i|``.
    record : bool
        Whether to record trajectories.
    """

    dist: NDArray[np.float64]
    aux: NDArray[np.float64]
    dt: float
    spc: int
    n_control: int
    integrator: int
    limit: float
    record: bool


class EpisodeOutputs(NamedTuple):
    """Per-episode outputs, written in place.

    Attributes
    ----------
    cost : ndarray, (B,)
        ``J = Σ_n Σ_joints |e1(t_n)|`` (rad); ``+inf`` if diverged.
    diverged : ndarray of bool, (B,)
    n_control_done : ndarray of int64, (B,)
        Control steps started before the episode ended.
    n_states : ndarray of int64, (B,)
        Valid rows of the recorded states.
    final_state : ndarray, (B, nx)
        Last valid state.
    peak_torque : ndarray, (B,)
        ``max |u|`` of the applied torque over the control steps run (and the joints), N·m.
    effort : ndarray, (B,)
        ``∫ Σ_joints u² dt`` of the applied torque, N²·m²·s.
    energy : ndarray, (B,)
        ``∫ Σ_joints |u θ̇_m| dt``: absolute mechanical work of the motors, J.
    rec_x : ndarray, (B or 1, n_steps + 1, nx)
        States on the integration grid (``record``).
    rec_c : ndarray, (B or 1, n_control, n_columns)
        Per control step: reference and its rate per joint, ``e1`` per joint, applied and
        commanded torque per joint, then the law's signals (``record``).
    rec_d : ndarray, (B or 1, n_steps, nd)
        Disturbance of each integration step (``record``).
    """

    cost: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    n_control_done: NDArray[np.int64]
    n_states: NDArray[np.int64]
    final_state: NDArray[np.float64]
    peak_torque: NDArray[np.float64]
    effort: NDArray[np.float64]
    energy: NDArray[np.float64]
    rec_x: NDArray[np.float64]
    rec_c: NDArray[np.float64]
    rec_d: NDArray[np.float64]


# ------------------------------------------------------------------ single-link plant ops

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT, inline="always")
def _link_dims(p: NDArray[np.float64]) -> tuple[int, int, int]:  # pragma: no cover - compiled
    return 1, 4, 2


@numba.njit(**_JIT, inline="always")
def _link_work_size(p: NDArray[np.float64]) -> int:  # pragma: no cover - compiled
    return 0


def _link_step_py(
    x: tuple[float, float, float, float], u: NDArray[np.float64], d: tuple[float, float],
    p: NDArray[np.float64], dt: float, limit: float, work: NDArray[np.float64],
) -> tuple[tuple[float, float, float, float], bool]:  # pragma: no cover - compiled
    """One integration step of the single link (``_LINK_STEP`` is bound per integrator).

    Returns ``(new state, diverged)``; a diverged step returns the old state.
    """
    y1, y2, y3, y4 = _LINK_STEP(x[0], x[1], x[2], x[3], u[0], d[0], d[1], p, dt)
    # NaN fails every comparison, so "not (|x| <= limit)" catches NaN and inf too; "&" (not
    # "and") keeps it branch-free.
    if not ((abs(y1) <= limit) & (abs(y2) <= limit) & (abs(y3) <= limit) & (abs(y4) <= limit)):
        return x, True
    return (y1, y2, y3, y4), False


_LINK_STEPS = {
    name: numba.njit(**_JIT, inline="always")(rebind(_link_step_py, f"_link_step_{name}", _LINK_STEP=fn))
    for name, fn in (("euler", euler_step_link), ("rk4", rk4_step_link), ("exact", exact_step_link))
}


@numba.njit(**_JIT, inline="always")
def _link_init(x0: NDArray[np.float64]) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    return x0[0], x0[1], x0[2], x0[3]


@numba.njit(**_JIT, inline="always")
def _link_zero_d(nd: int) -> tuple[float, float]:  # pragma: no cover - compiled
    return 0.0, 0.0


@numba.njit(**_JIT, inline="always")
def _link_draw_uniform(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64,
    lo1: float, w1: float, lo2: float, w2: float, d: tuple[float, float],
) -> tuple[np.uint64, np.uint64, tuple[float, float]]:  # pragma: no cover - compiled
    sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
    sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
    return sh, sl, (lo1 + w1 * r1, lo2 + w2 * r2)


@numba.njit(**_JIT, inline="always")
def deterministic_disturbance(t: float, dist: NDArray[np.float64]) -> tuple[float, float]:  # pragma: no cover
    """``(d1, d2)`` at ``t`` of the deterministic models (step, sine, pulse), compiled."""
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


_deterministic_disturbance = deterministic_disturbance  # name used by the environment


@numba.njit(**_JIT, inline="always")
def _link_deterministic_d(
    t: float, dist: NDArray[np.float64], d: tuple[float, float]
) -> tuple[float, float]:  # pragma: no cover
    return deterministic_disturbance(t, dist)


#: The single-link plant (:mod:`flexjoint.plant`): parameters in ``PLANT_FIELDS`` order,
#: state ``x1 … x4``, disturbances ``(d1, d2)``.
SINGLE_LINK = PlantFamily(
    name="link", dims=_link_dims, init=_link_init, steps=_LINK_STEPS,
    zero_d=_link_zero_d, draw_uniform=_link_draw_uniform, deterministic_d=_link_deterministic_d,
    work_size=_link_work_size,
)


# --------------------------------------------------------------- array-plant disturbance ops

@numba.njit(**_JIT, inline="always")
def array_zero_d(nd: int) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Disturbance value of an array plant: ``nd`` zeros (link-side and motor-side per joint)."""
    return np.zeros(nd)


@numba.njit(**_JIT, inline="always")
def array_draw_uniform(
    sh: np.uint64, sl: np.uint64, ih: np.uint64, il: np.uint64,
    lo1: float, w1: float, lo2: float, w2: float, d: NDArray[np.float64],
) -> tuple[np.uint64, np.uint64, NDArray[np.float64]]:  # pragma: no cover - compiled
    """Uniform redraw of an array plant's ``d = [d_l (n), d_m (n)]``: joint by joint, link side first.

    For one joint this is the single link's order (``d1`` then ``d2``).
    """
    n = d.shape[0] // 2
    for j in range(n):
        sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
        sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
        d[j] = lo1 + w1 * r1
        d[n + j] = lo2 + w2 * r2
    return sh, sl, d


@numba.njit(**_JIT, inline="always")
def array_deterministic_d(
    t: float, dist: NDArray[np.float64], d: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover
    """Deterministic disturbance of an array plant: every joint gets the single link's ``(d1, d2)``."""
    d1, d2 = deterministic_disturbance(t, dist)
    n = d.shape[0] // 2
    for j in range(n):
        d[j] = d1
        d[n + j] = d2
    return d


# ----------------------------------------------------------------------- the episode loop

@numba.njit(**_JIT, inline="always")
def _row(i: int, n: int) -> int:  # pragma: no cover - compiled
    """Row of a per-episode input for episode ``i``: ``i``, or 0 for a shared row."""
    return i if n > 1 else 0


def _episode_py(i: int, inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs) -> None:  # pragma: no cover
    """Run episode ``i`` of a batch and store its outputs (the one episode-loop source)."""
    variant = inp.variant[_row(i, inp.variant.shape[0])]
    params = inp.params[_row(i, inp.params.shape[0])]
    p = inp.plant[_row(i, inp.plant.shape[0])]
    model = inp.model[_row(i, inp.model.shape[0])]
    x0 = inp.x0[_row(i, inp.x0.shape[0])]
    seed = inp.seed[_row(i, inp.seed.shape[0])]
    refs = inp.ref[_row(i, inp.ref.shape[0])]
    eff = inp.effects[_row(i, inp.effects.shape[0])]
    dist = cfg.dist
    aux = cfg.aux
    dt = cfg.dt
    spc = cfg.spc
    n_control = cfg.n_control
    limit = cfg.limit
    record = cfg.record
    r_i = i if record else 0
    rec_x = out.rec_x[r_i]
    rec_c = out.rec_c[r_i]
    rec_d = out.rec_d[r_i]

    nj, nx, nd = _P_DIMS(p)
    nu = nj
    x = _P_INIT(x0)
    xm = np.empty(nx)
    r = np.zeros((nj, 5))
    u_cmd = np.zeros(nu)
    u = np.zeros(nu)
    n_sig = rec_c.shape[1] - 3 * nj - 2 * nu
    sig = np.zeros(max(n_sig, 1))
    work = np.empty(_P_WORK(p))
    lwork = np.empty(_LAW_WORK * nj + _LAW_WORK_SQ * nj * nj + 1)

    # Real-machine settings (each stage is skipped when off).
    u_max = eff[0]
    slew = eff[1]
    quant = eff[2]
    delay = int(eff[3])
    saturate = u_max < math.inf
    slew_on = slew < math.inf
    quantize = quant > 0.0
    noisy = False
    for k in range(nx):
        noisy |= eff[_N_EFFECT_FIXED + k] != 0.0
    delay_buf = np.zeros(max(delay, 1) * nu)  # ring buffer of the last ``delay`` commands
    slot = 0
    u_prev = np.zeros(nu)
    speed = np.zeros(nu)

    # Disturbance stream, default_rng(seed); the noise stream, spawn key NOISE_KEY.
    kind = int(dist[0])
    uniform = kind == 1
    per_control = dist[3] != 0.0
    sh, sl, ih, il = pcg64_seed(seed if uniform else np.uint64(0))
    nh, nl, nih, nil = sh, sl, ih, il
    if noisy:
        nh, nl, nih, nil = pcg64_seed_key(seed, np.uint64(NOISE_KEY), True)
    a1, a2 = dist[1], dist[2]
    w1, w2 = a1 - (-a1), a2 - (-a2)
    tc = spc * dt
    d = _P_ZERO_D(nd)

    if record:
        for k in range(nx):
            rec_x[0, k] = x[k]
    cost = 0.0
    peak = 0.0
    effort = 0.0
    energy = 0.0
    j = 0
    for n in range(n_control):
        t = n * tc
        # 1. cost of the true state (the sample Σ_joints |e1| first, then into the sum)
        sample = 0.0
        for q in range(nj):
            r[q, 0], r[q, 1], r[q, 2], r[q, 3], r[q, 4] = reference_derivatives_row(t, refs, q)
            sample += abs(r[q, 0] - x[q])
        cost += sample
        # 2. measurement
        for k in range(nx):
            xm[k] = x[k]
        if noisy:
            for k in range(nx):
                nh, nl, z = normal(nh, nl, nih, nil)
                xm[k] += eff[_N_EFFECT_FIXED + k] * z
        if quantize:
            for q in range(nj):
                xm[q] = quant * math.floor(xm[q] / quant + 0.5)
                xm[2 * nj + q] = quant * math.floor(xm[2 * nj + q] / quant + 0.5)
        # 3. control
        _LAW(variant, xm, r, params, model, aux, lwork, u_cmd, sig)
        # 4. actuation: delay, saturation, slew rate
        for q in range(nu):
            v = u_cmd[q]
            if delay > 0:
                kb = slot * nu + q
                held = delay_buf[kb]
                delay_buf[kb] = v
                v = held
            if saturate:
                v = min(max(v, -u_max), u_max)
            if slew_on:
                v = min(max(v, u_prev[q] - slew * tc), u_prev[q] + slew * tc)
                u_prev[q] = v
            u[q] = v
            peak = max(peak, abs(v))
            effort += v * v * tc
        if delay > 0:
            slot = slot + 1 if slot + 1 < delay else 0
        if record:
            for q in range(nj):
                rec_c[n, q] = r[q, 0]
                rec_c[n, nj + q] = r[q, 1]
                rec_c[n, 2 * nj + q] = r[q, 0] - x[q]
            for q in range(nu):
                rec_c[n, 3 * nj + q] = u[q]
                rec_c[n, 3 * nj + nu + q] = u_cmd[q]
            for k in range(n_sig):
                rec_c[n, 3 * nj + 2 * nu + k] = sig[k]
        if uniform and per_control:
            sh, sl, d = _P_DRAW(sh, sl, ih, il, -a1, w1, -a2, w2, d)
        for q in range(nu):
            speed[q] = 0.0
        for _ in range(spc):
            if uniform:
                if not per_control:
                    sh, sl, d = _P_DRAW(sh, sl, ih, il, -a1, w1, -a2, w2, d)
            elif kind != 0:
                d = _P_DET(j * dt, dist, d)
            if record:
                for k in range(nd):
                    rec_d[j, k] = d[k]
            x, bad = _P_STEP(x, u, d, p, dt, limit, work)
            if bad:
                for q in range(nu):
                    energy += abs(u[q]) * speed[q] * dt
                _store(i, out, x, math.inf, True, n + 1, j + 1, peak, effort, energy)
                return
            for q in range(nu):
                speed[q] += abs(x[3 * nj + q])
            j += 1
            if record:
                for k in range(nx):
                    rec_x[j, k] = x[k]
        # |u θ̇_m| summed over the period's steps (u is held): the motors' absolute work
        for q in range(nu):
            energy += abs(u[q]) * speed[q] * dt
    _store(i, out, x, cost, False, n_control, j + 1, peak, effort, energy)


@numba.njit(**_JIT, inline="always")
def _store(
    i: int, out: EpisodeOutputs, x: Any, cost: float, diverged: bool,
    n_done: int, n_states: int, peak: float, effort: float, energy: float,
) -> None:  # pragma: no cover - compiled
    out.cost[i] = cost
    out.diverged[i] = diverged
    out.n_control_done[i] = n_done
    out.n_states[i] = n_states
    for k in range(out.final_state.shape[1]):
        out.final_state[i, k] = x[k]
    out.peak_torque[i] = peak
    out.effort[i] = effort
    out.energy[i] = energy


def _batch_py(inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs) -> None:  # pragma: no cover
    """Run every episode of ``out``'s batch on the calling thread (outputs in place)."""
    for b in range(out.cost.shape[0]):
        _EPISODE(np.int64(b), inp, cfg, out)


def _unbound(*args: Any) -> Any:  # pragma: no cover - replaced by compiled_kernel
    raise NotImplementedError("compiled_kernel binds the family building blocks")


_P_DIMS = _P_WORK = _P_INIT = _P_STEP = _P_ZERO_D = _P_DRAW = _P_DET = _LAW = _EPISODE = _LINK_STEP = _unbound
_LAW_WORK = 0
_LAW_WORK_SQ = 0

_SOURCES = ("kernel.py", "integrators.py", "families.py", "_rng.py", "references.py", "plant.py", "fuzzy.py",
            "fuzzy_it2.py",
            "controllers.py", "baselines.py", "rl/law.py", "arm/params.py", "arm/dynamics.py", "arm/control.py",
            "arm/kernel.py")


@lru_cache(maxsize=1)
def _source_digest() -> str:
    """Digest of the sources the compiled loop inlines (keys Numba's cache across edits)."""
    h = hashlib.sha1()
    here = Path(__file__).parent
    for name in _SOURCES:
        try:
            h.update((here / name).read_bytes())
        except OSError:
            h.update(name.encode())
    return h.hexdigest()[:10]


@cache
def compiled_kernel(plant: PlantFamily, law: ControllerFamily, integrator: str) -> Any:
    """The batch driver ``run(inp, cfg, out)`` compiled for one plant and controller family.

    Parameters
    ----------
    plant : PlantFamily
        The plant family (:data:`SINGLE_LINK`, or an array plant such as the n-link arm).
    law : ControllerFamily
        The controller family.
    integrator : {"euler", "rk4", "exact"}
        The integrator the loop is compiled against.

    Returns
    -------
    Numba dispatcher
        ``run(inp: EpisodeInputs, cfg: BatchSettings, out: EpisodeOutputs) -> None``: every
        episode of the batch on the calling thread, releasing the GIL (so threads can run
        chunks of a batch side by side).
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}")
    # Families that share a compiled law (every Python user law) share the compiled loop; a
    # cached loop is named after its (unique, registered) family, so cache entries never mix.
    name = law.name if law.cache else getattr(getattr(law.law, "py_func", law.law), "__name__", "law")
    return _compiled_kernel(plant, law.law, int(law.work_size), int(law.work_size_sq), bool(law.cache), name,
                            integrator)


@cache
def _compiled_kernel(
    plant: PlantFamily, law_fn: Any, work_size: int, work_size_sq: int, on_disk: bool, name: str, integrator: str,
) -> Any:
    key = f"{plant.name}_{name}_{integrator}".replace("-", "_").replace(":", "_")
    if on_disk:
        key += f"_{_source_digest()}"
    opts: dict[str, Any] = {"cache": on_disk, "nogil": True, "error_model": "numpy"}
    episode = numba.njit(**opts)(rebind(
        _episode_py, f"_episode_{key}",
        _P_DIMS=plant.dims, _P_WORK=plant.work_size, _P_INIT=plant.init,
        _P_STEP=plant.steps[integrator],
        _P_ZERO_D=plant.zero_d, _P_DRAW=plant.draw_uniform, _P_DET=plant.deterministic_d,
        _LAW=law_fn, _LAW_WORK=work_size, _LAW_WORK_SQ=work_size_sq, _store=_store, _row=_row,
    ))
    return numba.njit(**opts)(rebind(_batch_py, f"_batch_{key}", _EPISODE=episode))


# ------------------------------------------------------------------ per-step API (the env)

@numba.njit(cache=True, nogil=True, error_model="numpy")
def integrate(
    x: NDArray[np.float64], u: float, d: NDArray[np.float64], p: NDArray[np.float64],
    dt: float, integrator: int, limit: float,
) -> bool:  # pragma: no cover - compiled
    """Advance the single link's ``x`` in place over ``len(d)`` steps with torque ``u`` held.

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
        y1, y2, y3, y4 = step_any_link(x1, x2, x3, x4, u, d[j, 0], d[j, 1], p, dt, integrator)
        if not ((abs(y1) <= limit) & (abs(y2) <= limit) & (abs(y3) <= limit) & (abs(y4) <= limit)):
            x[0], x[1], x[2], x[3] = x1, x2, x3, x4
            return True
        x1, x2, x3, x4 = y1, y2, y3, y4
    x[0], x[1], x[2], x[3] = x1, x2, x3, x4
    return False


__all__ += ["EXACT", "array_deterministic_d", "array_draw_uniform", "array_zero_d", "deterministic_disturbance"]
