"""Simulate your own control law at kernel speed, and compare it with the paper's.

The law below is a cascaded PD written from scratch (link PD → motor-angle reference →
motor PD, with gravity compensation). flexjoint compiles it into the batch kernel like its
built-in laws, so a Monte Carlo of many episodes takes a fraction of a second; the same law
as a plain Python callable runs through the (much slower) Python path.

Run::

    PYTHONPATH=src python examples/user_law.py --episodes 200
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

from flexjoint import UserLaw, paper_preset, simulate_batch
from flexjoint.userlaw import PythonLawWarning

MGL = 1.2756 * 9.8 * 0.4  # the paper's link: m g l, N·m
I_L, K = 1.0, 100.0  # link inertia (kg·m²) and joint stiffness (N·m/rad)


def my_cascade(x, r, params):
    """u from the measured state x, the reference row r and params = (kp1, kd1, kp2, kd2)."""
    kp1, kd1, kp2, kd2 = params[0], params[1], params[2], params[3]
    u1 = kp1 * (r[0] - x[0]) + kd1 * (r[1] - x[1])
    gravity = MGL * math.cos(x[0])
    x3d = u1 * I_L / K + x[0] + gravity / K
    return kp2 * (x3d - x[2]) - kd2 * x[3] + u1 * I_L + gravity


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000, help="Monte Carlo episodes (uniform disturbance)")
    args = ap.parse_args()
    paper = paper_preset("pd-pd")
    gains = (paper.kp1, paper.kd1, paper.kp2, paper.kd2)
    seeds = np.arange(args.episodes)

    law = UserLaw(my_cascade, param_names=("kp1", "kd1", "kp2", "kd2"), name="my-cascade")
    simulate_batch(law.spec(*gains), seeds=[0])  # the first call compiles the loop
    t0 = time.perf_counter()
    mine = simulate_batch([law.spec(*gains)] * args.episodes, seeds=seeds, disturbance="uniform")
    t_mine = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = simulate_batch(paper, seeds=seeds, disturbance="uniform")
    t_ref = time.perf_counter() - t0
    print(f"compiled user law: mean J = {mine.cost.mean():.6f} rad over {args.episodes} episodes "
          f"in {t_mine * 1e3:.1f} ms")
    print(f"built-in pd-pd:    mean J = {ref.cost.mean():.6f} rad in {t_ref * 1e3:.1f} ms "
          f"(identical costs: {np.array_equal(mine.cost, ref.cost)})")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PythonLawWarning)  # we know: this path is slow
        slow = UserLaw(my_cascade, param_names=("kp1", "kd1", "kp2", "kd2"), name="my-cascade-python",
                       compiled=False)
    n = min(args.episodes, 20)
    simulate_batch(slow.spec(*gains), seeds=[0])  # compiles its loop (once for every Python law)
    t0 = time.perf_counter()
    py = simulate_batch([slow.spec(*gains)] * n, seeds=seeds[:n], disturbance="uniform")
    t_py = time.perf_counter() - t0
    print(f"Python path:       mean J = {py.cost.mean():.6f} rad over {n} episodes in {t_py * 1e3:.1f} ms "
          f"({t_py / n * 1e3:.2f} ms per episode; identical costs: {np.array_equal(py.cost, ref.cost[:n])})")


if __name__ == "__main__":
    main()
