"""Lyapunov LMIs for families of matrices, and their NumPy re-verification.

The generic layer under :mod:`flexjoint.analysis.certificate`: it knows matrices, not
controllers.

* :func:`common_lyapunov` — one quadratic Lyapunov function ``V(x) = xᵀ P x`` for a
  finite family of matrices (the vertices of a polytope), continuous time
  (``Aᵀ P + P A ≼ -2 α P``) or discrete time (``Mᵀ P M ≼ r² P``, an LMI in ``P`` for each
  given ``M``; equivalent to the Schur form ``[[r² P, Mᵀ P], [P M, P]] ≽ 0``), with the
  decay rate ``α`` maximized or the contraction ``r`` minimized by bisection.
* :func:`parameter_dependent_lyapunov` — one ``P_i`` per vertex with
  ``M_iᵀ P_j M_i ≼ r² P_i`` for every pair ``(i, j)``: the
  poly-quadratic Lyapunov function ``V(x, ξ) = xᵀ (Σ ξ_i P_i) x`` of a discrete
  polytopic system with arbitrarily time-varying weights ``ξ``.
* :func:`discrete_rates`, :func:`continuous_rates`, :func:`pair_rates` — what a
  given ``P`` proves, recomputed with NumPy eigenvalues (the solver's status is never
  trusted: every number reported comes from these).
* :func:`switching_lower_bound` — brute force over products of vertex matrices: a
  lower bound of the joint spectral radius, and a diverging switching sequence when
  it reaches 1.

CVXPY and a conic solver (Clarabel, or SCS) are optional: ``pip install
'flexjoint[certify]'``. They are imported on first use.

Each LMI problem is built once per family size as a disciplined parametrized
program (the vertex matrices and the level ``r²`` or ``α`` are CVXPY parameters), so
a bisection or a batch of families re-solves it without compiling it again. The
problem is normalized and always feasible: maximize ``t`` subject to
``P ≽ t I``, every LMI ``≽ t I`` and ``trace P = n``; a certificate exists at that level
exactly when ``t > 0``.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, ParameterError

__all__ = [
    "INSTALL_HINT",
    "SOLVERS",
    "LyapunovSolution",
    "common_lyapunov",
    "continuous_rates",
    "discrete_rates",
    "multilinear_weights",
    "necessary_condition",
    "pair_rates",
    "parameter_dependent_lyapunov",
    "solver_order",
    "switching_lower_bound",
]

#: How to install the optional solver stack.
INSTALL_HINT = "pip install 'flexjoint[certify]'"
#: Conic solvers flexjoint drives through CVXPY, in order of preference.
SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS")
#: Largest condition number accepted for a Lyapunov matrix ``P``.
MAX_CONDITION = 1e12


def _cvxpy() -> Any:
    try:
        import cvxpy
    except ImportError:
        raise ConfigError(
            "the stability certificate needs CVXPY with the Clarabel (or SCS) solver; "
            f"install them with: {INSTALL_HINT}"
        ) from None
    return cvxpy


@lru_cache(maxsize=1)
def _installed() -> frozenset[str]:
    """CVXPY's installed solvers (asked once: the answer costs milliseconds and does not change)."""
    return frozenset(_cvxpy().installed_solvers())


def solver_order(solver: str | None = None) -> tuple[str, ...]:
    """The conic solvers to try, in order (a failing solver falls back to the next).

    Parameters
    ----------
    solver : {"clarabel", "scs"}, optional
        Use only this solver. Default: Clarabel, then SCS, whichever are installed.

    Raises
    ------
    ConfigError
        CVXPY or the solver is not installed (the message names the extra to install),
        or ``solver`` is not one of :data:`SOLVERS`.
    """
    _cvxpy()
    installed = _installed()
    if solver is not None:
        name = str(solver).upper()
        if name not in SOLVERS:
            raise ConfigError(f"unknown solver {solver!r}; choose one of {', '.join(s.lower() for s in SOLVERS)}")
        if name not in installed:
            raise ConfigError(f"the conic solver {name.lower()} is not installed; install it with: {INSTALL_HINT}")
        return (name,)
    order = tuple(s for s in SOLVERS if s in installed)
    if not order:
        raise ConfigError(
            "the stability certificate needs the Clarabel (or SCS) conic solver, and CVXPY has neither; "
            f"install them with: {INSTALL_HINT}"
        )
    return order


