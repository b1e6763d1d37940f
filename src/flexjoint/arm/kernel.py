"""The n-link arm in the batch kernel: its plant family and its controller family.

The kernel (:mod:`flexjoint.kernel`) has one episode loop, compiled per ``(plant family,
controller family, integrator)``. The arm enters it as a compile-time specialization on the
number of links: :func:`arm_plant_family` and :func:`arm_controller_family` return, for
``n = 1``, ``n = 2`` and any other ``n``, families whose building blocks are bound at
compile time (:func:`flexjoint.integrators.rebind`), so no branch on ``n`` is left in the
loop (a runtime branch on ``n`` in front of the dynamics costs more than the two-link
dynamics themselves).

* **Plant family** (``arm1``, ``arm2``, ``armn``): state ``[q, q̇, θ, θ̇]`` (``4n``),
  disturbance ``[d_l, d_m]`` (``2n``; uniform redraws joint by joint, link side first, the
  single link's order for ``n = 1``), packed parameters :meth:`ArmParams.to_array`; the three
  integrators from the right-hand side :func:`~flexjoint.arm.dynamics.arm_rhs_1` /
  ``_2`` / ``_n`` through :func:`flexjoint.integrators.array_plant_steps`.
* **Controller family** (``arm-cascade-1``, ``-2``, ``-n``): the paper's cascade on every
  joint (:func:`~flexjoint.arm.control.arm_cascade_law_1` / ``_2`` / ``_n``, compiled here
  as inline copies of the one source of the cascade), controllers
  :data:`flexjoint.controllers.CONTROLLERS` (``single-pd`` is not defined for the arm and
  refused by the front end), packed gains ``n`` blocks of
  :data:`~flexjoint.arm.control.JOINT_GAIN_FIELDS`, signals
  :data:`~flexjoint.arm.control.ARM_SIGNALS` per joint, per-batch constants the FLR input
  domains. These families are not registered by controller name (the names belong to the
  single link's :data:`flexjoint.controllers.CASCADE`): the front end picks them from the
  plant (:func:`flexjoint.simulate.simulate_batch` with an :class:`ArmParams` plant).

For ``n = 1`` the arm's episode is the single link's, operation for operation
(``tests/test_arm_kernel.py`` checks it bit for bit).

:func:`arm_integrate_for` is the per-step API of the Gymnasium environment: the very step
functions of the kernel, over the Euler steps of one control period.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ..controllers import CONTROLLERS, _flr_inline
from ..families import ControllerFamily, PlantFamily
from ..integrators import ARRAY_STEP_WORK, INTEGRATORS, array_init, array_plant_steps, rebind
from ..kernel import array_deterministic_d, array_draw_uniform, array_zero_d
from .control import ARM_SIGNALS, JOINT_GAIN_FIELDS, _cascade_law
from .dynamics import (
    ARM_WORK_LAYOUT,
    arm_model_terms_1,
    arm_model_terms_2,
    arm_model_terms_n,
    arm_rhs_1,
    arm_rhs_2,
    arm_rhs_n,
)

__all__ = [
    "ARM_FAMILY_SIZES",
    "arm_controller_family",
    "arm_family_key",
    "arm_integrate_for",
    "arm_plant_family",
]

_JIT: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}
#: The link counts with their own compiled families; every other ``n`` shares the general one.
ARM_FAMILY_SIZES: tuple[int, ...] = (1, 2)
#: Scratch blocks of ``n`` doubles after the ``n × n`` matrix in the arm's work vector.
_BLOCKS = len(ARM_WORK_LAYOUT) - 1
_N_SIG = len(ARM_SIGNALS)


def arm_family_key(n: int) -> str:
    """The family suffix of an ``n``-link arm: ``"1"``, ``"2"`` or ``"n"`` (any other ``n``)."""
    return str(n) if n in ARM_FAMILY_SIZES else "n"


# ------------------------------------------------------------------------- plant family

def _dims_fixed_py(p: NDArray[np.float64]) -> tuple[int, int, int]:  # pragma: no cover - compiled
    return _N, 4 * _N, 2 * _N


def _dims_any_py(p: NDArray[np.float64]) -> tuple[int, int, int]:  # pragma: no cover - compiled
    n = int(p[0])
    return n, 4 * n, 2 * n


def _work_fixed_py(p: NDArray[np.float64]) -> int:  # pragma: no cover - compiled
    return ARRAY_STEP_WORK * 4 * _N + _N * _N + _BLOCKS * _N


def _work_any_py(p: NDArray[np.float64]) -> int:  # pragma: no cover - compiled
    n = int(p[0])
    return ARRAY_STEP_WORK * 4 * n + n * n + _BLOCKS * n


_N = 0
_RHS: dict[str, Any] = {"1": arm_rhs_1, "2": arm_rhs_2, "n": arm_rhs_n}
_TERMS: dict[str, Any] = {"1": arm_model_terms_1, "2": arm_model_terms_2, "n": arm_model_terms_n}


def _compiled(func: Any, name: str, **bindings: Any) -> Any:
    return numba.njit(**_JIT, inline="always")(rebind(func, name, **bindings))


@cache
def _plant_family(key: str) -> PlantFamily:
    if key == "n":
        dims = _compiled(_dims_any_py, "_arm_dims_n")
        work = _compiled(_work_any_py, "_arm_work_n")
    else:
        dims = _compiled(_dims_fixed_py, f"_arm_dims_{key}", _N=int(key))
        work = _compiled(_work_fixed_py, f"_arm_work_{key}", _N=int(key))
    return PlantFamily(
        name=f"arm{key}", dims=dims, init=array_init, steps=array_plant_steps(_RHS[key], f"arm{key}", inline=True),
        zero_d=array_zero_d, draw_uniform=array_draw_uniform, deterministic_d=array_deterministic_d,
        work_size=work,
    )


def arm_plant_family(n: int) -> PlantFamily:
    """The kernel's plant family of an ``n``-link arm (``arm1``, ``arm2`` or the general ``armn``)."""
    return _plant_family(arm_family_key(int(n)))


