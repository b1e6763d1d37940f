"""How the four ablation costs move with the conventions the paper leaves open.

The paper prints four costs (its ablation table) but not every convention they
depend on. :func:`convention_sensitivity` recomputes the four costs with the published
gains (step reference) under each plausible variant, changing one convention at a
time from flexjoint's defaults (``docs/method.md`` §2; the defaults themselves are not
changed by anything here):

* control period ``Tc`` from 0.02 to 0.05 s (the cost summing the ``10 s / Tc`` control
  instants of a 10 s episode; 0.03 s does not divide 10 s and runs 333 periods, 9.99 s);
* Euler step ``dt``;
* the cost samples: 200 including ``t = 0`` (default), 201 (``t = 0 … 10 s``), 200 without
  ``t = 0``;
* the cost sampled after the control step (``|x1d(t_n) − x1(t_{n+1})|``) instead of before;
* the uniform disturbance on, redrawn every Euler step or every control step (mean over
  seeds);
* the integrator (Euler, RK4, exact zero-order hold).

Everything runs through the public simulation API (:class:`~flexjoint.simulate.SimConfig`,
:class:`~flexjoint.disturbances.Disturbance`, recorded trajectories of
:func:`~flexjoint.simulate.simulate_batch`); re-sampled costs are computed from the
recorded states. :func:`plot_sensitivity` draws the table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .controllers import paper_preset
from .disturbances import Disturbance
from .errors import ConfigError
from .paper import CASCADES, paper_reported
from .references import Reference
from .simulate import SimConfig, simulate_batch

__all__ = [
    "COST_RULES",
    "ConventionVariant",
    "SensitivityResult",
    "VariantResult",
    "convention_sensitivity",
    "convention_variants",
    "plot_sensitivity",
    "resampled_cost",
    "save_figure",
]

#: How a variant samples the cost from a recorded episode.
COST_RULES: tuple[str, ...] = ("kernel", "201", "no_t0", "after")
#: The controllers whose printed costs use the published gains (closeness is measured on these).
PUBLISHED: tuple[str, str] = ("fuzzy-fuzzy", "pd-pd")


@dataclass(frozen=True)
class ConventionVariant:
    """One convention changed from flexjoint's defaults.

    Attributes
    ----------
    key : str
        Short identifier (``"Tc=0.03"``).
    group : str
        What is changed (``"control period"``, ``"Euler step"``, …).
    label : str
        Readable description.
    config : SimConfig
        Time grid and integrator.
    disturbance : Disturbance
    cost_rule : {"kernel", "201", "no_t0", "after"}
        ``kernel``: the simulator's cost, ``Σ_{n=0}^{N-1} |e1(t_n)|``; ``201``:
        ``Σ_{n=0}^{N} |x1d(t_n) − x1(t_n)|`` (the sample at ``t = T`` added); ``no_t0``:
        ``Σ_{n=1}^{N}``; ``after``: ``Σ_{n=0}^{N-1} |x1d(t_n) − x1(t_{n+1})|``.
    """

    key: str
    group: str
    label: str
    config: SimConfig
    disturbance: Disturbance
    cost_rule: str = "kernel"

    def __post_init__(self) -> None:
        if self.cost_rule not in COST_RULES:
            raise ConfigError(f"unknown cost rule {self.cost_rule!r}; choose one of {', '.join(COST_RULES)}")

    @property
    def is_default(self) -> bool:
        """All of flexjoint's defaults."""
        return self.config == SimConfig() and self.disturbance == Disturbance() and self.cost_rule == "kernel"


