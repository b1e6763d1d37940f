"""Figures, drawn on stand-alone Matplotlib figures.

Every function here builds a :class:`matplotlib.figure.Figure` with its own Agg canvas
(:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`) instead of going through
``matplotlib.pyplot``: the figures are not registered with pyplot, and the user's
Matplotlib backend (``matplotlib.get_backend()``) is never changed — flexjoint never
calls ``matplotlib.use`` or ``pyplot.switch_backend``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .simulate import Trajectory

__all__ = [
    "new_figure", "plot_comparison", "plot_trajectory", "pyplot", "save_figure", "trajectory_figure",
    "write_figure",
]

#: The paper's names for the two main controllers.
PAPER_LABELS = {"fuzzy-fuzzy": "fuzzyPD", "pd-pd": "PD", "fuzzy-pd": "fuzzyPD-PD",
                "pd-fuzzy": "PD-fuzzyPD", "single-pd": "single PD"}
#: Resolution of written raster figures, dots per inch.
DPI = 130


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None,
               layout: str | None = None, **subplots_kw: Any) -> tuple[Figure, Any]:
    """A stand-alone figure with an Agg canvas and its axes (``Figure.subplots`` arguments).

    ``figsize`` (inches) and ``layout`` (``"constrained"``, ``"tight"``) are the figure's.

    Returns ``(fig, axes)`` like ``pyplot.subplots``, without pyplot: the figure is not
    registered with pyplot and the user's backend stays as it is.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - matplotlib is a core dependency
        raise ConfigError("figures need Matplotlib: pip install matplotlib") from None
    fig = Figure(figsize=figsize, layout=layout)  # type: ignore[arg-type]
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, **subplots_kw)
    return fig, axes


class _FigureFactory:
    """The two ``pyplot`` calls flexjoint's figure code uses, on stand-alone figures."""

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, **kwargs: Any) -> tuple[Figure, Any]:
        figsize = kwargs.pop("figsize", None)
        layout = "constrained" if kwargs.pop("constrained_layout", False) else kwargs.pop("layout", None)
        return new_figure(nrows, ncols, figsize=figsize, layout=layout, **kwargs)

    @staticmethod
    def close(fig: Any = None) -> None:
        """Nothing to do: the figures are not registered with pyplot."""


def pyplot() -> Any:
    """A pyplot-like factory (``subplots``, ``close``) of stand-alone Agg figures.

    Kept for the figure code written against ``pyplot.subplots``; it never imports
    ``matplotlib.pyplot`` nor touches the backend (see :func:`new_figure`).
    """
    return _FigureFactory()


def write_figure(fig: Figure, path: str | Path, fmt: str) -> Path:
    """Write ``fig`` to ``path`` in format ``fmt`` (``"png"``, ``"svg"``, …), whatever its suffix.

    SVG output is deterministic (no date, element ids from a fixed salt, set for this call
    only), so reruns give the same bytes.
    """
    import matplotlib

    if fmt == "svg":
        with matplotlib.rc_context({"svg.hashsalt": "flexjoint"}):
            fig.savefig(path, format=fmt, dpi=DPI, bbox_inches="tight", metadata={"Date": None})
    else:
        fig.savefig(path, format=fmt, dpi=DPI, bbox_inches="tight")
    return Path(path)


