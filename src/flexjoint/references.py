"""Link-angle references (docs/method.md, "References").

* ``step`` — the paper's "square wave": ``x1d = A`` for ``t < t_switch`` (10 s), else 0.
  ``t_switch`` may be ``+inf`` (a step that never returns).
* ``sine`` — ``x1d = A sin(ω t + φ)``, ``x1d' = A ω cos(ω t + φ)`` (A = 1, ω = 1 rad/s).
* ``square`` — a real square wave: ``x1d = A`` in the first half of each period,
  ``low`` in the second; ``x1d' = 0``.
* ``quintic`` — a smooth point-to-point move from ``start`` to ``A``: ``x1d = start`` before
  ``t_start``, then ``start + (A - start)(10 s³ - 15 s⁴ + 6 s⁵)`` with
  ``s = (t - t_start) / move_time``, and ``A`` after ``t_start + move_time`` (zero velocity
  and acceleration at both ends).

The compiled :func:`reference_derivatives` is the one formula: the value and its first four
time derivatives, which model-based laws such as feedback linearization need.
:func:`reference_value` and :meth:`Reference.evaluate` call it. Steps and square waves have
zero derivatives (their jumps are not differentiated).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_real, check_keys, positive
from .errors import ConfigError, ParameterError

__all__ = [
    "REFERENCES", "REF_ROW", "Reference", "reference_derivatives", "reference_derivatives_row", "reference_value",
]

#: Reference kinds, in kernel order.
REFERENCES: tuple[str, ...] = ("step", "sine", "square", "quintic")
#: Length of a packed reference row ``[kind, A, a, b, c, e]``.
REF_ROW = 6


@dataclass(frozen=True)
class Reference:
    """A link-angle reference signal.

    Parameters
    ----------
    kind : {"step", "sine", "square", "quintic"}
        Signal shape.
    amplitude : float
        ``A``, rad (``quintic``: the target angle).
    switch_time : float
        ``step``: time at which the reference returns to 0, s (the paper's 10 s; ``inf``
        for a step that never returns).
    omega : float
        ``sine``: angular frequency, rad/s.
    phase : float
        ``sine``: phase, rad.
    period : float
        ``square``: period, s.
    low : float
        ``square``: value in the second half of each period, rad.
    start : float
        ``quintic``: initial angle, rad.
    t_start : float
        ``quintic``: time the move starts, s.
    move_time : float
        ``quintic``: duration of the move, s (> 0).
    """

    kind: str = "step"
    amplitude: float = 1.0
    switch_time: float = 10.0
    omega: float = 1.0
    phase: float = 0.0
    period: float = 4.0
    low: float = 0.0
    start: float = 0.0
    t_start: float = 0.0
    move_time: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in REFERENCES:
            raise ConfigError(f"unknown reference {self.kind!r}; choose one of {', '.join(REFERENCES)}")
        for name in ("amplitude", "omega", "phase", "low", "start", "t_start"):
            object.__setattr__(self, name, as_real(f"reference {name}", getattr(self, name)))
        object.__setattr__(self, "switch_time", _switch_time(self.switch_time))
        object.__setattr__(self, "period", positive("reference period", self.period))
        object.__setattr__(self, "move_time", positive("reference move_time", self.move_time))

    @classmethod
    def from_name(cls, name: str | Reference | Mapping[str, Any]) -> Reference:
        """Coerce a Reference, a kind name (its defaults) or a mapping of fields."""
        if isinstance(name, Reference):
            return name
        if isinstance(name, str):
            return cls(kind=name)
        if isinstance(name, Mapping):
            return cls.from_mapping(name)
        raise ConfigError(
            f"reference must be one of {', '.join(REFERENCES)}, a Reference or a mapping, "
            f"got {type(name).__name__}"
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Reference:
        """Build from a mapping; unknown keys are an error.

        ``switch_time = None`` (how strict JSON stores ``inf``) means a step that never
        switches back.
        """
        check_keys("reference", data, cls.__dataclass_fields__)
        fields = dict(data)
        if "switch_time" in fields and fields["switch_time"] is None:
            fields["switch_time"] = math.inf
        return cls(**fields)

    def to_array(self) -> NDArray[np.float64]:
        """Pack for the kernel: ``[kind, A, a, b, c, 0]`` (:data:`REF_ROW` floats).

        ``step``: ``a`` = switch time; ``sine``: ``a, b`` = ω, φ; ``square``: ``a, b`` =
        period, low; ``quintic``: ``a, b, c`` = start, t_start, move_time.
        """
        kind = REFERENCES.index(self.kind)
        a, b, c = {
            "step": (self.switch_time, 0.0, 0.0),
            "sine": (self.omega, self.phase, 0.0),
            "square": (self.period, self.low, 0.0),
            "quintic": (self.start, self.t_start, self.move_time),
        }[self.kind]
        return np.array([kind, self.amplitude, a, b, c, 0.0], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a dictionary."""
        return asdict(self)

    def evaluate(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return ``(x1d(t), x1d'(t))`` for times ``t`` (s)."""
        out = self.derivatives(t)
        return out[..., 0], out[..., 1]

    def derivatives(self, t: ArrayLike) -> NDArray[np.float64]:
        """The reference and its first four time derivatives: shape ``t.shape + (5,)``."""
        ta = np.asarray(t, dtype=np.float64)
        ref = self.to_array()
        out = np.empty((ta.size, 5))
        for i, ti in enumerate(ta.ravel()):
            out[i] = reference_derivatives(float(ti), ref)
        return out.reshape(ta.shape + (5,))


def _switch_time(value: Any) -> float:
    """A step's switch time: a real number or ``+inf``."""
    try:
        return as_real("reference switch_time", value)
    except ParameterError:
        if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and value == math.inf:
            return math.inf
        raise


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def reference_derivatives_row(
    t: float, refs: NDArray[np.float64], q: int
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """The reference and its first four derivatives at ``t`` of row ``q`` of ``refs``, compiled.

    The one formula of every reference (``refs`` holds packed rows, one per joint).
    """
    kind = int(refs[q, 0])
    amp = refs[q, 1]
    a = refs[q, 2]
    b = refs[q, 3]
    if kind == 0:
        return (amp if t < a else 0.0), 0.0, 0.0, 0.0, 0.0
    if kind == 1:
        w = a
        arg = w * t + b
        sn = amp * math.sin(arg)
        cs = amp * math.cos(arg)
        w2 = w * w
        return sn, w * cs, -w2 * sn, -w2 * w * cs, w2 * w2 * sn
    if kind == 2:
        frac = t / a - math.floor(t / a)
        return (amp if frac < 0.5 else b), 0.0, 0.0, 0.0, 0.0
    q0 = a
    tm = refs[q, 4]
    s = (t - b) / tm
    if s <= 0.0:
        return q0, 0.0, 0.0, 0.0, 0.0
    if s >= 1.0:
        return amp, 0.0, 0.0, 0.0, 0.0
    dq = amp - q0
    s2 = s * s
    return (
        q0 + dq * s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        dq / tm * 30.0 * s2 * (1.0 - 2.0 * s + s2),
        dq / (tm * tm) * 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2),
        dq / (tm * tm * tm) * 60.0 * (1.0 - 6.0 * s + 6.0 * s2),
        dq / (tm * tm * tm * tm) * 60.0 * (12.0 * s - 6.0),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reference_derivatives(
    t: float, ref: NDArray[np.float64]
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """The reference and its first four derivatives at ``t`` of one packed row, compiled."""
    return reference_derivatives_row(t, ref.reshape(1, ref.shape[0]), 0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reference_value(t: float, ref: NDArray[np.float64]) -> tuple[float, float]:  # pragma: no cover
    """``(x1d(t), x1d'(t))`` of a packed reference row, compiled."""
    r0, r1, _, _, _ = reference_derivatives_row(t, ref.reshape(1, ref.shape[0]), 0)
    return r0, r1
