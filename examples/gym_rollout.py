"""Run the Gymnasium environment with a PD policy (the paper's cascaded PD).

The policy maps each observation ``[x1, x2, x3, x4, x1d, x1d_dot]`` to the cascaded-PD
torque (``flexjoint.control``) and normalizes it by the environment's ``u_max``.
Each episode's return equals minus the cost ``J`` of the same episode in the batch
simulator; the script prints both.

    python examples/gym_rollout.py [--episodes N] [--reference step|sine|square]
                                   [--disturbance none|uniform] [--seed N] [--output DIR]

With ``--output DIR`` the first episode's link angle is plotted to
``DIR/gym_rollout.png`` and its last frame rendered to ``DIR/gym_frame.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import flexjoint  # noqa: F401 - registers flexjoint/FlexibleJoint-v0
from flexjoint import ControllerSpec, control, paper_preset, simulate
from flexjoint.env import ENV_ID, FlexibleJointEnv


def pd_policy(obs: NDArray[np.float64], spec: ControllerSpec, u_max: float) -> NDArray[np.float64]:
    """Cascaded-PD torque for an observation, as a normalized action."""
    u = control(obs[:4], obs[4], obs[5], spec).u
    return np.array([u / u_max])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--reference", default="step", choices=["step", "sine", "square"])
    parser.add_argument("--disturbance", default="uniform", choices=["none", "uniform"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=None, help="folder for the figures")
    args = parser.parse_args(argv)

    render_mode = "rgb_array" if args.output is not None else None
    # float64 observations: the PD policy then sees the exact state and the return is exactly -J
    env = gym.make(
        ENV_ID, reference=args.reference, disturbance=args.disturbance, render_mode=render_mode,
        dtype="float64",
    )
    base = env.unwrapped
    assert isinstance(base, FlexibleJointEnv)  # for the type checker
    spec = paper_preset("pd-pd")
    first: list[NDArray[np.float64]] = []
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed + episode)
        total, steps, done = 0.0, 0, False
        while not done:
            if episode == 0:
                first.append(obs)
            obs, reward, terminated, truncated, info = env.step(pd_policy(obs, spec, base.u_max))
            total += float(reward)
            steps += 1
            done = terminated or truncated
        print(f"episode {episode}: {steps} steps, return {total:.4f}, diverged {info['diverged']}")
    if args.disturbance == "none":
        cost = simulate(spec, reference=args.reference).cost
        print(f"batch simulator: J = {cost:.4f} (the return is exactly -J)")

    if args.output is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        args.output.mkdir(parents=True, exist_ok=True)
        data = np.array(first)
        t = np.arange(len(data)) * base.control_period
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, data[:, 4], "k--", label="x1d")
        ax.plot(t, data[:, 0], label="x1 (env, PD policy)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("rad")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.output / "gym_rollout.png", dpi=120)
        plt.close(fig)
        frame = env.render()
        if isinstance(frame, np.ndarray):
            plt.imsave(args.output / "gym_frame.png", frame)
        print(f"figures written to {args.output}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
