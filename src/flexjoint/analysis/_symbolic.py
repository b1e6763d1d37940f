"""The symbolic model (SymPy): the analysis' one source of derivatives.

The plant of docs/method.md §1 and the control laws of §4.1–§4.2 are written here once,
symbolically. Every Jacobian, transfer function and error-dynamics matrix of
:mod:`flexjoint.analysis` is obtained from these expressions by SymPy
differentiation or linear algebra, then turned into NumPy functions with
:func:`sympy.lambdify`. The tests check the expressions against the compiled
:func:`flexjoint.plant.plant_rhs` and :func:`flexjoint.controllers.control_law` at
random points, so the two sources cannot drift apart.

SymPy is imported lazily and every derived object is cached: the first call costs
a fraction of a second, later calls nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SymbolicModel",
    "closed_loop_tf_coeffs",
    "equilibrium_jacobian_functions",
    "error_jacobians",
    "symbolic_model",
]


@dataclass(frozen=True)
class SymbolicModel:
    """SymPy symbols and expressions of the plant and the control laws.

    Attributes
    ----------
    x : tuple of Symbol
        ``(x1, x2, x3, x4)``.
    u, d1, d2 : Symbol
        Torque (N·m) and disturbances (rad/s²).
    params : tuple of Symbol
        ``(g, m, l, I_l, I_m, k, mu)`` in :data:`flexjoint.plant.PLANT_FIELDS` order.
    x1d, x1d_dot : Symbol
        Reference and its derivative.
    gains : tuple of Symbol
        ``(kp1, kd1, kp2, kd2)`` (the gains *in use*; for a fuzzy variant the
        adjusted gains).
    single : tuple of Symbol
        ``(kp, kd)`` of the single PD.
    x1e : Symbol
        Equilibrium link angle.
    f : sympy.Matrix
        Plant right-hand side, shape (4, 1).
    u_cascade, x3d, u1 : Expr
        Cascaded-PD torque, motor-angle reference and virtual control ``uPD1``.
    u_single : Expr
        Single-PD torque.
    """

    x: tuple[Any, Any, Any, Any]
    u: Any
    d1: Any
    d2: Any
    params: tuple[Any, ...]
    x1d: Any
    x1d_dot: Any
    gains: tuple[Any, Any, Any, Any]
    single: tuple[Any, Any]
    x1e: Any
    f: Any
    u_cascade: Any
    x3d: Any
    u1: Any
    u_single: Any

    def law(self, single: bool) -> Any:
        """The torque expression of the single PD or of the cascaded PD."""
        return self.u_single if single else self.u_cascade

    def law_gains(self, single: bool) -> tuple[Any, ...]:
        """The gain symbols of that law."""
        return self.single if single else self.gains

    def equilibrium_subs(self) -> dict[Any, Any]:
        """Substitution ``x -> x_eq(x1e)``, ``x1d_dot -> 0`` (x3 balances gravity)."""
        g, m, l, _il, _im, k, _mu = self.params
        x1, x2, x3, x4 = self.x
        import sympy as sp

        return {
            x1: self.x1e, x2: 0, x3: self.x1e + m * g * l * sp.cos(self.x1e) / k, x4: 0,
            self.x1d_dot: 0, self.d1: 0, self.d2: 0,
        }


@lru_cache(maxsize=1)
def symbolic_model() -> SymbolicModel:
    """Build (once) the symbolic plant and control laws of docs/method.md §1, §4.1, §4.2."""
    import sympy as sp

    x1, x2, x3, x4 = sp.symbols("x1 x2 x3 x4", real=True)
    u, d1, d2 = sp.symbols("u d1 d2", real=True)
    g, mu = sp.symbols("g mu", nonnegative=True)
    m, l, il, im, k = sp.symbols("m l I_l I_m k", positive=True)
    x1d, x1d_dot, x1e = sp.symbols("x1d x1d_dot x1e", real=True)
    kp1, kd1, kp2, kd2, kp, kd = sp.symbols("kp1 kd1 kp2 kd2 kp kd", real=True)

    # docs/method.md §1
    f = sp.Matrix([
        x2,
        -(m * g * l / il) * sp.cos(x1) - (k / il) * (x1 - x3) + d1,
        x4,
        (k / im) * (x1 - x3) - (mu / im) * x4 + u / im + d2,
    ])
    # docs/method.md §4.2
    e1 = x1d - x1
    e2 = x1d_dot - x2
    u1 = kp1 * e1 + kd1 * e2
    x3d = u1 * il / k + x1 + m * g * l * sp.cos(x1) / k
    e3 = x3d - x3
    e4 = -x4
    u_cascade = kp2 * e3 + kd2 * e4 + u1 * il + m * g * l * sp.cos(x1)
    # docs/method.md §4.1
    u_single = kp * e1 + kd * e2
    return SymbolicModel(
        x=(x1, x2, x3, x4), u=u, d1=d1, d2=d2, params=(g, m, l, il, im, k, mu),
        x1d=x1d, x1d_dot=x1d_dot, gains=(kp1, kd1, kp2, kd2), single=(kp, kd), x1e=x1e,
        f=f, u_cascade=u_cascade, x3d=x3d, u1=u1, u_single=u_single,
    )


def _vector_function(
    exprs: Sequence[Any], args: Sequence[Any]
) -> Callable[..., NDArray[np.float64]]:
    """Lambdify expressions into one broadcasting NumPy function.

    The returned function evaluates every expression on broadcast arrays and
    stacks the results along a new last axis (constant entries are broadcast too).
    """
    import sympy as sp

    fns = [sp.lambdify(args, e, modules="numpy") for e in exprs]

    def evaluate(*values: ArrayLike) -> NDArray[np.float64]:
        arrays = [np.asarray(v, dtype=np.float64) for v in values]
        shape = np.broadcast_shapes(*(a.shape for a in arrays)) if arrays else ()
        out = np.empty((*shape, len(fns)))
        for i, fn in enumerate(fns):
            out[..., i] = np.broadcast_to(np.asarray(fn(*arrays), dtype=np.float64), shape)
        return out

    return evaluate


@dataclass(frozen=True)
class EquilibriumFunctions:
    """NumPy functions of the exact Jacobians at the equilibrium.

    Attributes
    ----------
    A : callable
        ``A(x1e, *plant7) -> (..., 16)``: ``∂f/∂x`` row-major at ``x_eq(x1e)``.
    B : callable
        ``B(x1e, *plant7) -> (..., 4)``: ``∂f/∂u``.
    K_cascade : callable
        ``K(x1e, kp1, kd1, kp2, kd2, *plant7) -> (..., 4)``: ``∂u/∂x`` of the
        cascaded law at ``x_eq(x1e)`` with ``x1d = x1e``, ``x1d' = 0``.
    K_single : callable
        ``K(x1e, kp, kd, *plant7) -> (..., 4)`` for the single PD.
    plant_rhs : callable
        ``f(x1, x2, x3, x4, u, d1, d2, *plant7) -> (..., 4)`` (for tests).
    u_cascade, u_single : callable
        The torque laws ``(x1..x4, x1d, x1d_dot, gains..., *plant7) -> (..., 1)`` (for tests).
    """

    A: Callable[..., NDArray[np.float64]]
    B: Callable[..., NDArray[np.float64]]
    K_cascade: Callable[..., NDArray[np.float64]]
    K_single: Callable[..., NDArray[np.float64]]
    plant_rhs: Callable[..., NDArray[np.float64]]
    u_cascade: Callable[..., NDArray[np.float64]]
    u_single: Callable[..., NDArray[np.float64]]


@lru_cache(maxsize=1)
def equilibrium_jacobian_functions() -> EquilibriumFunctions:
    """Differentiate the symbolic model at the equilibrium and lambdify (cached).

    The equilibrium is ``x_eq(x1e) = (x1e, 0, x1e + m g l cos(x1e) / k, 0)``; at it
    the spring torque balances gravity. ``A`` and ``B`` are exact Jacobians of the
    plant there; ``K`` is the exact gradient of the control law with respect to
    the state at ``x1d = x1e``, ``x1d' = 0`` (the law is affine in ``x1d``, so ``K``
    does not depend on the reference).
    """
    sm = symbolic_model()
    x = sm.x
    sub = sm.equilibrium_subs()
    jac_a = sm.f.jacobian(list(x)).subs(sub)
    jac_b = sm.f.diff(sm.u).subs(sub)
    k_cas = [sm.u_cascade.diff(v).subs(sub).subs(sm.x1d, sm.x1e) for v in x]
    k_sin = [sm.u_single.diff(v).subs(sub).subs(sm.x1d, sm.x1e) for v in x]
    p = sm.params
    return EquilibriumFunctions(
        A=_vector_function(list(jac_a), (sm.x1e, *p)),
        B=_vector_function(list(jac_b), (sm.x1e, *p)),
        K_cascade=_vector_function(k_cas, (sm.x1e, *sm.gains, *p)),
        K_single=_vector_function(k_sin, (sm.x1e, *sm.single, *p)),
        plant_rhs=_vector_function(list(sm.f), (*x, sm.u, sm.d1, sm.d2, *p)),
        u_cascade=_vector_function([sm.u_cascade], (*x, sm.x1d, sm.x1d_dot, *sm.gains, *p)),
        u_single=_vector_function([sm.u_single], (*x, sm.x1d, sm.x1d_dot, *sm.single, *p)),
    )


@lru_cache(maxsize=2)
def closed_loop_tf_coeffs(single: bool) -> tuple[tuple[Any, ...], tuple[Any, ...], tuple[Any, ...]]:
    """Symbolic closed-loop transfer function ``X1/X1d`` of the linear nominal model.

    Derivation (cached): set ``g = 0`` and ``d = 0`` in the plant and the law; both
    are then linear, ``x' = A x + B u`` and ``u = K x + k_r x1d + k_v x1d'``. With
    ``L{x1d'} = s X1d`` (zero initial conditions) the closed loop is
    ``(s I - A - B K) X = B (k_r + k_v s) X1d``, solved for ``X1`` by Gaussian
    elimination and cancelled to a ratio of polynomials in ``s``.

    Parameters
    ----------
    single : bool
        Single PD (§4.1) instead of the cascaded PD (§4.2).

    Returns
    -------
    (num, den, num_step) : tuple of tuple of Expr
        Polynomial coefficients in ``s``, highest power first, as SymPy expressions
        in the plant and gain symbols. ``num`` is the transfer function of the law
        as written (``e2 = x1d' - x2``); ``num_step`` is the numerator when the
        reference derivative is not fed (``x1d' ≡ 0``, as for the simulator's step
        reference); the denominator is the same.
    """
    import sympy as sp

    sm = symbolic_model()
    s = sp.Symbol("s")
    zero_g = {sm.params[0]: 0, sm.d1: 0, sm.d2: 0}
    f = sm.f.subs(zero_g)
    law = sm.law(single).subs(zero_g)
    x = list(sm.x)
    a = f.jacobian(x)
    b = f.diff(sm.u)
    k = sp.Matrix([[law.diff(v) for v in x]])
    k_r = law.diff(sm.x1d)
    k_v = law.diff(sm.x1d_dot)
    # both are linear: check nothing was lost
    residual = sp.expand(law - (k * sp.Matrix(x))[0] - k_r * sm.x1d - k_v * sm.x1d_dot)
    if residual != 0:  # pragma: no cover - structural guarantee
        raise RuntimeError("control law is not linear at g = 0")
    sys_m = s * sp.eye(4) - a - b * k
    out = []
    for fed in (True, False):
        rhs = b * (k_r + (k_v * s if fed else 0))
        sol = sys_m.LUsolve(rhs)
        num, den = sp.fraction(sp.cancel(sp.together(sol[0])))
        out.append((sp.Poly(num, s), sp.Poly(den, s)))
    (num_a, den_a), (num_b, den_b) = out
    # normalize: monic denominator
    lead_a = den_a.LC()
    lead_b = den_b.LC()
    num_c = tuple(sp.factor(sp.cancel(c / lead_a)) for c in num_a.all_coeffs())
    den_c = tuple(sp.factor(sp.cancel(c / lead_a)) for c in den_a.all_coeffs())
    num_s = tuple(sp.factor(sp.cancel(c / lead_b)) for c in num_b.all_coeffs())
    den_s = tuple(sp.factor(sp.cancel(c / lead_b)) for c in den_b.all_coeffs())
    if len(den_s) != len(den_c) or any(
        sp.cancel(p - q) != 0 for p, q in zip(den_s, den_c, strict=True)
    ):  # pragma: no cover - structural guarantee
        raise RuntimeError("step and full transfer functions have different denominators")
    return num_c, den_c, num_s


@lru_cache(maxsize=1)
def error_jacobians() -> tuple[Any, Any, Any]:
    """Error-dynamics Jacobians of the cascaded PD, symbolic (cached).

    Error coordinates ``e = (e1, e2, e3, e4)`` with ``e1 = x1d - x1``,
    ``e2 = x1d' - x2``, ``e3 = x3d(x1, x2) - x3``, ``e4 = -x4`` (a change of
    coordinates of the state for a constant set point). The plant and the law are
    rewritten in ``e`` by substituting ``x1 = x1d - e1``, ``x2 = x1d' - e2``,
    ``x3 = x3d - e3``, ``x4 = -e4``; then

    * ``e1' = e2``, ``e2' = -x2'`` (``x1d'' = 0``), ``e4' = -x4'`` exactly;
    * the paper takes ``e3' = e4`` (it sets ``x3d' = 0``);
    * the truth is ``e3' = x3d' + e4`` with ``x3d' = ∂x3d/∂x1 x2 + ∂x3d/∂x2 x2'``.

    Returns
    -------
    (J_paper, J_true, x3d_dot_row) : sympy.Matrix
        4×4 Jacobians at ``e = 0`` (set point ``x1e``, ``x1d' = 0``) and the row of
        ``∂x3d'/∂e`` the paper drops.
    """
    import sympy as sp

    sm = symbolic_model()
    x1, x2, x3, x4 = sm.x
    e = sp.symbols("e1 e2 e3 e4", real=True)
    x3d_of = sm.x3d  # depends on x1, x2 (and the reference)
    to_x = {x1: sm.x1d - e[0], x2: sm.x1d_dot - e[1]}
    x3_sub = x3d_of.subs(to_x) - e[2]
    sub_all = {**to_x, x3: x3_sub, x4: -e[3], sm.d1: 0, sm.d2: 0}
    f_with_u = sm.f.subs(sm.u, sm.u_cascade)
    fx = [sp.expand(fi.subs(sub_all, simultaneous=True)) for fi in f_with_u]
    x3d_dot = sm.x3d.diff(x1) * f_with_u[0] + sm.x3d.diff(x2) * f_with_u[1]
    x3d_dot_e = x3d_dot.subs(sub_all, simultaneous=True)
    e_dot_common = [sm.x1d_dot - fx[0], -fx[1], None, -fx[3]]
    paper = [*e_dot_common[:2], e[3], e_dot_common[3]]
    true = [*e_dot_common[:2], x3d_dot_e + e[3], e_dot_common[3]]
    at = {e[0]: 0, e[1]: 0, e[2]: 0, e[3]: 0}
    final = {sm.x1d: sm.x1e, sm.x1d_dot: 0}

    def jac(rows: list[Any]) -> Any:
        mat = sp.Matrix(rows).jacobian(list(e)).subs(at).subs(final)
        return mat.applyfunc(lambda v: sp.factor(sp.cancel(v)))

    row = sp.Matrix([x3d_dot_e]).jacobian(list(e)).subs(at).subs(final)
    row = row.applyfunc(lambda v: sp.factor(sp.cancel(v)))
    return jac(paper), jac(true), row
