"""Conservatism study of the stability certificates (docs/certificate.md §7).

Random FLR bound sets, uniform in the paper's tuning box (``flrN_kp_l ∈ [0.1, 20]``,
``flrN_kp_u ∈ [-20, -0.1]``, ``flrN_kd_l ∈ [0.1, 5]``, ``flrN_kd_u ∈ [-5, -0.1]``), around
fixed cascaded-PD gains. For every bound set (controller ``fuzzy-fuzzy``),
:func:`conservatism_study` records

* Theorem 1 (``L = 0``) at the paper's fuzzy worst case;
* the zero-error frozen-gain loop (the exact linearization of these regulators): spectral
  radius of the Euler and ZOH maps below 1 (the exact local test);
* the vertices of the gain box: every frozen-gain loop stable (necessary for any
  certificate of the whole box);
* the bound-box certificate (any regulator within the bounds): common quadratic Lyapunov
  function, continuous / ZOH / Euler, and the parameter-dependent one (ZOH, Euler);
* the FLR-aware certificate of the Euler loop (the regulators' own outputs,
  :func:`~flexjoint.analysis.certificate.certify_local`) at the smallest input rectangle
  (``λ = 1/256``, then ``1/4096`` for a set it misses), and optionally, on a subsample, at
  every ``λ`` with the region of attraction it proves;
* simulation in the batch kernel (the paper's Euler loop, 10 s, reference held at 1 rad):
  ``n_x0`` random initial states ``x* + δ``, ``δ`` uniform in ±(0.05 rad, 0.5 rad/s, 0.05 rad,
  0.5 rad/s), without disturbance (stable: every episode ends within 1e-3 of ``x*``;
  diverged: any episode leaves 1e6; undecided: neither) and under the paper's uniform
  ±10 rad/s² disturbance (stable: no episode diverges).

``benchmarks/certificate_study.py`` (the large study) and ``flexjoint reproduce`` (a reduced
one, :func:`conservatism_section`) both call :func:`conservatism_study`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controllers import GAIN_FIELDS, ControllerSpec
from ..errors import ConfigError, ParameterError
from ..plant import PlantParams
from .certificate import LOCAL_SCALES, RegionEstimate, certify_batch, certify_local, solver_order
from .fast import spectral_radius_batch
from .linear import theorem1_conditions, worst_case_gains

__all__ = [
    "CERTIFICATE_KEYS",
    "FLR_NAMES",
    "X0_HALF",
    "ConservatismStudy",
    "conservatism_markdown",
    "conservatism_section",
    "conservatism_study",
    "draw_bound_sets",
]

FLR_NAMES = tuple(n for n in GAIN_FIELDS if n.startswith("flr"))
X0_HALF = np.array([0.05, 0.5, 0.05, 0.5])
"""Half-widths of the random initial-state offsets ``δ`` (rad, rad/s, rad, rad/s)."""

_PD_NAMES = ("kp1", "kd1", "kp2", "kd2")
_SET_POINT = 1.0

CERTIFICATE_KEYS = (
    "certified_continuous", "certified_zoh", "certified_parameter_dependent_zoh", "certified_euler",
    "certified_parameter_dependent_euler", "certified_flr_aware_euler",
)
"""The verdicts of the LMI certificates, in the report's order."""

# (verdict key, text) of the report's table, in order
_ROWS = (
    ("theorem1", "Theorem 1 (`L = 0`) at the paper's fuzzy worst case"),
    ("zero_error_stable_euler", "exact local test: zero-error loop stable, Euler map (the simulated loop)"),
    ("zero_error_stable_zoh", "exact local test: zero-error loop stable, exact ZOH map"),
    ("vertices_stable_euler", "every vertex of the gain box stable, Euler map (bound for any bound-box certificate)"),
    ("certified_continuous", "bound-box certificate, continuous loop"),
    ("certified_zoh", "bound-box certificate, ZOH map, quadratic"),
    ("certified_parameter_dependent_zoh", "bound-box certificate, ZOH map, parameter-dependent"),
    ("certified_euler", "bound-box certificate, Euler map, quadratic"),
    ("certified_parameter_dependent_euler", "bound-box certificate, Euler map, parameter-dependent"),
    ("certified_flr_aware_euler", "FLR-aware certificate, Euler map (`certify_local`)"),
    ("sim_stable_none", "simulation, no disturbance: converged"),
    ("sim_undecided_none", "simulation, no disturbance: undecided"),
    ("sim_diverged_none", "simulation, no disturbance: diverged"),
    ("sim_stable_uniform", "simulation, uniform disturbance: no episode diverges"),
)


