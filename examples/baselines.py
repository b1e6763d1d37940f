"""The classical baselines next to the paper's controllers, with their default parameters.

For each controller (the paper's pd-pd and fuzzy-fuzzy with their published gains; lqr,
feedback-linearization and composite with their documented defaults) prints the cost J
of the paper's 1 rad step on the nominal plant and under the ``mismatch`` scenario, the
peak torque, the spectral radius of the simulator's (Euler) and the exact ZOH one-period
maps at the set point, and the gain and phase margins of the loop broken at the plant
input (ZOH model). Then the sampling effect of feedback linearization: the largest gap
between its tracking error and the chosen linear error dynamics for several control periods.

    python examples/baselines.py [--no-sampling]

These are the numbers of docs/baselines.md.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from flexjoint import PlantParams, Reference, SimConfig, paper_preset, simulate, simulate_batch
from flexjoint.analysis import family_spectral_radius_batch, loop_margins
from flexjoint.baselines import BASELINES, FeedbackLinearizationSpec, default_spec
from flexjoint.scenarios import Scenario


def table() -> None:
    specs = [paper_preset("pd-pd"), paper_preset("fuzzy-fuzzy"), *(default_spec(n) for n in BASELINES)]
    print(f"{'controller':<24}{'J nominal':>11}{'J mismatch':>12}{'peak |u|':>10}"
          f"{'rho Euler':>11}{'rho ZOH':>9}{'GM up':>8}{'GM low':>8}{'PM deg':>8}")
    mismatch = Scenario.preset("mismatch")
    for spec in specs:
        nominal = simulate(spec)
        mis = simulate_batch(spec, scenario=mismatch, parallel=False)
        rho_e, rho_z = (float(family_spectral_radius_batch(spec.name, spec.to_array(), None, 1.0, m)[0])
                        for m in ("euler", "zoh"))
        m = loop_margins(spec)
        print(f"{spec.name:<24}{nominal.cost:>11.4g}{float(mis.cost[0]):>12.4g}{nominal.metrics.peak_torque:>10.4g}"
              f"{rho_e:>11.4f}{rho_z:>9.4f}{m.upper_gain_margin:>8.3g}{m.lower_gain_margin:>8.3g}"
              f"{m.phase_margin_deg:>8.3g}")


def sampling() -> None:
    """Feedback linearization on the exact model: max |e - e_linear| over 2 s vs Tc."""
    from scipy.integrate import solve_ivp

    spec = FeedbackLinearizationSpec(omega1=4.0, zeta1=0.8, omega2=6.0, zeta2=0.9)
    ref = Reference("sine", amplitude=0.5, omega=1.5)
    p = PlantParams()
    x0 = np.array([0.3, 0.2, 0.3 + p.mgl * math.cos(0.3) / p.k, -0.1])
    a, kl = p.mgl / p.I_l, p.k / p.I_l
    y2 = -a * math.cos(x0[0]) - kl * (x0[0] - x0[2])
    y3 = a * math.sin(x0[0]) * x0[1] - kl * (x0[1] - x0[3])
    r = ref.derivatives(0.0)
    e0 = [r[0] - x0[0], r[1] - x0[1], r[2] - y2, r[3] - y3]
    _, c3, c2, c1, c0 = np.polymul([1, 2 * 0.8 * 4.0, 16.0], [1, 2 * 0.9 * 6.0, 36.0])
    print("\nfeedback linearization, exact plant = model, exact integrator: max |e(t_n) - e_linear(t_n)|, 0-2 s")
    for tc in (0.05, 0.025, 0.01, 0.005):
        traj = simulate(spec, reference=ref, x0=x0,
                        config=SimConfig(dt=tc, control_period=tc, duration=2.0, integrator="exact"))
        sol = solve_ivp(lambda t, e: [e[1], e[2], e[3], -c3 * e[3] - c2 * e[2] - c1 * e[1] - c0 * e[0]],
                        (0.0, 2.0), e0, t_eval=traj.t_control, rtol=1e-12, atol=1e-14, method="DOP853")
        gap = float(np.max(np.abs(traj.e1 - sol.y[0])))
        print(f"  Tc = {tc:<6g} s: {gap:.3e} rad  ({gap / tc:.3f} rad/s per unit Tc; |e(0)| = {abs(e0[0]):g} rad)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-sampling", action="store_true", help="skip the sampling-effect table")
    args = parser.parse_args()
    table()
    if not args.no_sampling:
        sampling()


if __name__ == "__main__":
    main()