def convention_variants() -> tuple[ConventionVariant, ...]:
    """The variants of the sensitivity table, the defaults first."""
    base = SimConfig()
    none = Disturbance()
    out = [ConventionVariant("default", "defaults", "Euler 5 ms, Tc 50 ms, 200 samples incl. t = 0, "
                             "before the control step, no disturbance", base, none)]
    for tc in (0.02, 0.025, 0.03, 0.04):
        n = math.floor(base.duration / tc + 1e-9)
        span = f"{n} periods" + ("" if abs(n * tc - base.duration) < 1e-9 else f", {n * tc:.2f} s")
        out.append(ConventionVariant(f"Tc={tc:g}", "control period", f"Tc = {tc * 1000:g} ms ({span})",
                                     SimConfig(control_period=tc, duration=n * tc), none))
    for dt in (0.001, 0.0025, 0.01):
        out.append(ConventionVariant(f"dt={dt:g}", "Euler step", f"dt = {dt * 1000:g} ms",
                                     SimConfig(dt=dt), none))
    out.append(ConventionVariant("samples=201", "cost samples", "201 samples, t = 0 … 10 s", base, none, "201"))
    out.append(ConventionVariant("samples=no_t0", "cost samples", "200 samples, t = 0.05 … 10 s (no t = 0)",
                                 base, none, "no_t0"))
    out.append(ConventionVariant("sampled=after", "cost sampled", "after the control step, x1d(t_n) − x1(t_n+1)",
                                 base, none, "after"))
    out.append(ConventionVariant("uniform=euler", "disturbance", "uniform ±10 rad/s², redrawn every Euler step",
                                 base, Disturbance("uniform")))
    out.append(ConventionVariant("uniform=control", "disturbance", "uniform ±10 rad/s², redrawn every control step",
                                 base, Disturbance("uniform", redraw="control")))
    for integ in ("rk4", "exact"):
        out.append(ConventionVariant(f"integrator={integ}", "integrator",
                                     "RK4, 5 ms" if integ == "rk4" else "exact zero-order hold",
                                     SimConfig(integrator=integ), none))
    return tuple(out)


def resampled_cost(
    rule: str, states: NDArray[np.float64], n_states: int, config: SimConfig, reference: Reference,
    kernel_cost: float,
) -> float:
    """The cost of one recorded episode under a sampling rule (see :class:`ConventionVariant`).

    Parameters
    ----------
    rule : str
        One of :data:`COST_RULES`.
    states : ndarray, shape (n_steps + 1, 4)
        Recorded states on the integration grid.
    n_states : int
        Valid rows (fewer if the episode diverged).
    config : SimConfig
    reference : Reference
    kernel_cost : float
        The simulator's cost (returned for ``kernel``; ``inf`` marks divergence).
    """
    if rule not in COST_RULES:
        raise ConfigError(f"unknown cost rule {rule!r}")
    if rule == "kernel" or not math.isfinite(kernel_cost):
        return float(kernel_cost)
    spc, nc = config.steps_per_control, config.n_control
    idx = np.arange(nc + 1) * spc
    t = np.arange(nc + 1) * config.control_period
    x1d, _ = reference.evaluate(t)
    x1 = states[idx, 0]
    if n_states < idx[-1] + 1:  # pragma: no cover - a finite cost means the episode ran to the end
        return math.inf
    if rule == "201":
        return float(np.sum(np.abs(x1d - x1)))
    if rule == "no_t0":
        return float(np.sum(np.abs(x1d[1:] - x1[1:])))
    return float(np.sum(np.abs(x1d[:-1] - x1[1:])))


@dataclass(frozen=True)
class VariantResult:
    """The four costs (and step overshoots) under one variant.

    Attributes
    ----------
    variant : ConventionVariant
    costs : dict of str to float
        ``J`` per cascaded variant (mean over the seeds with a random disturbance), rad.
    overshoot : dict of str to float
        Step overshoot of fuzzy-fuzzy and pd-pd, % (mean over the seeds).
    distance : float
        ``max |J / J_printed − 1|`` over fuzzy-fuzzy and pd-pd (the costs printed with the
        published gains).
    reproduces : bool
        Both of those round to the printed digits.
    """

    variant: ConventionVariant
    costs: dict[str, float]
    overshoot: dict[str, float]
    distance: float
    reproduces: bool

    @property
    def label(self) -> str:
        """The variant's description."""
        return self.variant.label