def save_figure(fig: Figure, path: str | Path, formats: Sequence[str] = ("png",)) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats``; return the paths."""
    base = Path(path).with_suffix("")
    return [write_figure(fig, base.with_suffix("." + fmt), fmt) for fmt in formats]


def label(name: str) -> str:
    """Paper-style label of a controller name."""
    return PAPER_LABELS.get(name, name)


def trajectory_figure(traj: Trajectory, axes: Sequence[Any] | None = None) -> Figure:
    """Draw a trajectory in four panels and return the figure (nothing is written).

    Panels: ``x1`` and the reference ``x1d``; ``x3`` and ``x3d``; the torque ``u``; the
    FLR outputs ``Δk`` (for a classical baseline, its own signals: ``u_ff``, ``v``,
    ``u_slow``/``u_fast``). States are drawn on the integration grid ``traj.t``, the
    per-control-step signals as steps held over each control period (``traj.t_control``).

    Parameters
    ----------
    traj : Trajectory
    axes : sequence of 4 matplotlib Axes, optional
        Draw into these (e.g. from ``pyplot.subplots(4, 1)``); by default a new
        stand-alone figure (:func:`new_figure`) is made.

    Returns
    -------
    matplotlib.figure.Figure
        The figure of the axes; ``fig.axes`` are the four panels.
    """
    if axes is None:
        fig, axs = new_figure(4, 1, figsize=(8, 9), sharex=True)
        own = True
    else:
        axs = list(axes)
        if len(axs) != 4:
            raise ConfigError(f"trajectory plots need 4 axes, got {len(axs)}")
        fig = axs[0].figure
        own = False
    tc = traj.t_control
    ax = axs[0]
    ax.plot(traj.t, traj.states[:, 0], label="$x_1$ (link)")
    ax.step(tc, traj.signals["x1d"], where="post", ls="--", color="k", label="$x_{1d}$")
    ax.set_ylabel("link angle (rad)")
    ax.legend(loc="best")
    ax = axs[1]
    ax.plot(traj.t, traj.states[:, 2], label="$x_3$ (motor)")
    if "x3d" in traj.signals and np.isfinite(traj.signals["x3d"]).any():
        ax.step(tc, traj.signals["x3d"], where="post", ls="--", color="k", label="$x_{3d}$")
    ax.set_ylabel("motor angle (rad)")
    ax.legend(loc="best")
    ax = axs[2]
    ax.step(tc, traj.signals["u"], where="post", color="C3")
    ax.set_ylabel("torque u (N·m)")
    ax = axs[3]
    if "dkp1" in traj.signals:
        for key, lab in (("dkp1", r"$\Delta k_{p1}$"), ("dkd1", r"$\Delta k_{d1}$"),
                         ("dkp2", r"$\Delta k_{p2}$"), ("dkd2", r"$\Delta k_{d2}$")):
            ax.step(tc, traj.signals[key], where="post", label=lab)
        ax.set_ylabel("FLR output")
    else:  # another controller family (docs/baselines.md): its own signals
        from .families import controller_family

        family = controller_family(traj.controller.name)
        for key in family.signal_names:
            if key != "x3d":
                unit = family.signal_units.get(key, "")
                ax.step(tc, traj.signals[key], where="post", label=f"{key} ({unit})" if unit else key)
        ax.set_ylabel(f"{traj.controller.name} signals")
    ax.set_xlabel("time t (s)")
    ax.legend(loc="best", ncol=4, fontsize="small")
    status = "diverged" if traj.diverged else f"J = {traj.cost:.4g} rad"
    if own:
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        fig.suptitle(f"{label(traj.controller.name)} — {traj.reference.kind} reference, "
                     f"{traj.disturbance.kind} disturbance ({status})")
    for a in axs:
        a.grid(alpha=0.3)
    return fig


def plot_trajectory(traj: Trajectory, path: str | Path, formats: Sequence[str] = ("png",)) -> list[Path]:
    """Write :func:`trajectory_figure` as ``path`` with each suffix in ``formats``."""
    return save_figure(trajectory_figure(traj), path, formats)


def plot_comparison(
    trajs: Sequence[Trajectory], signal: str, path: str | Path, *, ylabel: str,
    title: str, formats: Sequence[str] = ("png",), reference: bool = False,
    labels: Sequence[str] | None = None, xlim: tuple[float, float] | None = None,
) -> list[Path]:
    """One signal of several trajectories on one axis.

    ``signal`` is a state (``x1`` … ``x4``, drawn on the integration grid) or a
    per-control-step signal (``u``, ``e1``, ``x3d``, ``dkp1`` …, drawn as held steps).
    ``xlim`` (s) shows only that time window (e.g. the transient of a step).
    """
    fig, ax = new_figure(figsize=(8, 3.6))
    names = labels or [label(tr.controller.name) for tr in trajs]
    styles = ("-", "--", "-.", ":")
    for i, (tr, name) in enumerate(zip(trajs, names, strict=True)):
        # Distinct line styles too, so curves that overlap stay readable.
        kw = {"label": name, "ls": styles[i % len(styles)], "lw": 1.6 if i % len(styles) == 0 else 1.4}
        if signal in ("x1", "x2", "x3", "x4"):
            ax.plot(tr.t, tr.states[:, int(signal[1]) - 1], **kw)
        else:
            ax.step(tr.t_control, tr.signals[signal], where="post", **kw)
    if reference and trajs:
        ax.step(trajs[0].t_control, trajs[0].signals["x1d"], where="post", ls="--", color="k",
                label="reference $x_{1d}$")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if xlim is not None:
        ax.set_xlim(*xlim)
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return save_figure(fig, path, formats)


def plot_membership(domain: tuple[float, float], path: str | Path, *, xlabel: str, title: str,
                    formats: Sequence[str] = ("png",)) -> list[Path]:
    """The five triangular membership functions over (and a little beyond) ``domain``."""
    from .fuzzy import TERMS, membership

    lo, hi = domain
    pad = 0.15 * (hi - lo)
    x = np.linspace(lo - pad, hi + pad, 1201)
    mu = membership(x, domain)
    fig, ax = new_figure(figsize=(7, 3.2))
    for i, term in enumerate(TERMS):
        ax.plot(x, mu[:, i], label=term)
    ax.axvspan(lo - pad, lo, color="0.9")
    ax.axvspan(hi, hi + pad, color="0.9")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("membership grade")
    ax.set_ylim(-0.02, 1.08)
    ax.set_title(title + " (shaded: clipped to the domain edge)")
    ax.legend(loc="upper center", ncol=5, fontsize="small")
    ax.grid(alpha=0.3)
    return save_figure(fig, path, formats)


def plot_rule_table(table: np.ndarray, path: str | Path, *, title: str,
                    formats: Sequence[str] = ("png",)) -> list[Path]:
    """A 5 × 5 rule table, rows = term of e, columns = term of de, cells = output term."""
    from .fuzzy import TERMS

    fig, ax = new_figure(figsize=(4.6, 4.2))
    ax.imshow(table, cmap="coolwarm", vmin=0, vmax=4)
    for i in range(5):
        for j in range(5):
            ax.text(j, i, TERMS[int(table[i, j])], ha="center", va="center", fontsize=11)
    ax.set_xticks(range(5), TERMS)
    ax.set_yticks(range(5), TERMS)
    ax.set_xlabel("velocity error de")
    ax.set_ylabel("angle error e")
    ax.set_title(title)
    return save_figure(fig, path, formats)


def plot_convergence_curves(curves: dict[str, np.ndarray], path: str | Path, *, title: str,
                            reference: float | None = None, reference_label: str = "",
                            formats: Sequence[str] = ("png",)) -> list[Path]:
    """Best cost so far vs episode; each value of ``curves`` is (n_seeds, n_episodes) or (n,)."""
    fig, ax = new_figure(figsize=(7, 3.8))
    for i, (name, arr) in enumerate(curves.items()):
        a = np.atleast_2d(np.asarray(arr, dtype=float))
        ep = np.arange(1, a.shape[1] + 1)
        med = np.median(a, axis=0)
        ax.plot(ep, med, color=f"C{i}", label=name + (f" (median of {a.shape[0]})" if a.shape[0] > 1 else ""))
        if a.shape[0] > 1:
            ax.fill_between(ep, a.min(axis=0), a.max(axis=0), color=f"C{i}", alpha=0.2)
    if reference is not None and np.isfinite(reference):
        ax.axhline(reference, color="k", ls=":", label=reference_label)
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("best cost so far J (rad)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize="small")
    return save_figure(fig, path, formats)


def plot_membership_it2(
    path: str | Path, *, blur: Any = None, height: Any = None,
    e_domain: tuple[float, float] | None = None, de_domain: tuple[float, float] | None = None,
    formats: Sequence[str] = ("png",),
) -> list[Path]:
    """Interval type-2 terms of the error and error-rate inputs, footprint of uncertainty shaded.

    Each of the five terms NB … PB is drawn as its upper membership (solid), its lower
    membership (dashed) and the footprint between them (shaded), over the type-1 triangle
    (dotted). The figure is drawn on a :class:`matplotlib.figure.Figure` with its own Agg
    canvas: Matplotlib's global backend is left alone.

    Parameters
    ----------
    path : str or Path
        Output path; the suffix is replaced by each of ``formats``.
    blur, height : float or (float, float), optional
        Blur ``β ∈ [0, 1)`` and lower height ``h ∈ (0, 1]``, for both inputs or as
        ``(e input, de input)``; the defaults of :mod:`flexjoint.fuzzy_it2` when omitted.
    e_domain, de_domain : (float, float), optional
        Input domains (rad and rad/s); the regulators' defaults when omitted.
    formats : sequence of str
        File formats (``"png"``, ``"svg"``, ``"pdf"`` …).

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .fuzzy import DE_DOMAIN, E_DOMAIN, TERMS, membership
    from .fuzzy_it2 import DEFAULT_BLUR, DEFAULT_HEIGHT, Footprint, membership_it2

    fp = Footprint.of(DEFAULT_BLUR if blur is None else blur, DEFAULT_HEIGHT if height is None else height)
    panels = (
        ("angle error e (rad)", E_DOMAIN if e_domain is None else e_domain, fp.blur_e, fp.height_e),
        ("velocity error de (rad/s)", DE_DOMAIN if de_domain is None else de_domain, fp.blur_de, fp.height_de),
    )
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig = Figure(figsize=(7.5, 6.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1)
    for ax, (xlabel, domain, b, h) in zip(axes, panels, strict=True):
        lo, hi = float(domain[0]), float(domain[1])
        pad = 0.15 * (hi - lo)
        x = np.linspace(lo - pad, hi + pad, 1201)
        lower, upper = membership_it2(x, (lo, hi), b, h)
        t1 = membership(x, (lo, hi))
        for i in range(len(TERMS)):
            color = f"C{i}"
            ax.fill_between(x, lower[:, i], upper[:, i], color=color, alpha=0.25, lw=0)
            ax.plot(x, upper[:, i], color=color, lw=1.5)
            ax.plot(x, lower[:, i], color=color, lw=1.2, ls="--")
            ax.plot(x, t1[:, i], color="0.3", lw=0.8, ls=":")
        ax.axvspan(lo - pad, lo, color="0.9")
        ax.axvspan(hi, hi + pad, color="0.9")
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("membership grade")
        ax.set_title(f"{xlabel.split(' (')[0]}: blur β = {b:g}, lower height h = {h:g}", fontsize="medium")
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=f"C{i}", lw=2) for i in range(len(TERMS))] + [
        Line2D([], [], color="k", lw=1.5), Line2D([], [], color="k", lw=1.2, ls="--"),
        Patch(color="0.5", alpha=0.35, lw=0), Line2D([], [], color="0.3", lw=0.8, ls=":"),
        Patch(color="0.9")]
    names = [*TERMS, "upper", "lower", "footprint", "type-1", "clipped to the edge"]
    fig.legend(handles, names, loc="lower center", ncol=5, fontsize="small", frameon=False)
    fig.suptitle("Interval type-2 terms and their footprint of uncertainty")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    base = Path(path).with_suffix("")
    out = []
    for fmt in formats:
        target = base.with_suffix("." + fmt)
        meta: dict[str, Any] = {"Date": None} if fmt == "svg" else {}
        # A fixed SVG id salt keeps reruns byte-identical (rc_context restores the setting).
        with matplotlib.rc_context({"svg.hashsalt": "flexjoint"}):
            fig.savefig(target, dpi=130, bbox_inches="tight", metadata=meta)
        out.append(target)
    return out
