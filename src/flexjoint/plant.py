"""The single-link flexible-joint manipulator (docs/method.md §1).

State ``x = [x1, x2, x3, x4]`` = link angle (rad), link velocity (rad/s), motor
angle (rad), motor velocity (rad/s). Input ``u`` is the motor torque (N·m);
``d1, d2`` are the lumped disturbances (rad/s²) entering the link and motor
accelerations.

The dynamics exist once, as the compiled pure function :func:`plant_rhs`; the
batch kernel, the per-step API used by the Gymnasium environment, the analysis
and :func:`dynamics` (the NumPy-facing wrapper) all call it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import check_keys, positive, read_toml_file
from .errors import ParameterError

__all__ = ["PLANT_FIELDS", "PlantParams", "dynamics", "load_plant", "plant_rhs"]

#: Order of the plant parameters in the packed array used by the kernel.
PLANT_FIELDS: tuple[str, ...] = ("g", "m", "l", "I_l", "I_m", "k", "mu")


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the flexible-joint manipulator.

    Defaults are the paper's values (taken from a real machine).

    Parameters
    ----------
    g : float
        Gravity acceleration, m/s² (>= 0).
    m : float
        Link mass, kg (> 0).
    l : float
        Distance from the joint axis to the link centre of mass, m (> 0).
    I_l : float
        Link inertia, kg·m² (> 0).
    I_m : float
        Motor inertia, kg·m² (> 0).
    k : float
        Joint (spring) stiffness, N·m/rad (> 0).
    mu : float
        Viscous friction at the motor, N·m·s/rad (>= 0).

    Examples
    --------
    >>> p = PlantParams()
    >>> round(p.m * p.g * p.l, 4)
    5.0004
    >>> PlantParams(k=-1.0)
    Traceback (most recent call last):
    ...
    flexjoint.errors.ParameterError: plant k must be positive, got -1.0
    """

    g: float = 9.8
    m: float = 1.2756
    l: float = 0.4
    I_l: float = 1.0
    I_m: float = 0.3
    k: float = 100.0
    mu: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            allow_zero = f.name in ("g", "mu")
            value = positive(f"plant {f.name}", getattr(self, f.name), allow_zero=allow_zero)
            object.__setattr__(self, f.name, value)

    @property
    def mgl(self) -> float:
        """Gravity torque amplitude ``m g l``, N·m."""
        return self.m * self.g * self.l

    def to_array(self) -> NDArray[np.float64]:
        """Pack the parameters in :data:`PLANT_FIELDS` order (the kernel's layout)."""
        return np.array([getattr(self, name) for name in PLANT_FIELDS], dtype=np.float64)

    def to_dict(self) -> dict[str, float]:
        """Return the parameters as a plain dictionary."""
        return asdict(self)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "plant parameters") -> PlantParams:
        """Build from a mapping; unknown keys are an error, missing keys take defaults."""
        check_keys(where, data, PLANT_FIELDS)
        return cls(**dict(data))

    def replace(self, **changes: float) -> PlantParams:
        """Return a copy with some parameters changed (validated)."""
        check_keys("PlantParams.replace", changes, PLANT_FIELDS)
        return PlantParams(**{**self.to_dict(), **changes})


def load_plant(source: str | Path) -> PlantParams:
    """Read plant parameters from ``"paper"`` (the defaults) or a TOML file.

    The file holds any of :data:`PLANT_FIELDS` as numbers (``I_m = 0.3``); missing keys
    take the paper's values.

    Raises
    ------
    ConfigError
        If the file is missing, unreadable, not valid TOML or holds unknown keys.
    ParameterError
        If a value is not a number, not finite, or not physical (see :class:`PlantParams`).
    """
    if str(source) == "paper":
        return PlantParams()
    path = Path(source)
    data = read_toml_file(path, "plant file", "give 'paper' or a .toml path")
    where = f"plant file {str(path)!r}"
    try:
        return PlantParams.from_mapping(data, where=where)
    except ParameterError as exc:  # unknown keys are a ConfigError and pass through
        raise ParameterError(f"{where}: {exc}") from None


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def plant_rhs(
    x1: float, x2: float, x3: float, x4: float, u: float, d1: float, d2: float,
    p: NDArray[np.float64],
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Time derivative of the state (docs/method.md §1), compiled.

    Parameters
    ----------
    x1, x2, x3, x4 : float
        Link angle (rad), link velocity (rad/s), motor angle (rad), motor velocity (rad/s).
    u : float
        Motor torque, N·m.
    d1, d2 : float
        Disturbance accelerations on the link and the motor, rad/s².
    p : ndarray, shape (7,)
        Plant parameters packed in :data:`PLANT_FIELDS` order.

    Returns
    -------
    tuple of float
        ``(x1', x2', x3', x4')``.
    """
    g, m, l, il, im, k, mu = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    spring = k * (x1 - x3)
    dx2 = -(m * g * l / il) * np.cos(x1) - spring / il + d1
    dx4 = spring / im - (mu / im) * x4 + u / im + d2
    return x2, dx2, x4, dx4


def dynamics(
    x: ArrayLike,
    u: float,
    d: ArrayLike = (0.0, 0.0),
    params: PlantParams | None = None,
) -> NDArray[np.float64]:
    """Evaluate the plant's state derivative ``f(x, u, d)``.

    Parameters
    ----------
    x : array_like, shape (4,)
        State ``[x1, x2, x3, x4]`` in rad, rad/s, rad, rad/s.
    u : float
        Motor torque, N·m.
    d : array_like, shape (2,), optional
        Disturbances ``(d1, d2)``, rad/s². Default zero.
    params : PlantParams, optional
        Plant parameters; the paper's by default.

    Returns
    -------
    ndarray, shape (4,)
        ``[x1', x2', x3', x4']``.

    Examples
    --------
    >>> dynamics([0.0, 0.0, 0.0, 0.0], 0.0)[1].round(4)
    np.float64(-5.0004)
    """
    p = (params or PlantParams()).to_array()
    xv = np.asarray(x, dtype=np.float64).reshape(4)
    dv = np.asarray(d, dtype=np.float64).reshape(2)
    return np.array(
        plant_rhs(xv[0], xv[1], xv[2], xv[3], float(u), dv[0], dv[1], p), dtype=np.float64
    )