@dataclass(frozen=True)
class SensitivityResult:
    """Result of :func:`convention_sensitivity`.

    Attributes
    ----------
    results : tuple of VariantResult
        In :func:`convention_variants` order.
    printed : dict of str to float
        The paper's costs (``J > 0``).
    n_seeds : int
        Seeds of the disturbance means.
    closest : tuple of str
        Keys of the three variants nearest the printed costs (smallest distance first).
    tc_200_steps_difference : float
        Largest change of any cost of the control-period variants when the episode is
        200 control periods (``200 Tc``) instead of 10 s, rad.
    """

    results: tuple[VariantResult, ...]
    printed: dict[str, float]
    n_seeds: int
    closest: tuple[str, ...]
    tc_200_steps_difference: float

    def variant(self, key: str) -> VariantResult:
        """The result of the variant ``key``."""
        for r in self.results:
            if r.variant.key == key:
                return r
        raise ConfigError(f"no convention variant {key!r}")

    @property
    def any_reproduces(self) -> bool:
        """Whether some single variant reproduces the printed published-gain costs."""
        return any(r.reproduces for r in self.results)

    def overshoot_range(self, controller: str) -> tuple[float, float]:
        """Smallest and largest step overshoot of ``controller`` over the variants, %."""
        vals = [r.overshoot[controller] for r in self.results if math.isfinite(r.overshoot[controller])]
        return (min(vals), max(vals)) if vals else (math.nan, math.nan)

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-ready summary."""
        return {
            "printed": dict(self.printed),
            "printed_overshoot_fuzzy-fuzzy": paper_reported().overshoot_pct["fuzzy-fuzzy"].value,
            "n_seeds": self.n_seeds,
            "closest": list(self.closest),
            "any_reproduces": self.any_reproduces,
            "tc_200_steps_difference": self.tc_200_steps_difference,
            "variants": [
                {"key": r.variant.key, "group": r.variant.group, "label": r.variant.label,
                 "config": r.variant.config.to_dict(), "disturbance": r.variant.disturbance.to_dict(),
                 "cost_rule": r.variant.cost_rule, "costs": dict(r.costs), "overshoot": dict(r.overshoot),
                 "distance": r.distance, "reproduces": r.reproduces}
                for r in self.results
            ],
        }


def _run_variant(v: ConventionVariant, seeds: NDArray[np.int64]) -> tuple[dict[str, float], dict[str, float]]:
    specs = [paper_preset(n) for n in CASCADES]
    k = seeds.size if v.disturbance.is_random else 1
    batch = [s for s in specs for _ in range(k)]
    seed_arr = np.tile(seeds[:k], len(specs)) if v.disturbance.is_random else np.zeros(len(specs), dtype=np.int64)
    need_states = v.cost_rule != "kernel"
    ref = Reference()
    res = simulate_batch(batch, seeds=seed_arr, reference=ref, disturbance=v.disturbance, config=v.config,
                         record=True)
    costs, overshoot = {}, {}
    for i, name in enumerate(CASCADES):
        vals, ovs = [], []
        for b in range(i * k, (i + 1) * k):
            if need_states:
                vals.append(resampled_cost(v.cost_rule, np.asarray(res.states)[b], int(res.n_states[b]), v.config,
                                           ref, float(res.cost[b])))
            else:
                vals.append(float(res.cost[b]))
            if name in PUBLISHED:
                ov = res.trajectory(b).metrics.overshoot_pct
                ovs.append(math.nan if ov is None else float(ov))
        costs[name] = float(np.mean(vals))
        if name in PUBLISHED:
            overshoot[name] = float(np.mean(ovs))
    return costs, overshoot


def convention_sensitivity(seeds: Sequence[int]) -> SensitivityResult:
    """The four published-gain costs under every variant of :func:`convention_variants`.

    Parameters
    ----------
    seeds : sequence of int
        Disturbance seeds of the two disturbance variants (their costs are means).

    Returns
    -------
    SensitivityResult
    """
    seed_arr = np.asarray(list(seeds), dtype=np.int64)
    if seed_arr.ndim != 1 or seed_arr.size == 0:
        raise ConfigError("convention_sensitivity needs at least one disturbance seed")
    rep = paper_reported()
    printed = {n: rep.costs[n].value for n in CASCADES}
    results = []
    for v in convention_variants():
        costs, overshoot = _run_variant(v, seed_arr)
        dist = max(abs(costs[n] / printed[n] - 1.0) for n in PUBLISHED)
        ok = all(rep.costs[n].reproduced_by(costs[n]) for n in PUBLISHED)
        results.append(VariantResult(variant=v, costs=costs, overshoot=overshoot, distance=dist, reproduces=ok))
    order = sorted(results, key=lambda r: r.distance)
    diff = 0.0
    for r in results:
        v = r.variant
        if v.group == "control period":
            tc = v.config.control_period
            alt = ConventionVariant(v.key, v.group, v.label, SimConfig(control_period=tc, duration=200 * tc),
                                    v.disturbance)
            c, _ = _run_variant(alt, seed_arr)
            diff = max(diff, max(abs(c[n] - r.costs[n]) for n in CASCADES))
    return SensitivityResult(results=tuple(results), printed=printed, n_seeds=int(seed_arr.size),
                             closest=tuple(r.variant.key for r in order[:3]), tc_200_steps_difference=diff)


# --------------------------------------------------------------------------- figures


def save_figure(fig: Any, path: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Save a :class:`matplotlib.figure.Figure` as ``path`` with each suffix (SVG without a date)."""
    base = Path(path).with_suffix("")
    out = []
    for fmt in formats:
        target = base.with_suffix("." + fmt)
        meta: dict[str, Any] = {"Date": None} if fmt == "svg" else {}
        fig.savefig(target, dpi=130, bbox_inches="tight", metadata=meta)
        out.append(target)
    return out