def solver_label(name: str) -> str:
    """``"CLARABEL 0.11.1 (CVXPY 1.9.3)"``: the solver that produced a solution, with versions."""
    cp = _cvxpy()
    version = "?"
    try:
        from importlib.metadata import version as _version

        version = _version(name.lower())
    except Exception:  # a version string is informative only
        version = "?"
    return f"{name} {version} (CVXPY {cp.__version__})"


# --------------------------------------------------------------------------- NumPy verification


def _as_mats(mats: ArrayLike, name: str = "matrices") -> NDArray[np.float64]:
    m = np.asarray(mats, dtype=np.float64)
    if m.ndim == 2:
        m = m[None]
    if m.ndim != 3 or m.shape[1] != m.shape[2] or m.shape[0] < 1:
        raise ParameterError(f"{name} must have shape (V, n, n), got {np.shape(mats)}")
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"{name} must be finite")
    return m


def _factor(P: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Lower Cholesky factor ``L`` of ``P = L Lᵀ``, or None when ``P`` is not safely positive definite."""
    if not np.all(np.isfinite(P)):
        return None
    Ps = 0.5 * (P + P.T)
    w = np.linalg.eigvalsh(Ps)
    if w[0] <= 0 or w[-1] / w[0] > MAX_CONDITION:
        return None
    try:
        return np.asarray(np.linalg.cholesky(Ps), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None


def discrete_rates(P: ArrayLike, mats: ArrayLike) -> NDArray[np.float64]:
    """``‖M_v‖_P = max_x sqrt(xᵀ M_vᵀ P M_v x / xᵀ P x)`` for each matrix, from NumPy eigenvalues.

    With ``P = L Lᵀ``, ``‖M‖_P`` is the largest singular value of ``Lᵀ M L⁻ᵀ``, the square
    root of the largest eigenvalue (:func:`numpy.linalg.eigvalsh`) of its Gram matrix.
    ``inf`` for every matrix when ``P`` is not positive definite.
    """
    m = _as_mats(mats)
    L = _factor(np.asarray(P, dtype=np.float64))
    if L is None:
        return np.full(m.shape[0], np.inf)
    lt = L.T
    lti = np.linalg.inv(lt)
    mt = lt[None] @ m @ lti[None]
    gram = np.swapaxes(mt, -1, -2) @ mt
    return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[..., -1], 0.0))


def continuous_rates(P: ArrayLike, mats: ArrayLike) -> NDArray[np.float64]:
    """Decay rate ``α_v = -λ_max(P⁻¹ᐟ² (A_vᵀ P + P A_v) P⁻¹ᐟ²) / 2`` (1/s) for each matrix.

    ``V = xᵀ P x`` satisfies ``V' ≤ -2 α_v V`` along ``x' = A_v x``; ``-inf`` for every
    matrix when ``P`` is not positive definite. From :func:`numpy.linalg.eigvalsh`.
    """
    m = _as_mats(mats)
    L = _factor(np.asarray(P, dtype=np.float64))
    if L is None:
        return np.full(m.shape[0], -np.inf)
    lt = L.T
    lti = np.linalg.inv(lt)
    at = lt[None] @ m @ lti[None]
    sym = at + np.swapaxes(at, -1, -2)
    return -0.5 * np.linalg.eigvalsh(sym)[..., -1]


def pair_rates(Ps: ArrayLike, mats: ArrayLike) -> NDArray[np.float64]:
    """``r_ij = max_x sqrt(xᵀ M_iᵀ P_j M_i x / xᵀ P_i x)``: the contraction from vertex ``i`` to ``j``.

    Shape ``(V, V)``; ``inf`` where a ``P_i`` is not positive definite. From NumPy
    eigenvalues of ``L_i⁻¹ M_iᵀ P_j M_i L_i⁻ᵀ``.
    """
    m = _as_mats(mats)
    p = _as_mats(Ps, "Ps")
    if p.shape != m.shape:
        raise ParameterError(f"need one P per matrix: got {p.shape[0]} for {m.shape[0]}")
    out = np.full((m.shape[0], m.shape[0]), np.inf)
    for i in range(m.shape[0]):
        L = _factor(p[i])
        if L is None:
            continue
        li = np.linalg.inv(L)
        for j in range(m.shape[0]):
            if _factor(p[j]) is None:
                continue
            g = li @ m[i].T @ (0.5 * (p[j] + p[j].T)) @ m[i] @ li.T
            out[i, j] = math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (g + g.T))[-1]), 0.0))
    return out


def switching_lower_bound(mats: ArrayLike, max_length: int = 3) -> tuple[float, tuple[int, ...]]:
    """Brute-force lower bound of the joint spectral radius of a finite family.

    ``max over products Π = M_{i_k} ⋯ M_{i_1} of length k ≤ max_length of ρ(Π)^{1/k}``
    (every product, eigenvalues from :func:`numpy.linalg.eigvals`). No norm whatsoever
    (quadratic, parameter-dependent or other) can certify a contraction below it; when
    it is ``≥ 1``, repeating the returned switching sequence makes the state grow.

    Returns
    -------
    (bound, sequence) : (float, tuple of int)
        The bound and the indices ``(i_1, …, i_k)`` applied in that order.
    """
    m = _as_mats(mats)
    if isinstance(max_length, bool) or not isinstance(max_length, int) or not 1 <= max_length <= 8:
        raise ParameterError(f"max_length must be an integer in [1, 8], got {max_length!r}")
    nv = m.shape[0]
    if nv ** max_length > 2_000_000:
        raise ParameterError(f"{nv}^{max_length} products is too many; lower max_length")
    best, seq = -1.0, tuple[int, ...]((0,))
    prods = m.copy()
    index = np.arange(nv)[:, None]
    for k in range(1, max_length + 1):
        if k > 1:
            prods = (m[None, :, :, :] @ prods[:, None, :, :]).reshape(-1, m.shape[1], m.shape[2])
            index = np.concatenate([np.repeat(index, nv, axis=0), np.tile(np.arange(nv), index.shape[0])[:, None]],
                                   axis=1)
        rho = np.max(np.abs(np.linalg.eigvals(prods)), axis=-1) ** (1.0 / k)
        i = int(np.argmax(rho))
        if rho[i] > best * (1 + 1e-12):
            best, seq = float(rho[i]), tuple(int(v) for v in index[i])
    return best, seq


def necessary_condition(mats: ArrayLike, level: float = 1.0) -> bool:
    """A cheap test every discrete certificate at contraction ``level`` must pass.

    If a norm (a quadratic one, or the parameter-dependent function of
    :func:`parameter_dependent_lyapunov`, which certifies every weight sequence) proves
    ``‖x(n+1)‖ ≤ level ‖x(n)‖`` for the polytope of the vertices ``M_i``, then every
    product ``M_i M_j`` has spectral radius ``< level²`` and every midpoint
    ``(M_i + M_j)/2`` (a constant weight) spectral radius ``< level``. False rejects the
    family without solving an LMI; True decides nothing.
    """
    m = _as_mats(mats)
    lev = float(level)
    prod = (m[None, :] @ m[:, None]).reshape(-1, m.shape[1], m.shape[2])
    mid = (0.5 * (m[None, :] + m[:, None])).reshape(-1, m.shape[1], m.shape[2])
    return bool(np.max(np.abs(np.linalg.eigvals(prod))) < lev * lev
                and np.max(np.abs(np.linalg.eigvals(mid))) < lev)


# --------------------------------------------------------------------------- LMI problems


def _congruence(cp: Any, Q: Any, P: Any, n: int) -> Any:
    """``Mᵀ P M`` as ``reshape(Q vec(P))`` with the parameter ``Q = Mᵀ ⊗ Mᵀ`` (column-major vec).

    Written this way the product is a parameter times a variable, so the problem
    stays a disciplined parametrized program (``Mᵀ P M`` with ``M`` a parameter would not).
    """
    return cp.reshape(Q @ cp.vec(P, order="F"), (n, n), order="F")


def _congruence_values(mats: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    return [np.kron(m.T, m.T) for m in mats]


@lru_cache(maxsize=32)
def _common_problem(kind: str, nv: int, n: int) -> tuple[Any, Any, Any, list[Any], Any]:
    """The parametrized CVXPY problem of a common quadratic Lyapunov function (built once).

    Discrete: ``r² P - M_vᵀ P M_v ≽ t I`` at each vertex, an ``n × n`` LMI in ``P``
    (equivalent at the vertex to the Schur form ``[[r² P, M_vᵀ P], [P M_v, P]] ≽ 0``, which
    carries the result to the whole box, and four times cheaper to solve). The
    parameters are ``M_vᵀ ⊗ M_vᵀ`` (discrete) or ``F_v`` (continuous).
    """
    cp = _cvxpy()
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    level = cp.Parameter(nonneg=True) if kind == "discrete" else cp.Parameter()
    shape = (n * n, n * n) if kind == "discrete" else (n, n)
    mats = [cp.Parameter(shape) for _ in range(nv)]
    eye = np.eye(n)
    cons = [P >> t * eye, cp.trace(P) == n]
    for F in mats:
        lhs = level * P - _congruence(cp, F, P, n) if kind == "discrete" else -(F.T @ P + P @ F + 2 * level * P)
        cons.append(0.5 * (lhs + lhs.T) >> t * eye)
    prob = cp.Problem(cp.Maximize(t), cons)
    return prob, P, t, mats, level


@lru_cache(maxsize=8)
def _pd_problem(nv: int, n: int) -> tuple[Any, list[Any], Any, list[Any], Any]:
    """The parametrized problem of a parameter-dependent (poly-quadratic) Lyapunov function.

    ``r² P_i - M_iᵀ P_j M_i ≽ t I`` for every pair, with the parameters ``M_iᵀ ⊗ M_iᵀ``.
    """
    cp = _cvxpy()
    Ps = [cp.Variable((n, n), symmetric=True) for _ in range(nv)]
    t = cp.Variable()
    level = cp.Parameter(nonneg=True)
    mats = [cp.Parameter((n * n, n * n)) for _ in range(nv)]
    eye = np.eye(n)
    cons = [cp.sum([cp.trace(P) for P in Ps]) == n * nv]
    cons += [P >> t * eye for P in Ps]
    for i in range(nv):
        for j in range(nv):
            lhs = level * Ps[i] - _congruence(cp, mats[i], Ps[j], n)
            cons.append(0.5 * (lhs + lhs.T) >> t * eye)
    prob = cp.Problem(cp.Maximize(t), cons)
    return prob, Ps, t, mats, level


#: Solver settings: every solution is re-verified with NumPy, so moderate tolerances suffice.
_SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7},
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7},
}


def _run(prob: Any, solvers: tuple[str, ...]) -> str | None:
    """Solve with the first solver that returns a solution; its name, or None.

    A solver error, or no solution, falls back to the next solver. Status warnings
    ("solution may be inaccurate") are silenced: the caller verifies every solution.
    """
    cp = _cvxpy()
    for name in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                # warm_start=False: a fresh solver every time, so a result does not depend on what
                # was solved before in the process (same inputs, same numbers)
                prob.solve(solver=name, warm_start=False, **_SOLVER_OPTIONS.get(name, {}))
        except (cp.error.SolverError, ArithmeticError, ValueError, np.linalg.LinAlgError):
            continue
        if prob.status in ("optimal", "optimal_inaccurate"):
            return str(name)
    return None


def _scaling(mats: NDArray[np.float64], kind: str) -> NDArray[np.float64]:
    """``T`` with ``P0 = Tᵀ T`` the Lyapunov matrix of the family's mean (identity if unstable).

    The mean of the vertex matrices of a multi-affine family is its value at the box
    centre. Solving in the coordinates ``T x`` makes the LMI well conditioned (there
    ``P0`` is the identity); the certificate is mapped back, ``P = Tᵀ P̃ T``.
    """
    n = mats.shape[1]
    c = mats.mean(axis=0)
    try:
        if kind == "discrete":
            if np.max(np.abs(np.linalg.eigvals(c))) >= 1:
                return np.eye(n)
            p0 = scipy.linalg.solve_discrete_lyapunov(c.T, np.eye(n))
        else:
            if np.max(np.linalg.eigvals(c).real) >= 0:
                return np.eye(n)
            p0 = scipy.linalg.solve_continuous_lyapunov(c.T, -np.eye(n))
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(n)
    L = _factor(p0)
    if L is None:
        return np.eye(n)
    T = L.T / math.sqrt(float(np.trace(p0)) / n)
    return np.asarray(T)


def _normalized(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P`` symmetrized and scaled to smallest eigenvalue 1 (the certificate is scale-free)."""
    Ps = 0.5 * (P + P.T)
    w = np.linalg.eigvalsh(Ps)
    out = Ps / w[0] if w[0] > 0 else Ps
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class LyapunovSolution:
    """A Lyapunov matrix (or one per vertex) and what NumPy verifies it proves.

    Attributes
    ----------
    kind : {"continuous", "discrete"}
    P : ndarray, shape (n, n) or (V, n, n)
        The Lyapunov matrix, symmetric, scaled to smallest eigenvalue 1 (one per
        vertex for :func:`parameter_dependent_lyapunov`); None when the solver gave none.
    found : bool
        ``P`` is positive definite and proves a contraction ``rate < level``
        (discrete) or a decay rate ``rate > level`` (continuous), as recomputed with NumPy.
    rate : float
        Verified: the contraction per step ``r = max ‖M_v‖_P`` (discrete; pairs for the
        parameter-dependent function) or the decay rate ``α = min α_v`` (continuous,
        1/s). ``nan`` without ``P``.
    vertex_rates : ndarray
        Per vertex (shape (V,)) or per pair (shape (V, V), ``[i, j]``: from vertex ``i``
        to vertex ``j``).
    level : float
        The level asked for first (1 for a discrete certificate, 0 for a continuous one).
    bracket : (float, float)
        After the bisection: no certificate was found beyond ``bracket[0]`` (discrete:
        below it; continuous: above ``bracket[1]``); the rate lies in between.
    solver : str or None
        Name of the solver that produced ``P``.
    solves : int
        Conic problems solved.
    """

    kind: str
    P: NDArray[np.float64] | None
    found: bool
    rate: float
    vertex_rates: NDArray[np.float64]
    level: float
    bracket: tuple[float, float]
    solver: str | None
    solves: int


def _verify(kind: str, P: NDArray[np.float64], mats: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    if kind == "discrete":
        r = discrete_rates(P, mats)
        return float(np.max(r)), r
    a = continuous_rates(P, mats)
    return float(np.min(a)), a


def _better(kind: str, a: float, b: float) -> bool:
    """Whether rate ``a`` proves more than rate ``b``."""
    return a < b if kind == "discrete" else a > b


def common_lyapunov(
    mats: ArrayLike,
    kind: str = "discrete",
    *,
    level: float | None = None,
    optimize: bool = True,
    tol: float = 1e-4,
    solver: str | None = None,
    candidates: tuple[NDArray[np.float64], ...] = (),
) -> LyapunovSolution:
    """A common quadratic Lyapunov function for a family of matrices.

    Parameters
    ----------
    mats : array_like, shape (V, n, n)
        The vertex matrices: ``x(n+1) = M_v x(n)`` (discrete) or ``x' = A_v x``
        (continuous).
    kind : {"discrete", "continuous"}
    level : float, optional
        Discrete: the contraction to beat, ``max_v ‖M_v‖_P < level`` (default 1).
        Continuous: the decay rate to beat, ``min_v α_v > level`` (1/s, default 0).
    optimize : bool
        After a first certificate at ``level``, minimize the contraction (maximize the
        decay rate) by bisection, to ``tol`` (absolute on ``r``; relative to the
        best vertex decay rate for ``α``).
    tol : float
    solver : {"clarabel", "scs"}, optional
        See :func:`solver_order`.
    candidates : tuple of ndarray
        Matrices ``P`` to try first, with NumPy only (no solver call when one of them
        already proves ``level``); the Lyapunov matrix of the family's mean is always
        tried too.

    Returns
    -------
    LyapunovSolution
        Every rate in it is recomputed with NumPy from ``P``.
    """
    if kind not in ("discrete", "continuous"):
        raise ConfigError(f"kind must be 'discrete' or 'continuous', got {kind!r}")
    m = _as_mats(mats)
    nv, n = m.shape[0], m.shape[1]
    lev = float(level) if level is not None else (1.0 if kind == "discrete" else 0.0)
    if not math.isfinite(lev) or (kind == "discrete" and lev <= 0):
        raise ParameterError(f"level must be finite (and positive for a discrete family), got {level!r}")
    # The eigenvalues bound what any P can prove.
    eig = np.linalg.eigvals(m)
    if kind == "discrete":
        floor = float(np.max(np.abs(eig)))
        bracket = (floor, lev)
    else:
        ceiling = float(np.min(-np.max(eig.real, axis=-1)))
        bracket = (lev, ceiling)
    solves = 0
    used: str | None = None
    setup: list[Any] = []

    def attempt(x: float) -> tuple[bool, NDArray[np.float64] | None, float]:
        """Solve at level ``x``; (t > 0, P in the original coordinates, verified rate)."""
        nonlocal solves, used
        if not setup:
            order = solver_order(solver)
            prob, Pv, tv, params, levp = _common_problem(kind, nv, n)
            T = T0
            Ti = np.linalg.inv(T)
            scaled_m = T[None] @ m @ Ti[None]
            values = _congruence_values(scaled_m) if kind == "discrete" else list(scaled_m)
            setup.extend([order, prob, Pv, tv, params, levp, T, values])
        order, prob, Pv, tv, params, levp, T, scaled = setup
        # the problem is shared by every family of this size: set every parameter each time
        for prm, val in zip(params, scaled, strict=True):
            prm.value = val
        levp.value = x * x if kind == "discrete" else x
        solves += 1
        name = _run(prob, order)
        if name is None or Pv.value is None or tv.value is None:
            return False, None, math.nan
        P = T.T @ Pv.value @ T
        rate, _ = _verify(kind, P, m)
        ok = float(tv.value) > 0 and math.isfinite(rate)
        if ok:
            used = name
        return ok, P, rate

    best_p: NDArray[np.float64] | None = None
    best_rate = math.nan
    T0 = _scaling(m, kind)
    for cand in (*candidates, T0.T @ T0):
        rate, _ = _verify(kind, np.asarray(cand, dtype=np.float64), m)
        if _better(kind, rate, lev) and (best_p is None or _better(kind, rate, best_rate)):
            best_p, best_rate = np.asarray(cand, dtype=np.float64), rate
    impossible = (kind == "discrete" and bracket[0] >= lev) or (kind == "continuous" and bracket[1] <= lev)
    if best_p is None and not impossible:
        ok, P, rate = attempt(lev)
        if ok and P is not None and _better(kind, rate, lev):
            best_p, best_rate = P, rate
    if best_p is not None and optimize and not impossible:
        if kind == "discrete":
            lo, hi = bracket[0], best_rate
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                ok, P, rate = attempt(mid)
                if ok and P is not None and rate < hi:
                    best_p, best_rate, hi = P, rate, rate
                if not (ok and rate <= mid * (1 + 1e-7)):
                    lo = mid
            bracket = (lo, hi)
        else:
            lo, hi = best_rate, bracket[1]
            scale = max(abs(bracket[1]), 1e-9)
            while hi - lo > tol * scale:
                mid = 0.5 * (lo + hi)
                ok, P, rate = attempt(mid)
                if ok and P is not None and rate > lo:
                    best_p, best_rate, lo = P, rate, rate
                if not (ok and rate >= mid - 1e-7 * scale):
                    hi = mid
            bracket = (lo, hi)
    if best_p is None:
        return LyapunovSolution(kind=kind, P=None, found=False, rate=math.nan,
                                vertex_rates=np.full(nv, np.nan), level=lev, bracket=bracket,
                                solver=used, solves=solves)
    pn = _normalized(best_p)
    rate, per = _verify(kind, pn, m)
    per.setflags(write=False)
    return LyapunovSolution(kind=kind, P=pn, found=_better(kind, rate, lev), rate=rate, vertex_rates=per,
                            level=lev, bracket=bracket, solver=used, solves=solves)


def parameter_dependent_lyapunov(
    mats: ArrayLike,
    *,
    level: float = 1.0,
    optimize: bool = True,
    tol: float = 5e-4,
    solver: str | None = None,
    upper: float | None = None,
    lower: float | None = None,
    candidates: tuple[NDArray[np.float64], ...] = (),
) -> LyapunovSolution:
    """A parameter-dependent (poly-quadratic) Lyapunov function of a discrete polytopic family.

    Finds ``P_1 … P_V ≻ 0`` with ``M_iᵀ P_j M_i ≼ r² P_i`` for every pair of vertices
    ``(i, j)``; equivalently (Schur) ``[[r² P_i, M_iᵀ P_j], [P_j M_i, P_j]] ≽ 0``, which is
    affine in each ``P`` and in ``M_i``. Summing over ``j`` with the next weights and over ``i`` with
    the current ones shows that ``V(x, ξ) = xᵀ (Σ_i ξ_i P_i) x`` contracts by ``r`` per
    step along ``x(n+1) = (Σ_i ξ_i(n) M_i) x(n)`` for *any* sequence of weights
    ``ξ(n)`` in the simplex. Taking every ``P_i = P`` gives back the common quadratic
    function, so this test is never more conservative.

    Parameters
    ----------
    mats : array_like, shape (V, n, n)
    level : float
        Contraction to beat first (default 1).
    optimize : bool
        Then minimize ``r`` by bisection down to ``tol``.
    tol : float
    solver : str, optional
    upper : float, optional
        A contraction already proven (e.g. by the common function); the bisection
        starts below it.
    lower : float, optional
        A known lower bound of every provable contraction (e.g. from
        :func:`switching_lower_bound`); default the largest vertex spectral radius.
    candidates : tuple of ndarray
        Common matrices ``P`` (e.g. the quadratic certificate's) to start from: the
        result is never worse than ``P_i = P`` for every vertex.

    Returns
    -------
    LyapunovSolution
        ``P`` has shape (V, n, n); ``vertex_rates`` is the (V, V) matrix of
        :func:`pair_rates`; ``rate`` its maximum.
    """
    m = _as_mats(mats)
    nv, n = m.shape[0], m.shape[1]
    lev = float(level)
    floor = float(np.max(np.abs(np.linalg.eigvals(m))))
    if lower is not None:
        floor = max(floor, float(lower))
    bracket = (floor, lev)
    if floor >= lev:
        return LyapunovSolution(kind="discrete", P=None, found=False, rate=math.nan,
                                vertex_rates=np.full((nv, nv), np.nan), level=lev, bracket=bracket,
                                solver=None, solves=0)
    order = solver_order(solver)
    prob, Pvs, tv, params, levp = _pd_problem(nv, n)
    T = _scaling(m, "discrete")
    Ti = np.linalg.inv(T)
    for prm, val in zip(params, _congruence_values(T[None] @ m @ Ti[None]), strict=True):
        prm.value = val
    solves = 0
    used: str | None = None

    def attempt(x: float) -> tuple[bool, NDArray[np.float64] | None, float]:
        nonlocal solves, used
        levp.value = x * x
        solves += 1
        name = _run(prob, order)
        if name is None or tv.value is None or any(P.value is None for P in Pvs):
            return False, None, math.nan
        Ps = np.stack([T.T @ P.value @ T for P in Pvs])
        rate = float(np.max(pair_rates(Ps, m)))
        ok = float(tv.value) > 0 and math.isfinite(rate)
        if ok:
            used = name
        return ok, Ps, rate

    best: NDArray[np.float64] | None = None
    best_rate = math.nan
    for cand in candidates:
        stack = np.repeat(np.asarray(cand, dtype=np.float64)[None], nv, axis=0)
        r_c = float(np.max(pair_rates(stack, m)))
        if r_c < lev and (best is None or r_c < best_rate):
            best, best_rate = stack, r_c
    start = lev if upper is None else min(lev, float(upper))
    if best is not None:
        start = min(start, best_rate)
    ok, Ps, rate = attempt(start)
    if ok and Ps is not None and rate < lev and (best is None or rate < best_rate):
        best, best_rate = Ps, rate
    if best is not None and optimize:
        lo, hi = floor, best_rate
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            ok, Ps, rate = attempt(mid)
            if ok and Ps is not None and rate < hi:
                best, best_rate, hi = Ps, rate, rate
            if not (ok and rate <= mid * (1 + 1e-7)):
                lo = mid
        bracket = (lo, hi)
    if best is None:
        return LyapunovSolution(kind="discrete", P=None, found=False, rate=math.nan,
                                vertex_rates=np.full((nv, nv), np.nan), level=lev, bracket=bracket,
                                solver=used, solves=solves)
    w = min(float(np.linalg.eigvalsh(0.5 * (P + P.T))[0]) for P in best)
    Pn = np.stack([0.5 * (P + P.T) / w for P in best])
    Pn.setflags(write=False)
    pr = pair_rates(Pn, m)
    pr.setflags(write=False)
    rate = float(np.max(pr))
    return LyapunovSolution(kind="discrete", P=Pn, found=rate < lev, rate=rate, vertex_rates=pr, level=lev,
                            bracket=bracket, solver=used, solves=solves)


def multilinear_weights(u: ArrayLike) -> NDArray[np.float64]:
    """Weights of the ``2^d`` box vertices at normalized coordinates ``u ∈ [0, 1]^d``.

    ``w_v(u) = Π_i (u_i if v_i = 1 else 1 - u_i)``, vertices in :func:`itertools.product`
    order of ``(0, 1)`` per axis. They are non-negative and sum to one, and
    ``Σ_v w_v(u) F(v) = F(u)`` for every multi-affine ``F``: a multi-affine function
    on a box is a convex combination of its vertex values.
    """
    uu = np.asarray(u, dtype=np.float64)
    d = uu.shape[-1]
    out = np.ones((*uu.shape[:-1], 2**d))
    for k, bits in enumerate(itertools.product((0, 1), repeat=d)):
        for i, b in enumerate(bits):
            out[..., k] *= uu[..., i] if b else 1.0 - uu[..., i]
    return out