def draw_bound_sets(pd_gains: Mapping[str, float], n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n`` packed ``fuzzy-fuzzy`` gain rows (``GAIN_FIELDS`` order): fixed PD gains, FLR bounds uniform in the box."""
    from ..tuning.space import DEFAULT_BOUNDS

    out = np.zeros((n, len(GAIN_FIELDS)))
    for g, v in pd_gains.items():
        out[:, GAIN_FIELDS.index(g)] = v
    for name in FLR_NAMES:
        lo, hi = DEFAULT_BOUNDS[name]
        out[:, GAIN_FIELDS.index(name)] = rng.uniform(lo, hi, n)
    return out


def _spec_of(row: NDArray[np.float64]) -> ControllerSpec:
    flat = {n: float(v) for n, v in zip(GAIN_FIELDS, row, strict=True) if n not in ("kp", "kd")}
    return ControllerSpec.from_flat("fuzzy-fuzzy", flat)


def _equilibrium(p: PlantParams) -> NDArray[np.float64]:
    return np.array([_SET_POINT, 0.0, _SET_POINT + p.mgl * math.cos(_SET_POINT) / p.k, 0.0])


def _hold() -> Any:
    from ..references import Reference

    return Reference(kind="step", amplitude=_SET_POINT, switch_time=1e12)


def _simulate_sets(g: NDArray[np.float64], n_x0: int, rng: np.random.Generator,
                   disturbance: str) -> dict[str, NDArray[np.bool_]]:
    """Every set from ``n_x0`` small initial states; per set: diverged (any), converged (all)."""
    from ..simulate import simulate_batch

    n = g.shape[0]
    xeq = _equilibrium(PlantParams())
    x0 = xeq + rng.uniform(-1, 1, (n * n_x0, 4)) * X0_HALF
    seeds = rng.integers(0, 2**62, n * n_x0)
    res = simulate_batch("fuzzy-fuzzy", np.repeat(g, n_x0, axis=0), x0=x0, seeds=seeds, reference=_hold(),
                         disturbance=disturbance, parallel=False)
    div = res.diverged.reshape(n, n_x0)
    err = np.max(np.abs(res.final_state - xeq), axis=1).reshape(n, n_x0)
    err = np.where(div, np.inf, err)
    return {"diverged": np.asarray(div.any(axis=1), dtype=bool),
            "converged": np.asarray((err < 1e-3).all(axis=1), dtype=bool)}


def _region_points(reg: RegionEstimate, k: int, rng: np.random.Generator) -> NDArray[np.float64]:
    chol = np.linalg.cholesky(reg.P)
    y = rng.normal(size=(k, 4))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    s = rng.uniform(0.2, 0.999, (k, 1)) * reg.level
    return np.asarray(reg.equilibrium + np.linalg.solve(chol.T, (y * s).T).T, dtype=np.float64)


def _region_soundness(rows: list[tuple[NDArray[np.float64], RegionEstimate]], k: int,
                      rng: np.random.Generator) -> dict[str, int]:
    """Episodes from inside each certified region must shrink at least as the certificate says."""
    from ..simulate import SimConfig, simulate_batch

    rows = [(g, reg) for g, reg in rows if math.isfinite(reg.level)]  # a global region has no finite sample box
    if not rows:
        return {"sets": 0, "episodes": 0, "violations": 0, "diverged": 0}
    cfg = SimConfig()
    x0s, gs, regs = [], [], []
    for g, reg in rows:
        x0s.append(_region_points(reg, k, rng))
        gs.append(np.repeat(g[None], k, axis=0))
        regs += [reg] * k
    x0 = np.vstack(x0s)
    res = simulate_batch("fuzzy-fuzzy", np.vstack(gs), x0=x0, reference=_hold(), disturbance="none", config=cfg,
                         parallel=False)
    bad = 0
    for b, reg in enumerate(regs):
        d0 = x0[b] - reg.equilibrium
        d1 = res.final_state[b] - reg.equilibrium
        s0, s1 = math.sqrt(d0 @ reg.P @ d0), math.sqrt(d1 @ reg.P @ d1)
        bad += int(res.diverged[b] or s1 > reg.contraction**cfg.n_control * s0 * (1 + 1e-6) + 1e-12)
    return {"sets": len(rows), "episodes": int(x0.shape[0]), "violations": bad, "diverged": int(res.diverged.sum())}


def _frac(mask: NDArray[np.bool_]) -> float:
    return float(np.mean(mask)) if mask.size else math.nan


def _captured(cert: NDArray[np.bool_], stable: NDArray[np.bool_]) -> float:
    return float((cert & stable).sum() / stable.sum()) if stable.any() else math.nan


@dataclass(frozen=True)
class ConservatismStudy:
    """Per-set verdicts of :func:`conservatism_study`.

    Attributes
    ----------
    gains : ndarray, shape (n, 14)
        The packed ``fuzzy-fuzzy`` gain rows (``GAIN_FIELDS`` order).
    verdicts : dict of str to ndarray of bool, shape (n,)
        ``theorem1``, ``zero_error_stable_{euler,zoh}``, ``vertices_stable_{continuous,zoh,euler}``,
        ``certified_{continuous,zoh,euler}``, ``certified_parameter_dependent_{zoh,euler}``,
        ``certified_flr_aware_euler``, ``sim_{stable,diverged,undecided}_none``,
        ``sim_{stable,diverged}_uniform``.
    lmi_solves : dict of str to int
        LMI solves of the bound-box certificate per map.
    regions : dict or None
        The FLR-aware regions of the subsample (``n_regions > 0``): their count, the ``λ``
        counts, the slice-extent quantiles and the soundness check by simulation.
    timing_s : dict of str to float
        Wall time of each part and in total.
    cpu_s : float
        Process CPU time of the whole study.
    """

    gains: NDArray[np.float64]
    verdicts: dict[str, NDArray[np.bool_]]
    lmi_solves: dict[str, int]
    regions: dict[str, Any] | None
    timing_s: dict[str, float]
    cpu_s: float

    @property
    def n(self) -> int:
        """Number of bound sets."""
        return int(self.gains.shape[0])

    @property
    def diverged(self) -> NDArray[np.bool_]:
        """Sets with a diverging episode, with or without the disturbance."""
        return self.verdicts["sim_diverged_none"] | self.verdicts["sim_diverged_uniform"]

    def summary(self) -> dict[str, Any]:
        """Fractions, captured shares and acceptances of diverging sets (the large study's JSON)."""
        out = self.verdicts
        stable = out["sim_stable_none"]
        diverged = self.diverged
        cert_keys = [k for k in out if k.startswith("certified_")] + ["theorem1"]
        summary: dict[str, Any] = {
            "sets": self.n,
            "fractions": {k: _frac(v) for k, v in out.items()},
            "captured_of_sim_stable": {k: _captured(out[k], stable) for k in cert_keys},
            "accepted_but_diverged": {k: int((out[k] & diverged).sum()) for k in cert_keys},
            "sim_stable_none_not_zero_error_stable_euler": int((stable & ~out["zero_error_stable_euler"]).sum()),
            "zero_error_stable_euler_not_sim_stable_none": int((~stable & out["zero_error_stable_euler"]).sum()),
        }
        if self.regions is not None:
            summary["flr_aware_regions"] = self.regions
        summary["lmi_solves"] = dict(self.lmi_solves)
        summary["timing_s"] = dict(self.timing_s)
        return summary


def conservatism_study(
    pd_gains: Mapping[str, float],
    n: int,
    seed: int | Sequence[int],
    *,
    n_x0: int = 8,
    n_regions: int = 0,
    region_points: int = 8,
    parameter_dependent: bool = True,
) -> ConservatismStudy:
    """Draw ``n`` random FLR bound sets around ``pd_gains`` and test each (see the module docstring).

    Parameters
    ----------
    pd_gains : mapping
        ``kp1, kd1, kp2, kd2`` of the cascade, fixed for every set.
    n : int
        Number of bound sets (``≥ 1``).
    seed : int or sequence of int
        Entropy of the ``numpy.random.Generator`` that draws the bounds, the initial states
        and the disturbance seeds.
    n_x0 : int
        Initial states per set and disturbance.
    n_regions : int
        FLR-aware certified sets (the first ones) whose region of attraction is computed at
        every ``λ`` and checked by ``region_points`` episodes each; 0 skips that part.
    region_points : int
        Episodes per region of the soundness check.
    parameter_dependent : bool
        Also the parameter-dependent bound-box certificates (ZOH, Euler) where the quadratic
        one fails. The first such LMI problem of a process costs about 4 s of CPU to build;
        without them the verdicts ``certified_parameter_dependent_*`` are absent.

    Returns
    -------
    ConservatismStudy

    Raises
    ------
    ParameterError
        For missing PD gains or non-positive counts.
    ConfigError
        Without the solver stack (``flexjoint[certify]``).
    """
    missing = [g for g in _PD_NAMES if g not in pd_gains]
    if missing:
        raise ParameterError(f"pd_gains needs {', '.join(_PD_NAMES)}; missing {', '.join(missing)}")
    for name, v in (("n", n), ("n_x0", n_x0), ("region_points", region_points)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ParameterError(f"{name} must be a positive integer, got {v!r}")
    if isinstance(n_regions, bool) or not isinstance(n_regions, int) or n_regions < 0:
        raise ParameterError(f"n_regions must be a non-negative integer, got {n_regions!r}")
    solver_order()
    c0 = time.process_time()
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    g = draw_bound_sets({k: float(pd_gains[k]) for k in _PD_NAMES}, n, rng)
    out: dict[str, NDArray[np.bool_]] = {}
    plant = PlantParams()
    timing: dict[str, float] = {}
    t = time.perf_counter()
    out["theorem1"] = np.array([all(theorem1_conditions(worst_case_gains(_spec_of(r)), plant).values()) for r in g])
    for m in ("euler", "zoh"):
        out[f"zero_error_stable_{m}"] = spectral_radius_batch("fuzzy-fuzzy", g, method=m) < 1
    timing["theorem1_and_local_test"] = time.perf_counter() - t
    solves: dict[str, int] = {}
    for d in ("continuous", "zoh", "euler"):
        t = time.perf_counter()
        res = certify_batch("fuzzy-fuzzy", g, discretization=d,
                            parameter_dependent=parameter_dependent and d != "continuous")
        timing[f"certificate_{d}"] = time.perf_counter() - t
        solves[d] = res.solves
        out[f"vertices_stable_{d}"] = res.max_vertex < 1 if d != "continuous" else res.max_vertex < 0
        out[f"certified_{d}"] = res.certified
        if res.parameter_dependent is not None:
            out[f"certified_parameter_dependent_{d}"] = res.parameter_dependent
    t = time.perf_counter()
    loc = [certify_local(_spec_of(r), scales=(LOCAL_SCALES[-1],), explore=False) for r in g]
    # a set the smallest rectangle misses gets one more try, sixteen times smaller
    loc = [c if c.certified else certify_local(_spec_of(r), scales=(LOCAL_SCALES[-1] / 16,), explore=False)
           for c, r in zip(loc, g, strict=True)]
    timing["flr_aware_verdict"] = time.perf_counter() - t
    out["certified_flr_aware_euler"] = np.array([c.certified for c in loc], dtype=bool)
    t = time.perf_counter()
    for dist in ("none", "uniform"):
        sim = _simulate_sets(g, n_x0, rng, dist)
        out[f"sim_diverged_{dist}"] = sim["diverged"]
        out[f"sim_stable_{dist}"] = sim["converged"] if dist == "none" else ~sim["diverged"]
        if dist == "none":
            out["sim_undecided_none"] = ~sim["converged"] & ~sim["diverged"]
    timing["simulation"] = time.perf_counter() - t
    regions: dict[str, Any] | None = None
    if n_regions:
        t = time.perf_counter()
        sub = np.nonzero(out["certified_flr_aware_euler"])[0][:n_regions]
        found: list[tuple[NDArray[np.float64], RegionEstimate]] = []
        ext: list[NDArray[np.float64]] = []
        lam: list[float] = []
        for i in sub:
            c = certify_local(_spec_of(g[i]), explore=False)
            if c.certified and c.region is not None and c.scale is not None:
                found.append((g[i], c.region))
                ext.append(c.region.slice_extents())
                lam.append(c.scale)
        timing["flr_aware_regions"] = time.perf_counter() - t
        sound = _region_soundness(found, region_points, rng)
        ext_a = np.array(ext) if ext else np.zeros((0, 2))
        regions = {
            "sets": len(found),
            "scale_counts": {str(v): int(sum(1 for x in lam if x == v)) for v in sorted(set(lam), reverse=True)},
            "x1_extent_rad_quantiles_10_50_90": np.quantile(ext_a[:, 0], [0.1, 0.5, 0.9]).tolist() if ext else None,
            "x2_extent_rad_s_quantiles_10_50_90": np.quantile(ext_a[:, 1], [0.1, 0.5, 0.9]).tolist() if ext else None,
            "soundness": sound,
        }
    timing["total"] = time.perf_counter() - t0
    for mask in out.values():
        mask.setflags(write=False)
    g.setflags(write=False)
    return ConservatismStudy(gains=g, verdicts=out, lmi_solves=solves, regions=regions, timing_s=timing,
                             cpu_s=time.process_time() - c0)


# --------------------------------------------------------------------------- report section


def conservatism_section(
    pd_gains: Mapping[str, float],
    n: int,
    seed: int | Sequence[int],
    *,
    n_x0: int = 8,
    source: str = "",
    parameter_dependent: bool = True,
) -> dict[str, Any]:
    """The reduced study of ``flexjoint reproduce`` (``results.json["certificate_conservatism"]``).

    Returns
    -------
    dict
        ``available`` (False, with ``reason``, without the solver stack), else ``sets``,
        ``seed``, ``pd_gains``, ``source``, ``bound_box``, ``x0_per_set``,
        ``x0_half_widths``, ``parameter_dependent`` (whether those certificates were
        computed, see :func:`conservatism_study`); ``rows``: per verdict (``theorem1``, ``zero_error_stable_*``,
        ``vertices_stable_euler``, ``certified_*``, ``sim_*``) ``{"count", "fraction",
        "wilson95": [lo, hi], "accepted_diverged"}`` (the last for the certificates and
        Theorem 1 only, else None); ``diverged_sets`` (a diverging episode with or without
        the disturbance); ``certificates_accepting_diverged`` (the certificates' total of
        accepted diverging sets; 0 means no certificate accepted a diverging set);
        ``captured_of_exact_local`` (per certificate, the share of the sets stable by the
        exact local test, Euler map, that it certifies; None if there is none); ``lmi_solves``; ``timing_s``
        (wall times and ``cpu``).
    """
    from ..robustness import wilson_interval
    from ..tuning.space import DEFAULT_BOUNDS

    try:
        study = conservatism_study(pd_gains, n, seed, n_x0=n_x0, parameter_dependent=parameter_dependent)
    except ConfigError as exc:
        return {"available": False, "reason": str(exc)}
    v = study.verdicts
    div = study.diverged
    rows: dict[str, Any] = {}
    certs = [k for k in CERTIFICATE_KEYS if k in v]
    for key, _ in _ROWS:
        if key not in v:
            continue
        k = int(v[key].sum())
        lo, hi = wilson_interval(k, study.n)
        accepts = key in certs or key == "theorem1"
        rows[key] = {"count": k, "fraction": k / study.n, "wilson95": [lo, hi],
                     "accepted_diverged": int((v[key] & div).sum()) if accepts else None}
    local = v["zero_error_stable_euler"]
    return {
        "available": True,
        "sets": study.n,
        "seed": [int(s) for s in np.atleast_1d(np.asarray(seed))],
        "pd_gains": {k: float(pd_gains[k]) for k in _PD_NAMES},
        "source": source,
        "bound_box": {k: list(DEFAULT_BOUNDS[k]) for k in FLR_NAMES},
        "x0_per_set": n_x0,
        "x0_half_widths": X0_HALF.tolist(),
        "parameter_dependent": bool(parameter_dependent),
        "rows": rows,
        "diverged_sets": int(div.sum()),
        "certificates_accepting_diverged": int(sum(rows[k]["accepted_diverged"] for k in certs)),
        "captured_of_exact_local": {k: None if math.isnan(c) else c for k in certs for c in (_captured(v[k], local),)},
        "lmi_solves": dict(study.lmi_solves),
        "timing_s": {**study.timing_s, "cpu": study.cpu_s},
    }


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def conservatism_markdown(data: Mapping[str, Any]) -> str:
    """Markdown of the report's reduced study from :func:`conservatism_section`'s data."""
    head = "#### Conservatism of the certificates\n\n"
    if not data.get("available", True):
        return head + "Not computed: " + str(data.get("reason", "the solver stack is missing")) + "\n"
    n = data["sets"]
    gains = ", ".join(f"{k} = {v:g}" for k, v in data["pd_gains"].items())
    lines = [
        head + f"{n} random FLR bound sets (NumPy seed {data['seed']}), uniform in the paper's tuning box "
        "(`Δkp^l ∈ [0.1, 20]`, `Δkp^u ∈ [−20, −0.1]`, `Δkd^l ∈ [0.1, 5]`, `Δkd^u ∈ [−5, −0.1]`, both "
        f"regulators), around {data['source'] or 'the PD gains'} ({gains}), computed in this run. Per set: "
        "Theorem 1, the exact local test (the zero-error frozen-gain loop, whose linearization is exact for "
        "these regulators), each certificate, and simulation of the Euler loop (10 s, reference held at 1 rad) "
        f"from {data['x0_per_set']} random initial states `x* + δ`, `δ` uniform in ±(0.05 rad, 0.5 rad/s, 0.05 rad, "
        "0.5 rad/s), without disturbance (converged: every episode ends within 1e-3 of `x*`; diverged: one "
        "leaves 1e6; undecided: neither) and under the uniform disturbance. Intervals: Wilson 95 %.\n",
    ]
    header = ["per bound set", "sets", "fraction", "Wilson 95 %", "accepted sets that diverge in simulation"]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    texts = dict(_ROWS)
    for key, row in data["rows"].items():
        lo, hi = row["wilson95"]
        acc = "—" if row["accepted_diverged"] is None else str(row["accepted_diverged"])
        lines.append(f"| {texts.get(key, key)} | {row['count']} / {n} | {_pct(row['fraction'])} | "
                     f"{_pct(lo)} – {_pct(hi)} | {acc} |")
    lines.append("")
    cap = data["captured_of_exact_local"]
    bad = data["certificates_accepting_diverged"]
    nd = data["diverged_sets"]
    th = data["rows"]["theorem1"]["accepted_diverged"]
    verb = "diverges" if nd == 1 else "diverge"
    div_text = f"{nd} of the {n} sets {verb} in simulation, with or without the disturbance"
    if bad == 0:
        verdict = f"**No certificate accepted a diverging set** ({div_text})."
    else:
        verdict = (f"**Certificates accepted diverging sets {bad} times** ({div_text}): "
                   + ", ".join(f"{texts[k]}: {data['rows'][k]['accepted_diverged']}" for k in cap
                               if data["rows"][k]["accepted_diverged"]) + ".")
    lines.append(
        verdict + f" Theorem 1 accepted {th} of the {nd} diverging sets. Share of the sets stable by the exact local "
        "test (Euler map) that each certificate certifies: "
        + "; ".join(f"{texts[k].split(' (')[0]}: {'—' if cap[k] is None else _pct(cap[k])}"
                    for k in cap)
        + f". With {n} sets the intervals are wide; docs/certificate.md §7 has the large study "
        "(2 × 2000 sets, with the regions of attraction the FLR-aware certificate proves)."
        + ("" if data.get("parameter_dependent", True) else
           " The parameter-dependent certificates were left out of this run (`--quick`): building their first "
           "LMI problem alone costs about 4 s of CPU.") + "\n")
    t = data["timing_s"]
    lines.append(f"The study took {t['total']:.1f} s ({t['cpu']:.1f} s CPU).\n")
    return "\n".join(lines) + "\n"
