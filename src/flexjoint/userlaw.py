"""Your own control law, simulated by the batch kernel like the built-in ones.

A user law maps the measured state, the reference and a parameter vector to the motor
torque::

    def law(x, r, params) -> float

* ``x`` — the measured state ``[x1, x2, x3, x4]`` (rad, rad/s, rad, rad/s), a float64
  array of shape (4,): the true state unless a :class:`~flexjoint.scenarios.Scenario` adds
  sensor noise or quantization;
* ``r`` — the reference at the control instant and its first four time derivatives,
  ``[x1d, x1d', x1d'', x1d''', x1d'''']``, shape (5,);
* ``params`` — the law's packed parameters, shape (P,), in the order of ``param_names``;
* the return value is the commanded torque in N·m (the scenario's delay, saturation and
  slew rate then act on it, as for every controller).

Two paths:

* **compiled** (:class:`UserLaw`, the default): ``law`` is a Numba-compilable function (a
  plain Python function written in Numba's subset, or a ``numba.njit`` dispatcher).
  flexjoint compiles an inlined copy of it into its own specialization of the one episode
  loop, exactly as the built-in laws are compiled: same speed class as the paper's
  controllers (the first call compiles the loop, a few seconds; it is not cached on disk).
* **Python** (``UserLaw(..., compiled=False)``): ``law`` is any Python callable; the kernel
  calls back into Python once per control step (Numba's object mode). This is much slower
  — about 2 µs per call, roughly half a millisecond per 10 s episode instead of tens of
  microseconds — and flexjoint says so with a :class:`PythonLawWarning` when such a law
  is defined.

Examples
--------
>>> import numpy as np
>>> from flexjoint import simulate
>>> def pd(x, r, params):  # single PD on the link angle, compiled by flexjoint
...     return params[0] * (r[0] - x[0]) + params[1] * (r[1] - x[1])
>>> law = UserLaw(pd, param_names=("kp", "kd"), name="my-pd")
>>> traj = simulate(law.spec(kp=117.0, kd=29.99))
>>> traj.controller.params
(117.0, 29.99)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ._validate import as_real
from .errors import ConfigError
from .families import ControllerFamily, register_controller_family
from .integrators import rebind

__all__ = ["PythonLawWarning", "UserLaw", "UserSpec"]

#: Python callables of the object-mode path, looked up by key from the compiled adapter.
_PY_LAWS: list[Callable[..., Any]] = []


class PythonLawWarning(UserWarning):
    """A user law runs through the Python path (a callback per control step: slow)."""


def _compiled_adapter_py(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The kernel's law interface around the user's compiled law (``_USER`` is bound per law)."""
    u[0] = _USER(xm, r[0], params)


def _python_adapter(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The kernel's law interface calling a Python callable (``aux[0]`` is its key)."""
    key = int(aux[0])
    rr = r[0]
    with numba.objmode(v="float64"):
        v = _call_python(key, xm, rr, params)
    u[0] = v


def _call_python(key: int, x: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64]) -> float:
    """Call the registered Python law ``key`` on read-only copies of its inputs."""
    args = []
    for a in (x, r, params):
        c = np.array(a, dtype=np.float64)
        c.setflags(write=False)
        args.append(c)
    try:
        value = float(_PY_LAWS[key](*args))
    except Exception:
        return math.nan
    return value


def _unbound_user(*args: Any) -> float:  # pragma: no cover - replaced by rebind
    raise NotImplementedError("UserLaw binds _USER")


_USER = _unbound_user
_python_law = numba.njit(nogil=True, error_model="numpy")(_python_adapter)  # object mode cannot be inlined


