"""Performance metrics of a simulated episode.

* ``cost`` — the paper's ``J = Σ_{n=0}^{N-1} |e1(t_n)|`` (rad), one sample per control
  step, ``t = 0`` included; ``+inf`` for a diverged episode.
* ``iae``, ``ise``, ``itae`` — the same samples weighted by the control period ``Tc``
  (and by ``t_n`` for ITAE): ``IAE = Tc Σ|e1|`` (rad·s), ``ISE = Tc Σ e1²`` (rad²·s),
  ``ITAE = Tc Σ t_n |e1|`` (rad·s²).
* ``overshoot_pct``, ``settling_time_s`` — step metrics on the link angle sampled on
  the Euler grid while the step is on (``t < min(T, t_switch)``) against its target: overshoot
  ``100 max(0, (max x1 - target) / |target - x1(0)|)`` (sign-adjusted for a negative step)
  and the 2 % settling time (the first time after which ``|x1 - target|`` stays within
  2 % of the step size). ``None`` when the reference is not a step, the step has zero
  size, or the response never settles.
* ``final_error`` — ``|e1|`` at the last control sample ``t_{N-1}`` (the last cost
  sample; at ``t = T`` the paper's step reference has already switched back to 0).
* ``peak_torque`` — ``max |u|`` over the control steps, N·m.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Metrics", "compute_metrics", "step_metrics"]


@dataclass(frozen=True)
class Metrics:
    """Metrics of one episode (see the module docstring for definitions and units)."""

    cost: float
    diverged: bool
    iae: float
    ise: float
    itae: float
    overshoot_pct: float | None
    settling_time_s: float | None
    final_error: float | None
    peak_torque: float | None

    def to_dict(self) -> dict[str, float | bool | None]:
        """Strict-JSON-safe dictionary: non-finite values become ``None``."""
        out: dict[str, float | bool | None] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float) and not math.isfinite(value):
                out[key] = None
            else:
                out[key] = value
        return out


def step_metrics(
    t: NDArray[np.float64], x1: NDArray[np.float64], target: float, initial: float,
    band: float = 0.02,
) -> tuple[float | None, float | None]:
    """Overshoot (%) and settling time (s) of a step response.

    Parameters
    ----------
    t, x1 : ndarray
        Times (s) and link angles (rad) of the response.
    target, initial : float
        Step target and starting value, rad.
    band : float
        Settling band as a fraction of the step size (0.02 = 2 %).

    Returns
    -------
    (float or None, float or None)
        Overshoot in percent of the step size; settling time, or None if the
        response is outside the band at the last sample.
    """
    size = target - initial
    if size == 0 or t.size == 0 or not np.all(np.isfinite(x1)):
        return None, None
    direction = 1.0 if size > 0 else -1.0
    overshoot = max(0.0, float(np.max(direction * (x1 - target))) / abs(size) * 100.0)
    outside = np.abs(x1 - target) > band * abs(size)
    if outside[-1]:
        return overshoot, None
    if not outside.any():
        return overshoot, float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    return overshoot, round(float(t[last + 1]), 12)


def compute_metrics(
    *, cost: float, diverged: bool, control_period: float,
    t_control: NDArray[np.float64], e1: NDArray[np.float64], u: NDArray[np.float64],
    t: NDArray[np.float64], x1: NDArray[np.float64],
    step: tuple[float, float] | None, duration: float,
) -> Metrics:
    """Compute :class:`Metrics` from recorded signals.

    ``step`` is ``(target, initial)`` for a step reference, else None; step metrics use
    the samples with ``t < duration`` (pass ``min(T, t_switch)``).
    """
    if diverged:
        return Metrics(math.inf, True, math.inf, math.inf, math.inf, None, None, None,
                       float(np.max(np.abs(u))) if u.size else None)
    ae = np.abs(e1)
    overshoot = settling = None
    if step is not None:
        keep = t < duration - 1e-12
        overshoot, settling = step_metrics(t[keep], x1[keep], *step)
    return Metrics(
        cost=float(cost),
        diverged=False,
        iae=float(control_period * ae.sum()),
        ise=float(control_period * (e1 * e1).sum()),
        itae=float(control_period * (t_control * ae).sum()),
        overshoot_pct=overshoot,
        settling_time_s=settling,
        final_error=float(ae[-1]) if ae.size else None,
        peak_torque=float(np.max(np.abs(u))) if u.size else None,
    )