def new_figure(figsize: tuple[float, float]) -> Any:
    """A Matplotlib ``Figure`` with an Agg canvas (no pyplot, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


_NAMES = {"fuzzy-fuzzy": "fuzzy+fuzzy", "pd-pd": "PD+PD", "fuzzy-pd": "fuzzy+PD", "pd-fuzzy": "PD+fuzzy"}
_MARKERS = {"fuzzy-fuzzy": "o", "pd-pd": "s", "fuzzy-pd": "^", "pd-fuzzy": "v"}


def plot_sensitivity(result: SensitivityResult, path: str | Path,
                     formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """The four costs under each variant (one row each), with the printed costs as lines."""
    fig = new_figure((9.5, 0.42 * len(result.results) + 1.8))
    ax = fig.add_subplot(1, 1, 1)
    rows = list(result.results)
    y = np.arange(len(rows))[::-1]
    for i, name in enumerate(CASCADES):
        xs = [r.costs[name] for r in rows]
        ax.scatter(xs, y, marker=_MARKERS[name], s=42, color=f"C{i}", label=f"{_NAMES[name]} (reproduced)",
                   zorder=3, edgecolors="k", linewidths=0.4)
        ax.axvline(result.printed[name], color=f"C{i}", ls="--" if name in PUBLISHED else ":", lw=1.2,
                   label=f"{_NAMES[name]}: printed {result.printed[name]:.2f}"
                   + ("" if name in PUBLISHED else " (re-tuned gains)"))
    labels = []
    for r in rows:
        mark = " ★" if r.variant.key in result.closest else ""
        labels.append(f"{r.variant.group}: {r.variant.label}{mark}" if r.variant.group != "defaults"
                      else "flexjoint's defaults" + mark)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("cost J (rad), published gains, step reference")
    ax.set_title("Four ablation costs under each convention (one change at a time); "
                 "★ closest to the printed fuzzy+fuzzy and PD+PD costs", fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=4)
    fig.tight_layout()
    return save_figure(fig, path, formats)