@dataclass(frozen=True, eq=False)
class UserLaw:
    """A user-written control law, registered as a controller family of its own.

    Parameters
    ----------
    law : callable
        ``law(x, r, params) -> float`` (see the module documentation).
    param_names : sequence of str
        Names of the law's parameters, in packed order.
    name : str, optional
        Controller name (default ``"user:<function name>"``). Defining a law again under
        the same name replaces the earlier one (convenient in notebooks).
    defaults : mapping of str to float, optional
        Default parameter values (used by :meth:`spec` for names not given).
    compiled : bool
        Compile ``law`` into the kernel (default) or call it from Python at every control
        step (any callable; slow, with a :class:`PythonLawWarning`).

    Notes
    -----
    A compiled law must be Numba-compilable; a law that fails to compile raises Numba's
    typing error at the first simulation. In the Python path an exception raised by the
    law, or a non-finite torque, ends the episode as diverged.
    """

    law: Callable[..., Any]
    param_names: Sequence[str] = ()
    name: str | None = None
    defaults: Mapping[str, float] = field(default_factory=dict)
    compiled: bool = True
    family: ControllerFamily = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not callable(self.law):
            raise ConfigError(f"a user law must be callable, got {type(self.law).__name__}")
        names = tuple(str(n) for n in self.param_names)
        if len(set(names)) != len(names):
            raise ConfigError(f"user law parameter names must be distinct, got {names}")
        object.__setattr__(self, "param_names", names)
        fn_name = getattr(self.law, "__name__", type(self.law).__name__)
        name = self.name or f"user:{fn_name}"
        object.__setattr__(self, "name", name)
        unknown = set(self.defaults) - set(names)
        if unknown:
            raise ConfigError(f"defaults for unknown parameters {sorted(unknown)}; parameters: {names}")
        object.__setattr__(self, "defaults", {k: as_real(f"default {k}", v) for k, v in self.defaults.items()})
        if self.compiled:
            py_func = getattr(self.law, "py_func", self.law)
            inner = numba.njit(nogil=True, error_model="numpy", inline="always")(py_func)
            law = numba.njit(nogil=True, error_model="numpy", inline="always")(
                rebind(_compiled_adapter_py, f"_user_law_{len(_PY_LAWS)}", _USER=inner))
            key = -1
        else:
            law = _python_law
            key = len(_PY_LAWS)
        _PY_LAWS.append(self.law)  # keeps keys unique (and the callable alive)
        family = ControllerFamily(
            name=f"user-{len(_PY_LAWS)}", controllers=(name,), param_names=names, signal_names=(),
            law=law, cache=False, pack=lambda spec: np.asarray(spec.params, dtype=np.float64),
            unpack=lambda _name, row: UserSpec(self, tuple(float(v) for v in row)),
            aux=(lambda _cfg: np.array([float(key)])),
        )
        object.__setattr__(self, "family", register_controller_family(family, replace=True))
        if not self.compiled:
            warnings.warn(
                f"user law {name!r} runs through the Python path: one callback into Python per control step "
                "(about 2 µs each, some 0.5 ms per 10 s episode); write it in Numba's subset and keep "
                "compiled=True for kernel speed",
                PythonLawWarning, stacklevel=2,
            )

    def spec(self, *values: float, **named: float) -> UserSpec:
        """A controller object with these parameter values (positional, by name, or the defaults)."""
        if values and named:
            raise ConfigError("give the parameters either positionally or by name, not both")
        if values:
            if len(values) != len(self.param_names):
                raise ConfigError(f"{self.name} takes {len(self.param_names)} parameters "
                                  f"({', '.join(self.param_names)}), got {len(values)}")
            return UserSpec(self, tuple(values))
        unknown = set(named) - set(self.param_names)
        if unknown:
            raise ConfigError(f"unknown parameters {sorted(unknown)} for {self.name}; "
                              f"parameters: {', '.join(self.param_names)}")
        merged = {**self.defaults, **named}
        missing = [n for n in self.param_names if n not in merged]
        if missing:
            raise ConfigError(f"{self.name} needs {', '.join(missing)}")
        return UserSpec(self, tuple(merged[n] for n in self.param_names))


@dataclass(frozen=True)
class UserSpec:
    """A :class:`UserLaw` with parameter values: pass it to ``simulate`` / ``simulate_batch``.

    Attributes
    ----------
    law : UserLaw
        The law.
    params : tuple of float
        Parameter values in ``law.param_names`` order.
    """

    law: UserLaw = field(compare=False)
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", tuple(as_real(f"{self.law.name} parameter {n}", v)
                                                 for n, v in zip(self.law.param_names, self.params, strict=True)))

    @property
    def name(self) -> str:
        """The controller name."""
        return str(self.law.name)

    def flat(self) -> dict[str, float]:
        """Parameters by name."""
        return dict(zip(self.law.param_names, self.params, strict=True))

    def to_mapping(self) -> dict[str, float]:
        """Parameters by name (the gains-file layout)."""
        return self.flat()
