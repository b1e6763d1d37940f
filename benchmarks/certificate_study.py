"""Conservatism study of the stability certificates (docs/certificate.md §7).

Random FLR bound sets, uniform in the paper's box (``flrN_kp_l ∈ [0.1, 20]``,
``flrN_kp_u ∈ [-20, -0.1]``, ``flrN_kd_l ∈ [0.1, 5]``, ``flrN_kd_u ∈ [-5, -0.1]``), around two
cascaded-PD gain sets: the paper's published gains and the best pd-pd gains of the box
(differential evolution, ``benchmarks/results/tuners.json``, problem ``pd-pd/none``).
For every bound set (``fuzzy-fuzzy``) it records

* Theorem 1 (``L = 0``) at the paper's fuzzy worst case;
* the zero-error frozen-gain loop (the exact linearization of these regulators):
  spectral radius of the Euler and ZOH maps < 1;
* the vertices of the gain box: all frozen-gain loops stable (necessary for any certificate);
* the bound-box certificate (any regulator within the bounds): common quadratic
  Lyapunov function, continuous / ZOH / Euler, and the parameter-dependent one (ZOH,
  Euler) where the quadratic one fails;
* the FLR-aware certificate of the Euler loop (the regulators' own outputs,
  ``certify_local``) at the smallest input rectangle (``λ = 1/256``, then ``1/4096`` for
  a set it misses), and on a subsample at every ``λ`` with the region of attraction it
  proves;
* simulation in the batch kernel (the paper's Euler loop, 10 s, reference held at
  1 rad): ``--x0`` random initial states ``x* + δ``, ``δ`` uniform in
  ±(0.05 rad, 0.5 rad/s, 0.05 rad, 0.5 rad/s), without disturbance (stable: every
  episode ends within 1e-3 of ``x*``; diverged: any episode leaves 1e6; undecided:
  neither, a slow or marginal loop) and under the
  paper's uniform ±10 rad/s² disturbance (stable: no episode diverges);
* soundness of the certified regions: episodes started inside each region (random
  points of the ellipsoid, no disturbance) must end with
  ``‖x(T) - x*‖_P ≤ contraction^200 ‖x(0) - x*‖_P``.

Run from the repository root (the committed results used the defaults)::

    PYTHONPATH=src python benchmarks/certificate_study.py            # 2 × 2000 sets
    PYTHONPATH=src python benchmarks/certificate_study.py --quick    # 2 × 60 sets, smoke run

and writes ``benchmarks/results/certificate_study.json`` (``--output``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint import ControllerSpec, paper_preset
from flexjoint.analysis import certify_batch, spectral_radius_batch, theorem1_conditions, worst_case_gains
from flexjoint.analysis.certificate import LOCAL_SCALES, RegionEstimate, certify_local
from flexjoint.controllers import GAIN_FIELDS
from flexjoint.plant import PlantParams
from flexjoint.references import Reference
from flexjoint.simulate import SimConfig, simulate_batch
from flexjoint.tuning import DEFAULT_BOUNDS

ROOT = Path(__file__).resolve().parent
FLR_NAMES = tuple(n for n in GAIN_FIELDS if n.startswith("flr"))
X0_HALF = np.array([0.05, 0.5, 0.05, 0.5])
HOLD = Reference(kind="step", amplitude=1.0, switch_time=1e12)


def base_sets() -> dict[str, dict[str, Any]]:
    """The two cascaded-PD gain sets the bounds are drawn around."""
    pub = paper_preset("pd-pd")
    tuned = json.loads((ROOT / "results" / "tuners.json").read_text())["pd-pd/none"]["de"]
    return {
        "published": {"gains": {g: getattr(pub, g) for g in ("kp1", "kd1", "kp2", "kd2")},
                      "source": "the paper's published values (preset 'paper')"},
        "tuned": {"gains": dict(tuned["params"]),
                  "source": "best pd-pd gains of the box: benchmarks/results/tuners.json, pd-pd/none, de "
                            f"(cost {tuned['cost']:.4f} rad)"},
    }


def draw(gains: dict[str, float], n: int, rng: np.random.Generator) -> np.ndarray:
    out = np.zeros((n, len(GAIN_FIELDS)))
    for g, v in gains.items():
        out[:, GAIN_FIELDS.index(g)] = v
    for name in FLR_NAMES:
        lo, hi = DEFAULT_BOUNDS[name]
        out[:, GAIN_FIELDS.index(name)] = rng.uniform(lo, hi, n)
    return out


def spec_of(row: np.ndarray) -> ControllerSpec:
    flat = {n: float(v) for n, v in zip(GAIN_FIELDS, row, strict=True) if n != "kp" and n != "kd"}
    return ControllerSpec.from_flat("fuzzy-fuzzy", flat)


def equilibrium(p: PlantParams) -> np.ndarray:
    return np.array([1.0, 0.0, 1.0 + p.mgl * math.cos(1.0) / p.k, 0.0])


def simulate_sets(g: np.ndarray, n_x0: int, rng: np.random.Generator, disturbance: str) -> dict[str, np.ndarray]:
    """Every set from ``n_x0`` small initial states; per set: diverged (any), converged (all)."""
    n = g.shape[0]
    xeq = equilibrium(PlantParams())
    x0 = xeq + rng.uniform(-1, 1, (n * n_x0, 4)) * X0_HALF
    seeds = rng.integers(0, 2**62, n * n_x0)
    res = simulate_batch("fuzzy-fuzzy", np.repeat(g, n_x0, axis=0), x0=x0, seeds=seeds, reference=HOLD,
                         disturbance=disturbance)
    div = res.diverged.reshape(n, n_x0)
    err = np.max(np.abs(res.final_state - xeq), axis=1).reshape(n, n_x0)
    err = np.where(div, np.inf, err)
    return {"diverged": div.any(axis=1), "converged": (err < 1e-3).all(axis=1)}


def region_points(reg: RegionEstimate, k: int, rng: np.random.Generator) -> np.ndarray:
    L = np.linalg.cholesky(reg.P)
    y = rng.normal(size=(k, 4))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    s = rng.uniform(0.2, 0.999, (k, 1)) * reg.level
    return reg.equilibrium + np.linalg.solve(L.T, (y * s).T).T


def region_soundness(rows: list[tuple[np.ndarray, RegionEstimate]], k: int, rng: np.random.Generator) -> dict[str, Any]:
    """Episodes from inside each certified region must shrink at least as the certificate says."""
    if not rows:
        return {"sets": 0, "episodes": 0, "violations": 0, "diverged": 0}
    cfg = SimConfig()
    x0s, gs, regs = [], [], []
    rows = [(g, reg) for g, reg in rows if math.isfinite(reg.level)]  # a global region has no finite sample box
    if not rows:
        return {"sets": 0, "episodes": 0, "violations": 0, "diverged": 0}
    for g, reg in rows:
        x0s.append(region_points(reg, k, rng))
        gs.append(np.repeat(g[None], k, axis=0))
        regs += [reg] * k
    x0 = np.vstack(x0s)
    res = simulate_batch("fuzzy-fuzzy", np.vstack(gs), x0=x0, reference=HOLD, disturbance="none", config=cfg)
    bad = 0
    for b, reg in enumerate(regs):
        d0 = x0[b] - reg.equilibrium
        d1 = res.final_state[b] - reg.equilibrium
        s0, s1 = math.sqrt(d0 @ reg.P @ d0), math.sqrt(d1 @ reg.P @ d1)
        bad += int(res.diverged[b] or s1 > reg.contraction**cfg.n_control * s0 * (1 + 1e-6) + 1e-12)
    return {"sets": len(rows), "episodes": int(x0.shape[0]), "violations": bad, "diverged": int(res.diverged.sum())}


def frac(mask: np.ndarray) -> float:
    return float(np.mean(mask)) if mask.size else math.nan


def captured(cert: np.ndarray, stable: np.ndarray) -> float:
    return float((cert & stable).sum() / stable.sum()) if stable.any() else math.nan


def study_base(name: str, info: dict[str, Any], n: int, n_x0: int, n_regions: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    g = draw(info["gains"], n, rng)
    t0 = time.perf_counter()
    out: dict[str, np.ndarray] = {}
    plant = PlantParams()
    out["theorem1"] = np.array([all(theorem1_conditions(worst_case_gains(spec_of(r)), plant).values()) for r in g])
    for m in ("euler", "zoh"):
        out[f"zero_error_stable_{m}"] = spectral_radius_batch("fuzzy-fuzzy", g, method=m) < 1
    timing: dict[str, float] = {}
    solves: dict[str, int] = {}
    for d in ("continuous", "zoh", "euler"):
        t = time.perf_counter()
        res = certify_batch("fuzzy-fuzzy", g, discretization=d, parameter_dependent=d != "continuous")
        timing[f"certificate_{d}"] = time.perf_counter() - t
        solves[d] = res.solves
        out[f"vertices_stable_{d}"] = res.max_vertex < 1 if d != "continuous" else res.max_vertex < 0
        out[f"certified_{d}"] = res.certified
        if res.parameter_dependent is not None:
            out[f"certified_parameter_dependent_{d}"] = res.parameter_dependent
    t = time.perf_counter()
    loc = [certify_local(spec_of(r), scales=(LOCAL_SCALES[-1],), explore=False) for r in g]
    # a set the smallest rectangle misses gets one more try, sixteen times smaller
    loc = [c if c.certified else certify_local(spec_of(r), scales=(LOCAL_SCALES[-1] / 16,), explore=False)
           for c, r in zip(loc, g, strict=True)]
    timing["flr_aware_verdict"] = time.perf_counter() - t
    out["certified_flr_aware_euler"] = np.array([c.certified for c in loc])
    t = time.perf_counter()
    for dist in ("none", "uniform"):
        sim = simulate_sets(g, n_x0, rng, dist)
        out[f"sim_diverged_{dist}"] = sim["diverged"]
        out[f"sim_stable_{dist}"] = sim["converged"] if dist == "none" else ~sim["diverged"]
        if dist == "none":
            out["sim_undecided_none"] = ~sim["converged"] & ~sim["diverged"]
    timing["simulation"] = time.perf_counter() - t
    # FLR-aware regions on a subsample: every λ, the largest region; then soundness by simulation
    t = time.perf_counter()
    sub = np.nonzero(out["certified_flr_aware_euler"])[0][:n_regions]
    regions = []
    ext = []
    lam = []
    for i in sub:
        c = certify_local(spec_of(g[i]), explore=False)
        if c.certified and c.region is not None:
            regions.append((g[i], c.region))
            ext.append(c.region.slice_extents())
            lam.append(c.scale)
    timing["flr_aware_regions"] = time.perf_counter() - t
    sound = region_soundness(regions, 8, rng)
    ext_a = np.array(ext) if ext else np.zeros((0, 2))
    stable = out["sim_stable_none"]
    diverged = out["sim_diverged_none"] | out["sim_diverged_uniform"]
    cert_keys = [k for k in out if k.startswith("certified_")] + ["theorem1"]
    summary: dict[str, Any] = {
        "gains": info["gains"],
        "source": info["source"],
        "sets": n,
        "fractions": {k: frac(v) for k, v in out.items()},
        "captured_of_sim_stable": {k: captured(out[k], stable) for k in cert_keys},
        "accepted_but_diverged": {k: int((out[k] & diverged).sum()) for k in cert_keys},
        "sim_stable_none_not_zero_error_stable_euler": int((stable & ~out["zero_error_stable_euler"]).sum()),
        "zero_error_stable_euler_not_sim_stable_none": int((~stable & out["zero_error_stable_euler"]).sum()),
        "flr_aware_regions": {
            "sets": len(regions),
            "scale_counts": {str(v): int(sum(1 for x in lam if x == v)) for v in sorted(set(lam), reverse=True)},
            "x1_extent_rad_quantiles_10_50_90": np.quantile(ext_a[:, 0], [0.1, 0.5, 0.9]).tolist() if ext else None,
            "x2_extent_rad_s_quantiles_10_50_90": np.quantile(ext_a[:, 1], [0.1, 0.5, 0.9]).tolist() if ext else None,
            "soundness": sound,
        },
        "lmi_solves": solves,
        "timing_s": {**timing, "total": time.perf_counter() - t0},
    }
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="bound sets per PD gain set")
    ap.add_argument("--x0", type=int, default=8, help="initial states per bound set and disturbance")
    ap.add_argument("--regions", type=int, default=200, help="FLR-aware regions computed per PD gain set")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="60 sets per PD gain set, 20 regions")
    ap.add_argument("--output", type=Path, default=ROOT / "results" / "certificate_study.json")
    args = ap.parse_args()
    n, regions = (60, 20) if args.quick else (args.n, args.regions)
    t0 = time.perf_counter()
    bases = {name: study_base(name, info, n, args.x0, regions, args.seed) for name, info in base_sets().items()}
    out = {
        "command": "PYTHONPATH=src python benchmarks/certificate_study.py" + (" --quick" if args.quick else ""),
        "settings": {"n_per_base": n, "x0_per_set": args.x0, "x0_half_widths": X0_HALF.tolist(), "seed": args.seed,
                     "regions_per_base": regions, "flr_aware_verdict_scale": LOCAL_SCALES[-1],
                     "bound_box": {k: list(DEFAULT_BOUNDS[k]) for k in FLR_NAMES}},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "note": "shared machine: timings are indicative only"},
        "bases": bases,
        "timing_s": time.perf_counter() - t0,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    for name, b in bases.items():
        f, c, bad = b["fractions"], b["captured_of_sim_stable"], b["accepted_but_diverged"]
        print(f"{name}: {b['sets']} bound sets around {b['gains']}")
        for k in ("theorem1", "zero_error_stable_euler", "vertices_stable_euler", "certified_continuous",
                  "certified_zoh", "certified_euler", "certified_parameter_dependent_euler",
                  "certified_flr_aware_euler", "sim_stable_none", "sim_stable_uniform"):
            extra = f"  captures {100 * c[k]:.1f} % of sim-stable, {bad[k]} accepted diverge" if k in c else ""
            print(f"  {k:40s} {100 * f[k]:6.1f} %{extra}")
        print(f"  FLR-aware regions: {b['flr_aware_regions']}")
    print(f"wrote {args.output} ({out['timing_s']:.0f} s)")


if __name__ == "__main__":
    main()
