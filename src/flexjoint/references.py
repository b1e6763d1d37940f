"""Link-angle references (docs/method.md §3).

* ``step`` — the paper's "square wave": ``x1d = A`` for ``t < t_switch`` (10 s), else 0.
* ``sine`` — ``x1d = A sin(ω t + φ)``, ``x1d' = A ω cos(ω t + φ)`` (A = 1, ω = 1 rad/s).
* ``square`` — a real square wave: ``x1d = A`` in the first half of each period,
  ``low`` in the second; ``x1d' = 0``.

The compiled :func:`reference_value` is the one formula; :meth:`Reference.evaluate`
calls it.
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
from .errors import ConfigError

__all__ = ["REFERENCES", "Reference", "reference_value"]

#: Reference kinds, in kernel order.
REFERENCES: tuple[str, ...] = ("step", "sine", "square")


@dataclass(frozen=True)
class Reference:
    """A link-angle reference signal.

    Parameters
    ----------
    kind : {"step", "sine", "square"}
        Signal shape.
    amplitude : float
        ``A``, rad.
    switch_time : float
        ``step``: time at which the reference returns to 0, s (the paper's 10 s).
    omega : float
        ``sine``: angular frequency, rad/s.
    phase : float
        ``sine``: phase, rad.
    period : float
        ``square``: period, s.
    low : float
        ``square``: value in the second half of each period, rad.
    """

    kind: str = "step"
    amplitude: float = 1.0
    switch_time: float = 10.0
    omega: float = 1.0
    phase: float = 0.0
    period: float = 4.0
    low: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in REFERENCES:
            raise ConfigError(f"unknown reference {self.kind!r}; choose one of {', '.join(REFERENCES)}")
        for name in ("amplitude", "switch_time", "omega", "phase", "low"):
            object.__setattr__(self, name, as_real(f"reference {name}", getattr(self, name)))
        object.__setattr__(self, "period", positive("reference period", self.period))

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
            f"reference must be 'step', 'sine', 'square', a Reference or a mapping, "
            f"got {type(name).__name__}"
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Reference:
        """Build from a mapping; unknown keys are an error."""
        check_keys("reference", data, cls.__dataclass_fields__)
        return cls(**dict(data))

    def to_array(self) -> NDArray[np.float64]:
        """Pack for the kernel: ``[kind, A, a, b]``."""
        kind = REFERENCES.index(self.kind)
        a, b = {
            "step": (self.switch_time, 0.0),
            "sine": (self.omega, self.phase),
            "square": (self.period, self.low),
        }[self.kind]
        return np.array([kind, self.amplitude, a, b], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a dictionary."""
        return asdict(self)

    def evaluate(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return ``(x1d(t), x1d'(t))`` for times ``t`` (s)."""
        ta = np.asarray(t, dtype=np.float64)
        ref = self.to_array()
        pos = np.empty(ta.size)
        vel = np.empty(ta.size)
        for i, ti in enumerate(ta.ravel()):
            pos[i], vel[i] = reference_value(float(ti), ref)
        return pos.reshape(ta.shape), vel.reshape(ta.shape)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reference_value(t: float, ref: NDArray[np.float64]) -> tuple[float, float]:  # pragma: no cover
    """``(x1d(t), x1d'(t))`` of a packed reference, compiled."""
    kind = int(ref[0])
    amp = ref[1]
    if kind == 0:
        return (amp if t < ref[2] else 0.0), 0.0
    if kind == 1:
        arg = ref[2] * t + ref[3]
        return amp * math.sin(arg), amp * ref[2] * math.cos(arg)
    frac = t / ref[2] - math.floor(t / ref[2])
    return (amp if frac < 0.5 else ref[3]), 0.0
