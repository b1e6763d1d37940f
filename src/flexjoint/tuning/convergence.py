"""Convergence data and figures: best cost so far vs episode (the paper's BO figures).

For one study the curve is :attr:`StudyResult.best_so_far`; for several studies (seeds)
:func:`convergence_data` stacks the curves and gives, per episode, the median and the
min/max band. Episodes before the first non-diverged one have no finite best cost;
they are ``NaN`` in the statistics and left out of the figure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from .study import StudyResult

__all__ = ["ConvergenceData", "convergence_data", "plot_convergence"]

Curves = StudyResult | Sequence[StudyResult] | ArrayLike


@dataclass(frozen=True)
class ConvergenceData:
    """Best-cost-so-far curves of ``S`` studies over ``N`` episodes.

    Attributes
    ----------
    episode : ndarray of int, shape (N,)
        Episode numbers, 1-based (episode ``n`` = after ``n`` evaluations).
    curves : ndarray, shape (S, N)
        Best cost so far (rad); ``NaN`` before a study's first non-diverged episode
        and after its last episode.
    median, low, high : ndarray, shape (N,)
        Per-episode median, minimum and maximum over the studies with a value.
    """

    episode: NDArray[np.int64]
    curves: NDArray[np.float64]
    median: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]

    def at(self, n: int) -> dict[str, float | None]:
        """Median, min and max of the best cost after ``n`` episodes (``None`` if unknown)."""
        if not 1 <= n <= self.episode.size:
            raise ConfigError(f"episode {n} is outside 1 … {self.episode.size}")

        def f(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {"median": f(self.median[n - 1]), "min": f(self.low[n - 1]), "max": f(self.high[n - 1])}

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-safe lists (``null`` for missing values)."""

        def clean(a: NDArray[np.float64]) -> list[float | None]:
            return [float(v) if math.isfinite(v) else None for v in a]

        return {
            "episode": [int(e) for e in self.episode],
            "median": clean(self.median),
            "min": clean(self.low),
            "max": clean(self.high),
            "curves": [clean(c) for c in self.curves],
        }


def _curves(data: Curves) -> NDArray[np.float64]:
    if isinstance(data, StudyResult):
        rows: list[NDArray[np.float64]] = [data.best_so_far]
    elif isinstance(data, Sequence) and data and all(isinstance(d, StudyResult) for d in data):
        rows = [d.best_so_far for d in data]  # type: ignore[union-attr]
    else:
        arr = np.asarray(data, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.size == 0:
            raise ConfigError("convergence data must be studies or a (S, N) array of costs")
        # Arrays hold per-episode costs or best-so-far values: take the running minimum.
        clean = np.where(np.isfinite(arr), arr, np.inf)
        rows = list(np.minimum.accumulate(clean, axis=1))
    n = max(r.size for r in rows)
    if n == 0:
        raise ConfigError("convergence data has no episodes")
    out = np.full((len(rows), n), np.nan)
    for i, r in enumerate(rows):
        out[i, : r.size] = np.where(np.isfinite(r), r, np.nan)
    return out


def convergence_data(data: Curves) -> ConvergenceData:
    """Stack best-so-far curves and compute the median and min/max band.

    Parameters
    ----------
    data : StudyResult, sequence of StudyResult, or array_like (S, N)
        Studies, or per-episode costs of ``S`` runs (``inf``/``NaN`` = diverged).
    """
    curves = _curves(data)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(curves, axis=0)
            lo = np.nanmin(curves, axis=0)
            hi = np.nanmax(curves, axis=0)
    return ConvergenceData(
        episode=np.arange(1, curves.shape[1] + 1, dtype=np.int64), curves=curves,
        median=med, low=lo, high=hi,
    )


def plot_convergence(
    data: Curves | Sequence[Curves] | Mapping[str, Curves],
    path: str | Path,
    *,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    log: bool = True,
    formats: Sequence[str] = ("png",),
) -> list[Path]:
    """Plot best cost so far vs episode: one line per study, or median + min/max band.

    Parameters
    ----------
    data : studies, arrays, a list of groups or a mapping label → group
        One group (a study, a list of seeds' studies, or an (S, N) array) or several.
    path : str or Path
        Output file; the suffix is replaced by each of ``formats``.
    labels : sequence of str, optional
        Legend labels, one per group.
    title : str, optional
        Figure title.
    log : bool
        Logarithmic cost axis.
    formats : sequence of str
        File formats (``png``, ``svg``, ``pdf`` …).

    Returns
    -------
    list of Path
        Files written.
    """
    if isinstance(data, Mapping):
        groups: list[Any] = list(data.values())
        names = list(data.keys())
    elif isinstance(data, Sequence) and data and all(
        isinstance(g, Sequence) and not isinstance(g, (str, bytes, StudyResult)) and g
        and isinstance(g[0], StudyResult) for g in data
    ):
        groups = list(data)
        names = list(labels) if labels is not None else [f"group {i + 1}" for i in range(len(groups))]
    else:
        groups = [data]
        names = list(labels) if labels is not None else [""]
    if labels is not None and len(labels) != len(groups):
        raise ConfigError(f"got {len(labels)} labels for {len(groups)} groups")
    if labels is not None:
        names = list(labels)

    from ..plots import new_figure  # a stand-alone figure: the user's backend is left alone

    fig, ax = new_figure(figsize=(6.4, 4.0), layout="constrained")
    try:
        for i, (g, name) in enumerate(zip(groups, names, strict=True)):
            cd = convergence_data(g)
            color = f"C{i}"
            if cd.curves.shape[0] == 1:
                ax.step(cd.episode, cd.curves[0], where="post", color=color, label=name or None)
            else:
                ax.fill_between(cd.episode, cd.low, cd.high, step="post", color=color, alpha=0.2,
                                linewidth=0)
                lab = f"{name} (median, min–max of {cd.curves.shape[0]})" if name else (
                    f"median, min–max of {cd.curves.shape[0]}")
                ax.step(cd.episode, cd.median, where="post", color=color, label=lab)
        ax.set_xlabel("episode")
        ax.set_ylabel("best cost J (rad)")
        if log:
            ax.set_yscale("log")
        if title:
            ax.set_title(title)
        if any(names) or any(convergence_data(g).curves.shape[0] > 1 for g in groups):
            ax.legend(loc="upper right", fontsize="small")
        ax.grid(True, which="both", alpha=0.3)
        out = Path(path)
        written = []
        for fmt in formats:
            target = out.with_suffix(f".{fmt}")
            fig.savefig(target, dpi=150)
            written.append(target)
    finally:
        fig.clear()
    return written
