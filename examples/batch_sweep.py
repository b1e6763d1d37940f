"""Gain sweep with the batch simulator: cost of the cascaded PD over a grid of kp1.

All other gains stay at the paper's values; every grid point runs ``--seeds``
episodes (one per disturbance seed) in a single compiled ``simulate_batch`` call,
and the mean cost per kp1 is printed with the best point.

    python examples/batch_sweep.py [--points N] [--kp1-min A] [--kp1-max B]
                                   [--disturbance none|uniform] [--seeds S] [--parallel]
                                   [--output DIR]

With ``--output DIR`` the cost curve is written to ``DIR/batch_sweep.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from flexjoint import paper_preset, simulate_batch


def plot(kp1: NDArray[np.float64], cost: NDArray[np.float64], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(kp1, cost, "o-")
    ax.set_xlabel("kp1")
    ax.set_ylabel("mean cost J (rad)")
    ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=31, help="grid size over kp1")
    parser.add_argument("--kp1-min", type=float, default=0.0)
    parser.add_argument("--kp1-max", type=float, default=150.0)
    parser.add_argument("--disturbance", default="uniform", choices=["none", "uniform"])
    parser.add_argument("--seeds", type=int, default=4, help="episodes per grid point")
    parser.add_argument("--parallel", action="store_true",
                        help="spread the episodes over Numba's threads")
    parser.add_argument("--output", type=Path, default=None, help="folder for the figure")
    args = parser.parse_args(argv)
    if args.points < 1 or args.seeds < 1:
        parser.error("--points and --seeds must be positive")

    base = paper_preset("pd-pd")
    kp1 = np.linspace(args.kp1_min, args.kp1_max, args.points)
    specs = [base.with_flat(kp1=float(k)) for k in kp1]
    # one row per (grid point, seed): kp1 varies slowest
    batch = [s for s in specs for _ in range(args.seeds)]
    seeds = np.tile(np.arange(args.seeds), args.points)
    res = simulate_batch(batch, seeds=seeds, disturbance=args.disturbance, parallel=args.parallel)
    cost = res.cost.reshape(args.points, args.seeds).mean(axis=1)  # inf where any diverged

    for k, c in zip(kp1, cost, strict=True):
        print(f"kp1 = {k:8.3f}   mean J = {c:10.4f}")
    best = int(np.argmin(cost))
    print(f"best: kp1 = {kp1[best]:.3f}, mean J = {cost[best]:.4f} rad (paper: kp1 = {base.kp1})")
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        path = args.output / "batch_sweep.png"
        plot(kp1, cost, path)
        print(f"figure written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
