"""Figures of arm episodes, per joint, on stand-alone Matplotlib figures (never pyplot).

:func:`arm_trajectory_figure` draws one column per joint: the link angle with its
reference, the motor angle with its reference ``θ_d``, the applied torque and, for the
fuzzy variants, the FLR adjustments. :func:`arm_tracking_figure` overlays several
episodes' link angles joint by joint (step and trajectory-tracking comparisons of the
``flexjoint arm`` report).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ..plots import label, new_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .simulate import ArmTrajectory

__all__ = ["arm_tracking_figure", "arm_trajectory_figure"]


def arm_trajectory_figure(traj: ArmTrajectory, axes: Sequence[Any] | None = None) -> Figure:
    """One column per joint, four rows: ``q_i`` and ``q_d_i``; ``θ_i`` and ``θ_d_i``; ``u_i``; the Δk's.

    Parameters
    ----------
    traj : ArmTrajectory
    axes : sequence of Axes, optional
        ``4 n`` axes (row-major: the four panels of joint 1 are ``axes[0], axes[n], …``);
        by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = traj.n_joints
    if axes is None:
        fig, grid = new_figure(4, n, figsize=(4.2 * n, 9.0), layout="constrained", sharex=True, squeeze=False)
        flat = [grid[r, c] for r in range(4) for c in range(n)]
    else:
        flat = list(axes)
        if len(flat) != 4 * n:
            raise ValueError(f"give {4 * n} axes (4 rows × {n} joints), got {len(flat)}")
        fig = flat[0].figure
    t, tc = traj.t, traj.t_control
    for i in range(n):
        j = i + 1
        a_q, a_th, a_u, a_k = (flat[r * n + i] for r in range(4))
        a_q.plot(t, traj.joint("q", j), label=f"q_{j}")
        a_q.step(tc, traj.joint("q_d", j), where="post", ls="--", color="0.4", label=f"q_d_{j}")
        a_q.set_ylabel("link angle, rad")
        a_q.set_title(f"joint {j}")
        a_q.legend(loc="best", fontsize=8)
        a_th.plot(t, traj.joint("theta", j), color="tab:red", label=f"theta_{j}")
        a_th.step(tc, traj.joint("theta_d", j), where="post", ls="--", color="0.4", label=f"theta_d_{j}")
        a_th.set_ylabel("motor angle, rad")
        a_th.legend(loc="best", fontsize=8)
        a_u.step(tc, traj.joint("u", j), where="post", color="tab:green")
        a_u.set_ylabel("torque u, N·m")
        for k in ("dkp1", "dkd1", "dkp2", "dkd2"):
            a_k.step(tc, traj.joint(k, j), where="post", label=f"Δ{k[1:]}")
        a_k.set_ylabel("FLR adjustment")
        a_k.set_xlabel("t, s")
        a_k.legend(loc="best", fontsize=7, ncol=2)
        for a in (a_q, a_th, a_u, a_k):
            a.grid(alpha=0.3)
    if axes is None:
        fig.suptitle(f"{label(traj.controller.name)} on a {n}-link arm (J = {traj.cost:.4g} rad)")
    return fig


def arm_tracking_figure(trajectories: Mapping[str, ArmTrajectory], *, title: str = "") -> Figure:
    """Link angles of several episodes with their (common) references, one panel per joint.

    Parameters
    ----------
    trajectories : mapping of str to ArmTrajectory
        Legend label → episode (all of the same arm).
    title : str
        Figure title.
    """
    if not trajectories:
        raise ValueError("give at least one trajectory")
    first = next(iter(trajectories.values()))
    n = first.n_joints
    fig, grid = new_figure(2, n, figsize=(4.6 * n, 5.6), layout="constrained", sharex=True, squeeze=False)
    for i in range(n):
        j = i + 1
        a_q, a_e = grid[0, i], grid[1, i]
        a_q.step(first.t_control, first.joint("q_d", j), where="post", ls="--", color="0.3", label="reference")
        for name, tr in trajectories.items():
            a_q.plot(tr.t, tr.joint("q", j), label=name)
            a_e.step(tr.t_control, tr.joint("e1", j), where="post", label=name)
        a_q.set_title(f"joint {j}")
        a_q.set_ylabel(f"q_{j}, rad")
        a_e.set_ylabel(f"e1_{j} = q_d_{j} − q_{j}, rad")
        a_e.set_xlabel("t, s")
        for a in (a_q, a_e):
            a.grid(alpha=0.3)
        a_q.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig
