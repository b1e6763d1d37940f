"""Symbolic derivation of the arm's dynamics (SymPy Lagrangian).

:func:`lagrangian_model` builds, for a given number of links ``n``, the kinetic and
potential energies of the planar chain from the centre-of-mass positions, the mass
matrix ``D(q) = ∂²T/∂q̇²``, the Coriolis/centripetal matrix ``C(q, q̇)`` from the
Christoffel symbols of ``D``, and the gravity vector ``g(q) = ∂V/∂q``. It is independent
of the compiled :mod:`flexjoint.arm.dynamics` (which uses the absolute-angle form of
``docs/arm.md``); the tests compare the two at random states for ``n = 1, 2, 3``.

SymPy is imported lazily; each ``n`` is derived once and cached.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from .params import ARM_FIELDS, ArmParams

__all__ = ["ArmSymbolic", "gravity_jacobian_function", "lagrangian_model"]


@dataclass(frozen=True, eq=False)
class ArmSymbolic:
    """SymPy expressions of an ``n``-link arm's rigid-body part.

    Attributes
    ----------
    n : int
        Number of links.
    q, qdot : tuple of Symbol
        Joint angles ``q_1 … q_n`` and velocities.
    params : dict of str to tuple of Symbol
        Per-link symbols keyed by :data:`~flexjoint.arm.params.ARM_FIELDS` name
        (``m, l, lc, I`` enter the rigid-body terms; ``J, K, B`` the motor side).
    g : Symbol
        Gravity acceleration.
    T, V : Expr
        Link kinetic and gravitational potential energies.
    D : sympy.Matrix, shape (n, n)
        Mass matrix ``∂²T/∂q̇ ∂q̇``.
    christoffel : list of list of list of Expr
        ``c[i][j][k] = ½ (∂D_kj/∂q_i + ∂D_ki/∂q_j − ∂D_ij/∂q_k)``.
    C : sympy.Matrix, shape (n, n)
        ``C_kj = Σ_i c[i][j][k] q̇_i``.
    gvec : sympy.Matrix, shape (n, 1)
        ``∂V/∂q``.
    """

    n: int
    q: tuple[Any, ...]
    qdot: tuple[Any, ...]
    params: dict[str, tuple[Any, ...]]
    g: Any
    T: Any
    V: Any
    D: Any
    christoffel: list[list[list[Any]]]
    C: Any
    gvec: Any

    @property
    def args(self) -> tuple[Any, ...]:
        """Argument order of :meth:`functions`: ``q, q̇, g, m, l, lc, I``."""
        p = self.params
        return (*self.q, *self.qdot, self.g, *p["m"], *p["l"], *p["lc"], *p["I"])

    def functions(self) -> tuple[Callable[..., Any], Callable[..., Any], Callable[..., Any]]:
        """NumPy functions ``(D, C, g)`` of :attr:`args` (cached per ``n``)."""
        return _functions(self.n)

    def evaluate(
        self, q: ArrayLike, qdot: ArrayLike, params: ArmParams
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(D (n, n), C (n, n), g (n,))`` at ``(q, q̇)`` for ``params``."""
        if params.n != self.n:
            raise ParameterError(f"arm has {params.n} links, the model {self.n}")
        qv = np.asarray(q, dtype=np.float64).ravel()
        qd = np.asarray(qdot, dtype=np.float64).ravel()
        vals = (*qv, *qd, params.g, *params.m, *params.l, *params.lc, *params.I)
        fd, fc, fg = self.functions()
        return (np.array(fd(*vals), dtype=np.float64), np.array(fc(*vals), dtype=np.float64),
                np.array(fg(*vals), dtype=np.float64).ravel())


