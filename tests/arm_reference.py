"""Plain-Python oracle of the n-link flexible-joint arm and its per-joint cascade.

Written again from the equations of docs/arm.md, without importing anything from
``flexjoint``: floats, lists and NumPy only. The rigid-body terms come from the recursive
Newton–Euler algorithm (a different route than the Lagrangian closed form compiled in
``flexjoint.arm.dynamics``): ``rnea(q, q̇, q̈, g) = D(q) q̈ + C(q, q̇) q̇ + g(q)``, the mass
matrix by columns ``rnea(q, 0, e_k, 0)``. The fuzzy regulators are typed again from the
rule tables. The sampled-data loop is the single link's: forward Euler ``dt = 5 ms``
updating every component from the old state, torque held over ``Tc = 50 ms`` (10 steps),
cost ``Σ_joints Σ_n |e1_i(t_n)|`` sampled before each control step (t = 0 included, 200
samples), divergence when any ``|x_i| > 1e6`` or non-finite (cost ``inf``).

``tests/test_arm.py`` checks the compiled pieces against this loop, ``tests/test_arm_kernel.py``
the batch kernel's arm episodes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

TERMS = ("NB", "NS", "ZE", "PS", "PB")
KP_TABLE_TEXT = """
NB NB NS NS ZE
NB NS NS ZE PS
NS NS ZE PS PS
NS ZE PS PS PB
ZE PS PS PB PB
"""
KD_TABLE_TEXT = """
PB PB PS PS ZE
PB PS PS ZE NS
PS PS ZE NS NS
PS ZE NS NS NB
ZE NS NS NB NB
"""
KP_TABLE = [[TERMS.index(w) for w in row.split()] for row in KP_TABLE_TEXT.strip().splitlines()]
KD_TABLE = [[TERMS.index(w) for w in row.split()] for row in KD_TABLE_TEXT.strip().splitlines()]
DOMAIN = (-math.pi, math.pi, -5.0, 5.0)
FLR1_VARIANTS = ("fuzzy-fuzzy", "fuzzy-pd")
FLR2_VARIANTS = ("fuzzy-fuzzy", "pd-fuzzy")


@dataclass(frozen=True)
class Arm:
    """Per-link parameter lists and gravity (the oracle's own container)."""

    m: Sequence[float]
    l: Sequence[float]
    lc: Sequence[float]
    I: Sequence[float]
    J: Sequence[float]
    K: Sequence[float]
    B: Sequence[float]
    g: float = 9.8

    @property
    def n(self) -> int:
        return len(self.m)


def cross(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[1] - a[1] * b[0]


def rnea(q: Sequence[float], qd: Sequence[float], qdd: Sequence[float], arm: Arm, g: float) -> list[float]:
    """Joint torques of the rigid chain (planar Newton–Euler), gravity ``g`` along −y."""
    n = arm.n
    phi = 0.0
    omega = 0.0
    alpha = 0.0
    acc_origin = [0.0, g]  # the base accelerates upward at g: gravity on every link
    frames = []
    for i in range(n):
        phi += q[i]
        omega += qd[i]
        alpha += qdd[i]
        axis = (math.cos(phi), math.sin(phi))
        rc = (arm.lc[i] * axis[0], arm.lc[i] * axis[1])
        re = (arm.l[i] * axis[0], arm.l[i] * axis[1])
        acc_c = [acc_origin[0] - alpha * rc[1] - omega**2 * rc[0], acc_origin[1] + alpha * rc[0] - omega**2 * rc[1]]
        frames.append((rc, re, acc_c, alpha))
        acc_origin = [acc_origin[0] - alpha * re[1] - omega**2 * re[0],
                      acc_origin[1] + alpha * re[0] - omega**2 * re[1]]
    tau = [0.0] * n
    f_next = (0.0, 0.0)
    n_next = 0.0
    for i in range(n - 1, -1, -1):
        rc, re, acc_c, alpha_i = frames[i]
        force = (arm.m[i] * acc_c[0], arm.m[i] * acc_c[1])
        moment = n_next + cross(re, f_next) + cross(rc, force) + arm.I[i] * alpha_i
        f_next = (f_next[0] + force[0], f_next[1] + force[1])
        n_next = moment
        tau[i] = moment
    return tau


def mass_matrix(q: Sequence[float], arm: Arm) -> np.ndarray:
    n = arm.n
    cols = []
    for k in range(n):
        e = [1.0 if j == k else 0.0 for j in range(n)]
        cols.append(rnea(q, [0.0] * n, e, arm, 0.0))
    return np.array(cols).T


def bias(q: Sequence[float], qd: Sequence[float], arm: Arm) -> list[float]:
    """``C(q, q̇) q̇ + g(q)``."""
    return rnea(q, qd, [0.0] * arm.n, arm, arm.g)


def rhs(x: Sequence[float], u: Sequence[float], d: Sequence[float], arm: Arm) -> list[float]:
    """Spong's reduced model: ``D q̈ + C q̇ + g + K (q − θ) = 0``, ``J θ̈ + B θ̇ − K (q − θ) = u``."""
    n = arm.n
    q, qd, th, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
    h = bias(q, qd, arm)
    spring = [arm.K[i] * (q[i] - th[i]) for i in range(n)]
    qdd = np.linalg.solve(mass_matrix(q, arm), [-(h[i] + spring[i]) for i in range(n)])
    thdd = [(spring[i] - arm.B[i] * thd[i] + u[i]) / arm.J[i] for i in range(n)]
    return [*qd, *(float(qdd[i]) + d[i] for i in range(n)), *thd, *(thdd[i] + d[n + i] for i in range(n))]


def grades(x: float, lo: float, hi: float) -> list[float]:
    x = min(max(x, lo), hi)
    step = (hi - lo) / 4.0
    return [max(0.0, 1.0 - abs(x - (lo + j * step)) / step) for j in range(5)]


def flr(e: float, de: float, kp: Sequence[float], kd: Sequence[float]) -> tuple[float, float]:
    ge = grades(e, DOMAIN[0], DOMAIN[1])
    gd = grades(de, DOMAIN[2], DOMAIN[3])
    wsum = out_p = out_d = 0.0
    for a in range(5):
        for b in range(5):
            w = ge[a] * gd[b]
            wsum += w
            out_p += w * (kp[0] + KP_TABLE[a][b] * (kp[1] - kp[0]) / 4.0)
            out_d += w * (kd[0] + KD_TABLE[a][b] * (kd[1] - kd[0]) / 4.0)
    return out_p / wsum, out_d / wsum


def cascade(
    name: str, x: Sequence[float], ref: Sequence[Sequence[float]], gains: Sequence[dict], model: Arm
) -> tuple[list[float], list[tuple[float, float, float, float, float]]]:
    """Per-joint cascade through the model: ``θ_d = q + K̂⁻¹(D̂ v + Ĉ q̇ + ĝ)``, ``u = PD2 + D̂ v + Ĉ q̇ + ĝ``.

    Returns the torques and per joint ``(θ_d, Δkp1, Δkd1, Δkp2, Δkd2)``.
    """
    n = model.n
    q, qd, th, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
    v = []
    adj1 = []
    for i in range(n):
        e1 = ref[i][0] - q[i]
        e2 = ref[i][1] - qd[i]
        dkp1, dkd1 = (0.0, 0.0)
        if name in FLR1_VARIANTS:
            dkp1, dkd1 = flr(e1, e2, gains[i]["flr1"]["kp"], gains[i]["flr1"]["kd"])
        v.append((gains[i]["kp1"] + dkp1) * e1 + (gains[i]["kd1"] + dkd1) * e2)
        adj1.append((dkp1, dkd1))
    tau = mass_matrix(q, model) @ np.array(v) + np.array(bias(q, qd, model))
    u = []
    sig = []
    for i in range(n):
        theta_d = q[i] + float(tau[i]) / model.K[i]
        e3 = theta_d - th[i]
        e4 = -thd[i]
        dkp2, dkd2 = (0.0, 0.0)
        if name in FLR2_VARIANTS:
            dkp2, dkd2 = flr(e3, e4, gains[i]["flr2"]["kp"], gains[i]["flr2"]["kd"])
        u.append((gains[i]["kp2"] + dkp2) * e3 + (gains[i]["kd2"] + dkd2) * e4 + float(tau[i]))
        sig.append((theta_d, adj1[i][0], adj1[i][1], dkp2, dkd2))
    return u, sig


@dataclass
class EpisodeResult:
    cost: float
    cost_per_joint: list[float]
    diverged: bool
    states: np.ndarray  # (S, 4n): x(0) and every accepted Euler state
    torques: np.ndarray  # (N, n) per control step
    signals: np.ndarray  # (N, n, 5) per control step: θ_d, Δkp1, Δkd1, Δkp2, Δkd2


def episode(
    name: str, gains: Sequence[dict], plant: Arm, x0: Sequence[float],
    reference: Callable[[float], Sequence[Sequence[float]]], d: np.ndarray | None = None,
    model: Arm | None = None, *, dt: float = 0.005, steps_per_control: int = 10, n_control: int = 200,
    limit: float = 1e6,
) -> EpisodeResult:
    """One episode of the sampled-data loop.

    ``reference(t)`` gives per joint ``(q_d, q̇_d)``; ``d[j]`` holds the ``2n`` disturbances
    of Euler step ``j``; ``model`` is the controller's model (the plant by default).
    """
    model = plant if model is None else model
    n = plant.n
    x = [float(v) for v in x0]
    states = [list(x)]
    torques = []
    signals = []
    cost = [0.0] * n
    j = 0
    for k in range(n_control):
        ref = reference(k * steps_per_control * dt)
        for i in range(n):
            cost[i] += abs(ref[i][0] - x[i])
        u, sig = cascade(name, x, ref, gains, model)
        torques.append(u)
        signals.append(sig)
        for _ in range(steps_per_control):
            dj = [0.0] * (2 * n) if d is None else [float(v) for v in d[j]]
            f = rhs(x, u, dj, plant)
            new = [x[i] + dt * f[i] for i in range(4 * n)]
            if not all(math.isfinite(v) and abs(v) <= limit for v in new):
                return EpisodeResult(math.inf, [math.inf] * n, True, np.array(states), np.array(torques),
                                     np.array(signals))
            x = new
            states.append(list(x))
            j += 1
    return EpisodeResult(sum(cost), cost, False, np.array(states), np.array(torques), np.array(signals))


def step_reference(target: Sequence[float]) -> Callable[[float], list[tuple[float, float]]]:
    """Each joint steps to ``target`` at t = 0 (velocity reference 0)."""
    return lambda t: [(float(v), 0.0) for v in target]


def energy(x: Sequence[float], arm: Arm) -> float:
    """``½ q̇ᵀ D q̇ + V + ½ θ̇ᵀ J θ̇ + ½ Σ K (q − θ)²`` with ``V`` from the centre-of-mass heights."""
    n = arm.n
    q, qd, th, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
    dm = mass_matrix(q, arm)
    kinetic = 0.5 * float(np.asarray(qd) @ dm @ np.asarray(qd)) + 0.5 * sum(arm.J[i] * thd[i] ** 2 for i in range(n))
    phi = 0.0
    y0 = 0.0
    pot = 0.0
    for i in range(n):
        phi += q[i]
        pot += arm.m[i] * arm.g * (y0 + arm.lc[i] * math.sin(phi))
        y0 += arm.l[i] * math.sin(phi)
    return kinetic + pot + 0.5 * sum(arm.K[i] * (q[i] - th[i]) ** 2 for i in range(n))
