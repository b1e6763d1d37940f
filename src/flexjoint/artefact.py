"""The forward-Euler artefact: the plant's flexible mode grows under Euler at 5 ms.

Without input, friction and gravity the plant is two inertias on a spring. Its
relative coordinate ``q = x1 − x3`` obeys ``q'' = −ω² q`` with
``ω² = k (1/I_l + 1/I_m)``: the continuous eigenvalues are ``±jω`` (and a double 0 for
the rigid motion), a constant-amplitude oscillation. One forward-Euler step multiplies
the mode by ``1 + λ dt``, of modulus ``sqrt(1 + ω² dt²) > 1``: the oscillation grows at
``σ = ln|1 + λ dt| / dt`` per second. RK4 multiplies it by ``|R(λ dt)|`` (slightly
below 1) and the exact solution by ``|e^{λ dt}| = 1``.

:func:`free_oscillation` simulates that oscillation with each integrator through the
public API (a single PD with zero gains gives ``u ≡ 0``), measures the envelope of
``q`` and checks its growth rate against the one predicted from the eigenvalues.
:func:`integrator_costs` gives the closed-loop costs of the published controllers under
each integrator. The conventions are described in ``docs/method.md`` §2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .controllers import CONTROLLERS, ControllerSpec, paper_preset
from .plant import PlantParams
from .simulate import SimConfig, simulate

__all__ = ["INTEGRATORS_SHOWN", "FreeOscillation", "free_oscillation", "integrator_costs", "plot_free_oscillation"]

#: Integrators compared (the simulator's names).
INTEGRATORS_SHOWN: tuple[str, ...] = ("euler", "rk4", "exact")


@dataclass(frozen=True, eq=False)
class FreeOscillation:
    """The open-loop free oscillation under one integrator.

    Attributes
    ----------
    integrator : str
    plant : PlantParams
        ``u = 0``; gravity 0; friction as given (0 for the artefact itself).
    dt : float
        Integration step, s.
    t : ndarray
        Integration-grid times, s.
    q : ndarray
        Spring deflection ``x1 − x3``, rad.
    amplitude : ndarray
        Envelope ``sqrt(q² + (q'/ω)²)`` with ``q' = x2 − x4``, rad.
    eigs : tuple of complex
        Continuous eigenvalues of the open-loop plant, 1/s.
    step_factor : float
        Predicted growth per step of the flexible mode: ``|1 + λ dt|`` (Euler),
        ``|R(λ dt)|`` (RK4) or ``|e^{λ dt}|`` (exact), λ its eigenvalue.
    predicted_rate : float
        ``ln(step_factor) / dt``, 1/s.
    period_rate : float
        The same from the spectral radius ρ of the analysis' one-control-period map of
        the flexible mode, ``ln ρ / Tc`` (:func:`flexjoint.analysis.period_matrices`), 1/s.
    measured_rate : float
        Least-squares slope of ``ln amplitude`` against ``t``, 1/s.
    """

    integrator: str
    plant: PlantParams
    dt: float
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    eigs: tuple[complex, ...]
    step_factor: float
    predicted_rate: float
    period_rate: float
    measured_rate: float

    @property
    def growth_over(self) -> float:
        """Measured amplitude ratio end/start."""
        return float(self.amplitude[-1] / self.amplitude[0])

    def to_dict(self) -> dict[str, Any]:
        """Summary (no arrays)."""
        lam = max(self.eigs, key=lambda z: z.imag)
        return {
            "integrator": self.integrator, "dt": self.dt, "mu": self.plant.mu,
            "flexible_eigenvalue": [lam.real, lam.imag], "step_factor": self.step_factor,
            "predicted_rate": self.predicted_rate, "period_rate": self.period_rate,
            "measured_rate": self.measured_rate, "amplitude_ratio": self.growth_over,
        }


def _step_factor(integrator: str, z: complex) -> float:
    if integrator == "euler":
        return abs(1 + z)
    if integrator == "rk4":
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    return abs(np.exp(z))


def free_oscillation(
    integrator: str = "euler", *, mu: float = 0.0, dt: float = 0.005, duration: float = 10.0,
    deflection: float = 0.1, plant: PlantParams | None = None,
) -> FreeOscillation:
    """Simulate the plant released from a spring deflection with no input.

    Parameters
    ----------
    integrator : {"euler", "rk4", "exact"}
    mu : float
        Viscous friction, N·m·s/rad (0: the undamped oscillation).
    dt : float
        Integration step, s.
    duration : float
        s.
    deflection : float
        Initial ``x1`` with ``x3 = 0`` and both at rest, rad (no rigid-body momentum).
    plant : PlantParams, optional
        Inertias and stiffness (the paper's by default); gravity is set to 0.

    Returns
    -------
    FreeOscillation
    """
    from .analysis import exact_jacobians, period_matrices

    base = plant or PlantParams()
    p = PlantParams(**{**base.to_dict(), "g": 0.0, "mu": float(mu)})
    off = ControllerSpec(name="single-pd", kp=0.0, kd=0.0)  # u = 0·e1 + 0·e2 = 0
    cfg = SimConfig(dt=dt, control_period=dt * max(1, round(0.05 / dt)), duration=duration, integrator=integrator)
    tr = simulate(off, plant=p, x0=(deflection, 0.0, 0.0, 0.0), config=cfg)
    x = tr.states
    q = x[:, 0] - x[:, 2]
    qd = x[:, 1] - x[:, 3]
    omega = math.sqrt(p.k * (1 / p.I_l + 1 / p.I_m))
    amp = np.sqrt(q**2 + (qd / omega) ** 2)
    a, b, _ = exact_jacobians(0.0, p, (0.0, 0.0), True)
    eigs = tuple(complex(z) for z in np.linalg.eigvals(a))
    lam = max(eigs, key=lambda z: z.imag)
    factor = _step_factor(integrator, lam * dt)
    method = {"euler": "euler", "rk4": "rk4", "exact": "zoh"}[integrator]
    phi, _ = period_matrices(a, b, method, cfg.control_period, dt)
    rho = max(abs(z) for z in np.linalg.eigvals(phi) if abs(z.imag) > 1e-12)
    slope = float(np.polyfit(tr.t, np.log(amp), 1)[0])
    return FreeOscillation(
        integrator=integrator, plant=p, dt=dt, t=tr.t, q=q, amplitude=amp, eigs=eigs, step_factor=float(factor),
        predicted_rate=math.log(factor) / dt, period_rate=math.log(rho) / cfg.control_period, measured_rate=slope,
    )


def integrator_costs(controllers: Sequence[str] = CONTROLLERS) -> dict[str, dict[str, float]]:
    """Cost ``J`` of each published controller (step, no disturbance) under each integrator.

    Returns
    -------
    dict
        ``{controller: {integrator: J}}``, ``inf`` where the episode diverges.
    """
    return {n: {i: simulate(paper_preset(n), config=SimConfig(integrator=i)).cost for i in INTEGRATORS_SHOWN}
            for n in controllers}


def plot_free_oscillation(runs: Sequence[FreeOscillation], path: str | Path,
                          formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Two panels: the deflection over the first second; the envelope over the episode (log scale)."""
    from .sensitivity import new_figure, save_figure

    fig = new_figure((9.0, 6.4))
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2)
    names = {"euler": "forward Euler", "rk4": "RK4", "exact": "exact"}
    styles = {"euler": "-", "rk4": "--", "exact": ":"}
    for i, r in enumerate(runs):
        lab = f"{names[r.integrator]}, dt = {r.dt * 1000:g} ms"
        sel = r.t <= 1.0
        ax1.plot(r.t[sel], r.q[sel], ls=styles[r.integrator], color=f"C{i}", lw=1.4, label=lab)
        ax2.semilogy(r.t, r.amplitude, ls=styles[r.integrator], color=f"C{i}", lw=1.6,
                     label=f"{lab}: step factor {r.step_factor:.6f}, growth measured {r.measured_rate:+.4g} 1/s, "
                     f"predicted {r.predicted_rate:+.4g} 1/s")
        ax2.semilogy(r.t, r.amplitude[0] * np.exp(r.predicted_rate * r.t), color="k", lw=0.7, ls=(0, (1, 3)))
    ax1.set_ylabel("spring deflection x1 − x3 (rad)")
    ax1.set_xlabel("time t (s)")
    ax1.set_title("free oscillation: no input, no friction, no gravity (first second)", fontsize=10)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8, loc="upper right")
    ax2.set_ylabel("envelope of the deflection (rad, log)")
    ax2.set_xlabel("time t (s)")
    ax2.set_title("envelope over 10 s; thin black lines: growth predicted from the eigenvalues", fontsize=10)
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    return save_figure(fig, path, formats)