@lru_cache(maxsize=8)
def lagrangian_model(n: int) -> ArmSymbolic:
    """Derive ``D``, ``C`` (Christoffel) and ``g`` of the ``n``-link planar arm with SymPy.

    Link ``i``'s centre of mass is at ``Σ_{j<i} l_j (cos φ_j, sin φ_j) + lc_i (cos φ_i,
    sin φ_i)`` with ``φ_i = q_1 + … + q_i`` (``y`` up, joint 1 at the origin, ``q_1`` from
    the horizontal). ``T = Σ_i ½ m_i |ṗ_ci|² + ½ I_i φ̇_i²``, ``V = g Σ_i m_i y_ci``.

    Parameters
    ----------
    n : int
        Number of links (1 … 6: the symbolic cost grows like ``n⁴``).

    Returns
    -------
    ArmSymbolic
    """
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 6:
        raise ParameterError(f"lagrangian_model needs an integer n in 1..6, got {n!r}")
    import sympy as sp

    q = sp.symbols(f"q1:{n + 1}", real=True)
    qd = sp.symbols(f"qdot1:{n + 1}", real=True)
    params = {name: sp.symbols(f"{name}1:{n + 1}", positive=True) for name in ARM_FIELDS}
    g = sp.Symbol("g", nonnegative=True)
    m, l, lc, inertia = params["m"], params["l"], params["lc"], params["I"]
    phi = [sum(q[: i + 1]) for i in range(n)]
    phidot = [sum(qd[: i + 1]) for i in range(n)]
    kinetic = sp.Integer(0)
    potential = sp.Integer(0)
    qvec = sp.Matrix(q)
    qdvec = sp.Matrix(qd)
    for i in range(n):
        px = sum(l[j] * sp.cos(phi[j]) for j in range(i)) + lc[i] * sp.cos(phi[i])
        py = sum(l[j] * sp.sin(phi[j]) for j in range(i)) + lc[i] * sp.sin(phi[i])
        vel = sp.Matrix([px, py]).jacobian(qvec) * qdvec  # ṗ_ci = (∂p_ci/∂q) q̇
        kinetic += sp.Rational(1, 2) * m[i] * (vel.T * vel)[0, 0] + sp.Rational(1, 2) * inertia[i] * phidot[i] ** 2
        potential += g * m[i] * py
    kinetic = sp.expand(kinetic)
    dmat = sp.Matrix(n, n, lambda a, b: _simplify(sp, sp.diff(kinetic, qd[a], qd[b])))
    chris = [[[sp.Rational(1, 2) * (sp.diff(dmat[k, j], q[i]) + sp.diff(dmat[k, i], q[j]) - sp.diff(dmat[i, j], q[k]))
               for k in range(n)] for j in range(n)] for i in range(n)]
    cmat = sp.Matrix(n, n, lambda k, j: sum(chris[i][j][k] * qd[i] for i in range(n)))
    gvec = sp.Matrix([sp.diff(potential, qi) for qi in q])
    return ArmSymbolic(n=n, q=q, qdot=qd, params=params, g=g, T=kinetic, V=potential, D=dmat,
                       christoffel=chris, C=cmat, gvec=gvec)


def _simplify(sp: Any, expr: Any) -> Any:
    """Collapse ``sin a sin b + cos a cos b`` into ``cos(a − b)`` (fast; ``trigsimp`` is slow for n ≥ 3)."""
    from sympy.simplify.fu import TR8, TR10i

    return sp.expand(TR10i(sp.expand(sp.expand_trig(TR8(expr)))))


@lru_cache(maxsize=8)
def _functions(n: int) -> tuple[Callable[..., Any], Callable[..., Any], Callable[..., Any]]:
    import sympy as sp

    sm = lagrangian_model(n)
    args = sm.args
    return (sp.lambdify(args, sm.D.tolist(), modules="numpy"),
            sp.lambdify(args, sm.C.tolist(), modules="numpy"),
            sp.lambdify(args, sm.gvec.tolist(), modules="numpy"))


@lru_cache(maxsize=8)
def gravity_jacobian_function(n: int) -> Callable[..., Any]:
    """NumPy function of ``(q, g, m, l, lc)`` (flat arguments) returning ``∂g/∂q`` (n, n), N·m/rad.

    The Hessian of the potential ``V``, differentiated by SymPy (cached per ``n``).
    """
    import sympy as sp

    sm = lagrangian_model(n)
    p = sm.params
    jac = sm.gvec.jacobian(sp.Matrix(sm.q))
    return sp.lambdify((*sm.q, sm.g, *p["m"], *p["l"], *p["lc"]), jac.tolist(), modules="numpy")
