"""Region of attraction by batch simulation (docs/method.md §6 item 4).

A grid of initial states over two state components (the other two fixed, by
default at their equilibrium values) is simulated for one episode with the
reference held at the set point and no disturbance, in the compiled batch kernel
through the execution layer (:func:`flexjoint.execution.run_episodes`: in this
process by default, or on a Dask cluster with ``scheduler=``; the grid is the same
whatever runs it). An initial state *converges* when the
episode does not diverge and the final state lies within ``tol`` of the
equilibrium in every component (rad and rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_real
from ..controllers import ControllerSpec
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams
from .linear import _plant, _spec, equilibrium

__all__ = ["STATE_NAMES", "RegionOfAttraction", "default_range", "plot_regions", "region_of_attraction"]

#: Names of the state components, in order.
STATE_NAMES: tuple[str, str, str, str] = ("x1", "x2", "x3", "x4")
_UNITS = {"x1": "rad", "x2": "rad/s", "x3": "rad", "x4": "rad/s"}
_LABELS = {"x1": "link angle x1", "x2": "link velocity x2", "x3": "motor angle x3",
           "x4": "motor velocity x4"}


def default_range(axis: str) -> tuple[float, float]:
    """Default grid range of a state component: ±π rad for angles, ±10 rad/s for velocities."""
    if axis not in STATE_NAMES:
        raise ConfigError(f"unknown state axis {axis!r}; choose from {', '.join(STATE_NAMES)}")
    return (-math.pi, math.pi) if axis in ("x1", "x3") else (-10.0, 10.0)


@dataclass(frozen=True, eq=False)
class RegionOfAttraction:
    """Result of :func:`region_of_attraction`.

    Attributes
    ----------
    controller : str
    axes : (str, str)
        The gridded state components.
    values : (ndarray, ndarray)
        Grid values of ``axes[0]`` (length ``n0``) and ``axes[1]`` (length ``n1``).
    converged : ndarray of bool, shape (n0, n1)
        ``converged[i, j]`` for the initial state with ``axes[0] = values[0][i]``,
        ``axes[1] = values[1][j]`` (``ij`` indexing).
    diverged : ndarray of bool, shape (n0, n1)
        The episode left the finite range (state > divergence limit or non-finite).
    final_error : ndarray, shape (n0, n1)
        ``max_i |x_i(T) - x*_i|`` (rad, rad/s); ``inf`` where diverged.
    equilibrium : ndarray, shape (4,)
        The target ``x*``.
    base_state : ndarray, shape (4,)
        Initial values of the components not gridded.
    set_point, tol, duration : float
        rad, rad/rad-per-s, s.
    """

    controller: str
    axes: tuple[str, str]
    values: tuple[NDArray[np.float64], NDArray[np.float64]]
    converged: NDArray[np.bool_]
    diverged: NDArray[np.bool_]
    final_error: NDArray[np.float64]
    equilibrium: NDArray[np.float64]
    base_state: NDArray[np.float64]
    set_point: float
    tol: float
    duration: float

    @property
    def fraction(self) -> float:
        """Fraction of the grid that converges."""
        return float(np.mean(self.converged))

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-safe summary (grid, converged as lists of 0/1, no arrays of floats)."""
        return {
            "controller": self.controller,
            "axes": list(self.axes),
            "values": [v.tolist() for v in self.values],
            "converged": self.converged.astype(int).tolist(),
            "fraction": self.fraction,
            "equilibrium": self.equilibrium.tolist(),
            "base_state": self.base_state.tolist(),
            "set_point": self.set_point,
            "tol": self.tol,
            "duration": self.duration,
        }

    def plot(self, path: str | Path | None = None, ax: Any = None) -> Any:
        """Draw the region (converged in colour) and mark the equilibrium.

        Parameters
        ----------
        path : str or Path, optional
            Save the figure there (format from the suffix).
        ax : matplotlib Axes, optional
            Draw into this axes instead of a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import ListedColormap
        from matplotlib.figure import Figure

        if ax is None:
            fig = Figure(figsize=(5.0, 4.2), constrained_layout=True)
            FigureCanvasAgg(fig)
            ax = fig.add_subplot(1, 1, 1)
        else:
            fig = ax.figure
        v0, v1 = self.values
        code = np.where(self.converged, 2, np.where(self.diverged, 0, 1)).T
        cmap = ListedColormap(["#d62728", "#bbbbbb", "#2ca02c"])
        ax.pcolormesh(v0, v1, code, cmap=cmap, vmin=0, vmax=2, shading="nearest")
        i0, i1 = STATE_NAMES.index(self.axes[0]), STATE_NAMES.index(self.axes[1])
        ax.plot(self.equilibrium[i0], self.equilibrium[i1], marker="*", color="k", ms=12,
                label="equilibrium")
        ax.set_xlabel(f"{_LABELS[self.axes[0]]} ({_UNITS[self.axes[0]]})")
        ax.set_ylabel(f"{_LABELS[self.axes[1]]} ({_UNITS[self.axes[1]]})")
        ax.set_title(f"{self.controller}: {100 * self.fraction:.1f} % converge "
                     f"(green; grey: no, red: diverged)", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        if path is not None:
            fig.savefig(str(path), dpi=120)
        return fig


def region_of_attraction(
    spec: ControllerSpec,
    plant: PlantParams | None = None,
    axes: Sequence[str] = ("x1", "x2"),
    ranges: Mapping[str, tuple[float, float]] | Sequence[tuple[float, float]] | None = None,
    n: int | tuple[int, int] = 200,
    set_point: float = 1.0,
    tol: float = 1e-3,
    *,
    base_state: ArrayLike | None = None,
    config: Any = None,
    parallel: bool = True,
    scheduler: Any = None,
    chunk_size: int | None = None,
) -> RegionOfAttraction:
    """Which initial states converge to the equilibrium within one episode.

    Parameters
    ----------
    spec : ControllerSpec
        Controller and gains.
    plant : PlantParams, optional
    axes : (str, str)
        Two distinct state components to grid, from ``x1 … x4``.
    ranges : mapping or pair of (float, float), optional
        Grid range per axis (absolute values, rad or rad/s); default
        :func:`default_range` (±π rad, ±10 rad/s).
    n : int or (int, int)
        Grid points per axis (200 → 40 000 episodes, a few seconds).
    set_point : float
        Constant reference ``x1d``, rad.
    tol : float
        Convergence tolerance on ``max_i |x_i(T) - x*_i|``.
    base_state : array_like, shape (4,), optional
        Initial values of the non-gridded components; default the equilibrium.
    config : SimConfig, optional
        Time grid and integrator (default: the paper's Euler, 10 s).
    parallel : bool
        Use the kernel's threads (in this process).
    scheduler : str, Executor or distributed.Client, optional
        Where the episodes run: ``None`` (this process), ``"local:N"``, a scheduler
        address ``"tcp://HOST:PORT"`` or an open :class:`flexjoint.execution.Executor`
        (see :func:`flexjoint.execution.parse_scheduler`).
    chunk_size : int, optional
        Episodes per task (default: chosen from measured costs).

    Returns
    -------
    RegionOfAttraction
    """
    from ..execution import run_episodes
    from ..references import Reference
    from ..simulate import SimConfig

    spec = _spec(spec)
    p = _plant(plant)
    if isinstance(axes, str) or len(axes) != 2:
        raise ConfigError(f"axes must be two state names, got {axes!r}")
    ax0, ax1 = str(axes[0]), str(axes[1])
    for a in (ax0, ax1):
        default_range(a)
    if ax0 == ax1:
        raise ConfigError("axes must be two different state components")
    if ranges is None:
        rng = (default_range(ax0), default_range(ax1))
    elif isinstance(ranges, Mapping):
        rng = (tuple(ranges.get(ax0, default_range(ax0))), tuple(ranges.get(ax1, default_range(ax1))))  # type: ignore[assignment]
    else:
        if len(ranges) != 2:
            raise ConfigError("ranges must give one (low, high) pair per axis")
        rng = (tuple(ranges[0]), tuple(ranges[1]))  # type: ignore[assignment]
    lims = []
    for a, pair in zip((ax0, ax1), rng, strict=True):
        if len(pair) != 2:
            raise ConfigError(f"range of {a} must be (low, high), got {pair!r}")
        lo, hi = as_real(f"{a} range low", pair[0]), as_real(f"{a} range high", pair[1])
        if not lo < hi:
            raise ParameterError(f"range of {a} must have low < high, got {(lo, hi)}")
        lims.append((lo, hi))
    counts = (n, n) if isinstance(n, (int, np.integer)) else tuple(n)
    if len(counts) != 2 or any(isinstance(c, bool) or int(c) != c or int(c) < 2 for c in counts):
        raise ParameterError(f"n must be an integer >= 2 or a pair of them, got {n!r}")
    n0, n1 = int(counts[0]), int(counts[1])
    tol_f = as_real("tol", tol)
    if tol_f <= 0:
        raise ParameterError(f"tol must be positive, got {tol_f}")
    cfg = config or SimConfig()
    if not isinstance(cfg, SimConfig):
        raise ConfigError(f"config must be a SimConfig, got {type(cfg).__name__}")
    eq = equilibrium(spec, p, set_point, cfg.e_domain, cfg.de_domain)
    xeq = np.array(eq.x)
    base = xeq.copy() if base_state is None else np.asarray(base_state, dtype=np.float64).reshape(-1)
    if base.shape != (4,) or not np.all(np.isfinite(base)):
        raise ParameterError("base_state must be 4 finite numbers")
    v0 = np.linspace(lims[0][0], lims[0][1], n0)
    v1 = np.linspace(lims[1][0], lims[1][1], n1)
    g0, g1 = np.meshgrid(v0, v1, indexing="ij")
    x0 = np.tile(base, (n0 * n1, 1))
    x0[:, STATE_NAMES.index(ax0)] = g0.ravel()
    x0[:, STATE_NAMES.index(ax1)] = g1.ravel()
    ref = Reference(kind="step", amplitude=eq.set_point, switch_time=1e12)
    res = run_episodes({"x0": x0}, {"controller": spec, "plant": p, "reference": ref, "disturbance": "none",
                                    "config": cfg},
                       outputs=("diverged", "final_state"), scheduler=scheduler, chunk_size=chunk_size,
                       parallel=parallel)
    div = np.asarray(res["diverged"], dtype=bool)
    err = np.max(np.abs(res["final_state"] - xeq[None, :]), axis=1)
    err = np.where(div | ~np.isfinite(err), np.inf, err)
    conv = (~div) & (err < tol_f)
    for arr in (v0, v1, xeq, base):
        arr.setflags(write=False)
    return RegionOfAttraction(
        controller=spec.name, axes=(ax0, ax1), values=(v0, v1),
        converged=conv.reshape(n0, n1), diverged=div.reshape(n0, n1),
        final_error=err.reshape(n0, n1), equilibrium=xeq, base_state=base,
        set_point=eq.set_point, tol=tol_f, duration=cfg.duration,
    )


def plot_regions(regions: Sequence[RegionOfAttraction], path: str | Path | None = None) -> Any:
    """Side-by-side panels of several regions (e.g. pd-pd and fuzzy-fuzzy, two axis pairs).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not regions:
        raise ConfigError("plot_regions needs at least one region")
    cols = min(len(regions), 2)
    rows = math.ceil(len(regions) / cols)
    fig = Figure(figsize=(5.0 * cols, 4.2 * rows), constrained_layout=True)
    FigureCanvasAgg(fig)
    for i, roa in enumerate(regions):
        roa.plot(ax=fig.add_subplot(rows, cols, i + 1))
    if path is not None:
        fig.savefig(str(path), dpi=120)
    return fig
