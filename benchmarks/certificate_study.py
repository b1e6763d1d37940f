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

The study itself is :func:`flexjoint.analysis.conservatism.conservatism_study` (``flexjoint
reproduce`` runs a reduced one around the published gains). Run from the repository root (the
committed results used the defaults)::

    PYTHONPATH=src python benchmarks/certificate_study.py            # 2 × 2000 sets
    PYTHONPATH=src python benchmarks/certificate_study.py --quick    # 2 × 60 sets, smoke run

and writes ``benchmarks/results/certificate_study.json`` (``--output``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from flexjoint import paper_preset
from flexjoint.analysis.certificate import LOCAL_SCALES
from flexjoint.analysis.conservatism import FLR_NAMES, X0_HALF, conservatism_study
from flexjoint.tuning import DEFAULT_BOUNDS

ROOT = Path(__file__).resolve().parent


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


def study_base(name: str, info: dict[str, Any], n: int, n_x0: int, n_regions: int, seed: int) -> dict[str, Any]:
    """The study of one PD gain set (:func:`flexjoint.analysis.conservatism.conservatism_study`)."""
    study = conservatism_study(info["gains"], n, [seed, sum(map(ord, name))], n_x0=n_x0, n_regions=n_regions)
    return {"gains": info["gains"], "source": info["source"], **study.summary()}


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
