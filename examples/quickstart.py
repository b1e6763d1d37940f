"""Quickstart: simulate the paper's fuzzy cascaded PD and cascaded PD controllers.

Runs one 10 s episode of each with the paper's tuned gains (docs/method.md §4.5) and prints
the cost ``J = Σ |e1(t_n)|`` and the step metrics.

    python examples/quickstart.py [--reference step|sine|square]
                                  [--disturbance none|uniform] [--seed N] [--output DIR]

With ``--output DIR`` a figure of the link angle and the torque is written to
``DIR/quickstart.png`` (none by default).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flexjoint import Trajectory, paper_preset, simulate


def plot(trajectories: dict[str, Trajectory], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    first = next(iter(trajectories.values()))
    ax1.plot(first.t_control, first.x1d, "k--", label="x1d")
    for name, tr in trajectories.items():
        ax1.plot(tr.t, tr.states[:, 0], label=name)
        ax2.step(tr.t_control, tr.u, where="post", label=name)
    ax1.set_ylabel("x1 (rad)")
    ax2.set_ylabel("u (N·m)")
    ax2.set_xlabel("t (s)")
    ax1.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default="step", choices=["step", "sine", "square"])
    parser.add_argument("--disturbance", default="none", choices=["none", "uniform"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=None, help="folder for the figure")
    args = parser.parse_args(argv)

    trajectories = {}
    for name in ("fuzzy-fuzzy", "pd-pd"):
        tr = simulate(
            paper_preset(name), reference=args.reference, disturbance=args.disturbance,
            seed=args.seed,
        )
        trajectories[name] = tr
        print(tr.summary())
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        path = args.output / "quickstart.png"
        plot(trajectories, path)
        print(f"figure written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
