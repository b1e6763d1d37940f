"""Disturbance models (docs/method.md §2).

``d1`` acts on the link acceleration, ``d2`` on the motor acceleration, both in rad/s².

* ``none`` — ``d1 = d2 = 0``.
* ``uniform`` (the paper's) — independent draws, uniform in ``[-A1, A1]`` and
  ``[-A2, A2]`` (default 10 rad/s² each), redrawn every Euler step (default) or
  every control step (``redraw="control"``).
* ``step`` — ``d = (A1, A2)`` for ``t >= t0``, else 0.
* ``sine`` — ``d_i = A_i sin(2π f t + φ)``.
* ``pulse`` — ``d = (A1, A2)`` for ``t0 <= t < t0 + width``, else 0 (an impulse-like kick).

Random draws come from one stream per episode, ``numpy.random.default_rng(seed)``
(PCG64 seeded through ``SeedSequence(seed)``), two doubles per draw (``d1`` then ``d2``), mapped
as ``-A + (A - (-A)) r`` exactly as ``Generator.uniform(-A, A)`` maps them. The
kernel reproduces that stream bit for bit (see :mod:`flexjoint._rng` and
``tests/test_disturbances.py``), so :meth:`Disturbance.sample` gives the very numbers
an episode sees.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_real, check_keys, positive
from .errors import ConfigError

__all__ = ["DISTURBANCES", "Disturbance"]

#: Disturbance kinds, in kernel order.
DISTURBANCES: tuple[str, ...] = ("none", "uniform", "step", "sine", "pulse")
REDRAW: tuple[str, ...] = ("euler", "control")


@dataclass(frozen=True)
class Disturbance:
    """A disturbance model.

    Parameters
    ----------
    kind : {"none", "uniform", "step", "sine", "pulse"}
        Model.
    amplitude : float
        ``A1`` (on the link), rad/s²; also ``A2`` unless ``amplitude2`` is given.
    amplitude2 : float, optional
        ``A2`` (on the motor), rad/s².
    redraw : {"euler", "control"}
        ``uniform``: redraw every Euler step (paper) or every control step.
    t0 : float
        ``step``/``pulse``: onset, s.
    width : float
        ``pulse``: duration, s.
    frequency : float
        ``sine``: frequency, Hz.
    phase : float
        ``sine``: phase, rad.
    """

    kind: str = "none"
    amplitude: float = 10.0
    amplitude2: float | None = None
    redraw: str = "euler"
    t0: float = 0.0
    width: float = 0.1
    frequency: float = 1.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCES:
            raise ConfigError(
                f"unknown disturbance {self.kind!r}; choose one of {', '.join(DISTURBANCES)}"
            )
        if self.redraw not in REDRAW:
            raise ConfigError(f"unknown redraw {self.redraw!r}; choose 'euler' or 'control'")
        amp = as_real("disturbance amplitude", self.amplitude)
        if self.kind == "uniform" and amp < 0:
            raise ConfigError(f"uniform disturbance amplitude must be >= 0, got {amp}")
        object.__setattr__(self, "amplitude", amp)
        if self.amplitude2 is not None:
            amp2 = as_real("disturbance amplitude2", self.amplitude2)
            if self.kind == "uniform" and amp2 < 0:
                raise ConfigError(f"uniform disturbance amplitude2 must be >= 0, got {amp2}")
            object.__setattr__(self, "amplitude2", amp2)
        for name in ("t0", "frequency", "phase"):
            object.__setattr__(self, name, as_real(f"disturbance {name}", getattr(self, name)))
        object.__setattr__(self, "width", positive("disturbance width", self.width))

    @classmethod
    def from_name(cls, name: str | Disturbance | Mapping[str, Any]) -> Disturbance:
        """Coerce a Disturbance, a kind name (its defaults) or a mapping of fields."""
        if isinstance(name, Disturbance):
            return name
        if isinstance(name, str):
            return cls(kind=name)
        if isinstance(name, Mapping):
            return cls.from_mapping(name)
        raise ConfigError(
            f"disturbance must be a name ('none', 'uniform', ...), a Disturbance or a mapping, "
            f"got {type(name).__name__}"
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Disturbance:
        """Build from a mapping; unknown keys are an error."""
        check_keys("disturbance", data, cls.__dataclass_fields__)
        return cls(**dict(data))

    @property
    def amplitudes(self) -> tuple[float, float]:
        """``(A1, A2)``, rad/s²."""
        return self.amplitude, (self.amplitude if self.amplitude2 is None else self.amplitude2)

    @property
    def is_random(self) -> bool:
        """Whether the model draws random numbers (depends on the seed)."""
        return self.kind == "uniform"

    def to_array(self) -> NDArray[np.float64]:
        """Pack for the kernel: ``[kind, A1, A2, per_control, a, b]``."""
        a1, a2 = self.amplitudes
        a, b = {
            "none": (0.0, 0.0),
            "uniform": (0.0, 0.0),
            "step": (self.t0, 0.0),
            "sine": (self.frequency, self.phase),
            "pulse": (self.t0, self.width),
        }[self.kind]
        return np.array(
            [DISTURBANCES.index(self.kind), a1, a2, float(self.redraw == "control"), a, b],
            dtype=np.float64,
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a dictionary."""
        return asdict(self)

    def sample(self, seed: int, n_draws: int) -> NDArray[np.float64]:
        """The first ``n_draws`` random draws ``(d1, d2)`` of episode ``seed`` (``uniform``).

        Equals what the kernel uses; computed with NumPy's own ``default_rng``.
        """
        a1, a2 = self.amplitudes
        rng = np.random.default_rng(int(seed))
        return rng.uniform(low=[-a1, -a2], high=[a1, a2], size=(n_draws, 2))