# -------------------------------------------------------------------- controller family

def _family_law_py(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The cascade on every joint in the kernel's controller-family form (``aux`` = FLR domains).

    ``sig`` is the kernel's flat signal vector, ``5 n`` doubles joint-major; the cascade
    writes it as its ``(n, 5)`` view.
    """
    _LAW(variant, xm, r, params, model, aux, work, u, sig.reshape((int(model[0]), _N_SIG)))


_LAW: Any = None


@cache
def _controller_family(key: str) -> ControllerFamily:
    law = _compiled(_cascade_law, f"_arm_cascade_inline_{key}", arm_model_terms=_TERMS[key],
                    flr_scalar=_flr_inline)
    family_law = _compiled(_family_law_py, f"_arm_family_law_{key}", _LAW=law)
    fixed = key != "n"
    n = int(key) if fixed else 0
    return ControllerFamily(
        name=f"arm-cascade-{key}", controllers=CONTROLLERS, param_names=JOINT_GAIN_FIELDS,
        signal_names=ARM_SIGNALS, law=family_law,
        # the law's work vector: D (n²) then six blocks of n (arm_work_size)
        work_size=_BLOCKS + n if fixed else _BLOCKS, work_size_sq=0 if fixed else 1,
        pack=lambda gains: gains.to_array(),
    )


def arm_controller_family(n: int) -> ControllerFamily:
    """The kernel's controller family of the cascade on an ``n``-link arm (see the module docstring).

    Its ``param_names`` are the names of one joint's block (:data:`JOINT_GAIN_FIELDS`); a
    packed row holds ``n`` such blocks (:func:`flexjoint.arm.control.arm_gain_names`).
    """
    return _controller_family(arm_family_key(int(n)))


# ----------------------------------------------------------------------- per-step API

def _integrate_py(
    x: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64], p: NDArray[np.float64],
    dt: float, limit: float, work: NDArray[np.float64],
) -> bool:  # pragma: no cover - compiled
    """Advance ``x`` in place over ``len(d)`` integration steps with ``u`` held; True if it diverged.

    ``d`` has one row ``[d_l, d_m]`` per step; on divergence ``x`` keeps the last valid state.
    """
    for j in range(d.shape[0]):
        x, bad = _STEP(x, u, d[j], p, dt, limit, work)
        if bad:
            return True
    return False


_STEP: Any = None


@cache
def _integrate(key: str, integrator: str) -> Any:
    step = _plant_family(key).steps[integrator]
    return numba.njit(**_JIT)(rebind(_integrate_py, f"_arm_integrate_{key}_{integrator}", _STEP=step))


def arm_integrate_for(n: int, integrator: str) -> Any:
    """Compiled ``integrate(x, u, d, p, dt, limit, work) -> diverged`` of an ``n``-link arm.

    The kernel's own step function for ``integrator`` (one of :data:`INTEGRATORS`), applied
    to each row of ``d`` (shape ``(steps, 2n)``); ``work`` holds at least
    ``ARRAY_STEP_WORK · 4n + n² + 6n`` doubles.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}")
    return _integrate(arm_family_key(int(n)), integrator)


def arm_step_work_size(n: int) -> int:
    """Scratch doubles of the arm's integration step (:func:`arm_integrate_for`)."""
    return ARRAY_STEP_WORK * 4 * n + n * n + _BLOCKS * n


__all__ += ["arm_step_work_size"]
