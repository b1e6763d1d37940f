"""How the two-link preset's default gains were chosen: a small grid search (docs/arm.md).

Every episode is simulated by the plain-Python oracle of ``tests/arm_reference.py``
(recursive Newton–Euler plant, the per-joint cascade typed again, forward Euler
dt = 5 ms, torque held over Tc = 50 ms, 10 s), from rest at ``q = θ = 0`` with a step of
each joint to (1.0, 0.5) rad, no disturbance. Cost: ``Σ_joints Σ_n |e1|`` (200 samples).

1. pd-pd, the same four gains on both joints, on the grid
   kp1 ∈ {25, 50, 75, 100, 150}, kd1 ∈ {5, 10, 15, 20}, kp2 ∈ {25, 50, 100, 150},
   kd2 ∈ {2, 4, 6, 8, 10} (inside the paper's box ``kp ∈ [0, 150]``, ``kd ∈ [0, 30]``; the
   sampled motor loop is unstable for ``kd2`` much above ``2 J / Tc = 12``, so ``kd2`` is
   sampled finely below it). A gain set is admissible when the linearized Euler map at
   the target is stable (ρ < 1, ``flexjoint.arm.analysis.arm_spectral_radius_batch``),
   the episode does not diverge and neither joint overshoots by more than 5 %. Of the
   admissible points whose cost is within 5 % of the best one, the one with the smallest
   peak torque is kept (beyond it the cost improves little while the torque needed at
   the step doubles).
2. Coordinate refinement per joint from there: each of the 8 gains in turn is multiplied
   by 0.8 and by 1.25 (clipped to the box) and kept when the point stays admissible, the
   cost drops and the peak torque does not rise; two passes.
3. The fuzzy regulators: the paper's FLR bounds scaled by ``s1`` (FLR1) and ``s2`` (FLR2),
   ``s ∈ {0.1, 0.25, 0.5, 1}``, on every joint, with the base gains of step 2; the admissible
   ``fuzzy-fuzzy`` episode of lowest cost sets them. All four variants are reported.

Run: ``PYTHONPATH=src python benchmarks/arm_default_gains.py [--write-preset]``; the
results go to ``benchmarks/results/arm_default_gains.json`` and, with ``--write-preset``,
the gains to ``src/flexjoint/presets/two-link-gains.toml``.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
import tomllib

from flexjoint.arm.analysis import arm_spectral_radius_batch
from flexjoint.arm.control import ARM_CONTROLLERS, ArmGains
from flexjoint.arm.params import ARM_FIELDS, ArmParams
from flexjoint.controllers import paper_preset
from flexjoint.metrics import step_metrics

ROOT = Path(__file__).resolve().parents[1]
TARGET = (1.0, 0.5)
GRID = {"kp1": (25.0, 50.0, 75.0, 100.0, 150.0), "kd1": (5.0, 10.0, 15.0, 20.0),
        "kp2": (25.0, 50.0, 100.0, 150.0), "kd2": (2.0, 4.0, 6.0, 8.0, 10.0)}
BOX = {"kp1": 150.0, "kd1": 30.0, "kp2": 150.0, "kd2": 30.0}
MAX_OVERSHOOT_PCT = 5.0
SCALES = (0.1, 0.25, 0.5, 1.0)


def load_oracle():
    path = ROOT / "tests" / "arm_reference.py"
    spec = importlib.util.spec_from_file_location("flexjoint_arm_reference", path)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-preset", action="store_true", help="write presets/two-link-gains.toml")
    args = parser.parse_args(argv)
    ref = load_oracle()
    arm = ArmParams.preset("two-link")
    oracle_arm = ref.Arm(**{f: list(getattr(arm, f)) for f in ARM_FIELDS}, g=arm.g)
    paper = paper_preset("fuzzy-fuzzy")

    def scaled(s1: float, s2: float) -> dict:
        def times(s: float, pair: tuple[float, float]) -> tuple[float, float]:
            return (round(s * pair[0], 10), round(s * pair[1], 10))

        return {"flr1": {"kp": times(s1, paper.flr1.kp), "kd": times(s1, paper.flr1.kd)},
                "flr2": {"kp": times(s2, paper.flr2.kp), "kd": times(s2, paper.flr2.kd)}}

    paper_flr = scaled(1.0, 1.0)
    best_flr: tuple[dict, tuple[float, float]] | None = None
    t_grid = np.arange(2001) * 0.005
    episodes = 0

    def run(name: str, joints: list[dict], flr: dict) -> dict:
        nonlocal episodes
        episodes += 1
        res = ref.episode(name, [{**j, **flr} for j in joints], oracle_arm, [0.0] * 8, ref.step_reference(TARGET))
        out = {"cost": res.cost, "cost_per_joint": res.cost_per_joint, "diverged": res.diverged}
        if not res.diverged:
            sm = [step_metrics(t_grid[:-1], res.states[:-1, i], TARGET[i], 0.0) for i in range(2)]
            out["overshoot_pct"] = [m[0] for m in sm]
            out["settling_time_s"] = [m[1] for m in sm]
            out["peak_torque_per_joint"] = np.max(np.abs(res.torques), axis=0).tolist()
        return out

    def peak(r: dict) -> float:
        return max(r["peak_torque_per_joint"])

    def admissible(r: dict) -> bool:
        return (not r["diverged"]) and max(r["overshoot_pct"]) <= MAX_OVERSHOOT_PCT

    def packed(joints: list[dict]) -> np.ndarray:
        return ArmGains(name="pd-pd", **{k: tuple(j[k] for j in joints) for k in BOX}).to_array()

    start = time.perf_counter()
    combos = [dict(zip(GRID, c, strict=True)) for c in itertools.product(*GRID.values())]
    rho = arm_spectral_radius_batch("pd-pd", np.stack([packed([c, c]) for c in combos]), arm, TARGET, "euler")
    candidates = []
    for c, r in zip(combos, rho, strict=True):
        if r < 1.0:
            res = run("pd-pd", [dict(c), dict(c)], paper_flr)
            if admissible(res):
                candidates.append((res, c))
    if not candidates:
        raise SystemExit("no admissible grid point")
    lowest_res, lowest_c = min(candidates, key=lambda rc: rc[0]["cost"])
    lowest = lowest_res["cost"]
    res0, c0 = min(((r, c) for r, c in candidates if r["cost"] <= 1.05 * lowest), key=lambda rc: peak(rc[0]))
    grid_best = {"gains": c0, **res0}
    best: tuple[dict, list[dict]] = (res0, [dict(c0), dict(c0)])
    for _ in range(2):
        for joint, name, factor in itertools.product(range(2), BOX, (0.8, 1.25)):
            trial = [dict(j) for j in best[1]]
            trial[joint][name] = round(min(BOX[name], trial[joint][name] * factor), 3)
            if not arm_spectral_radius_batch("pd-pd", packed(trial), arm, TARGET, "euler")[0] < 1.0:
                continue
            res = run("pd-pd", trial, paper_flr)
            if admissible(res) and res["cost"] < best[0]["cost"] and peak(res) <= peak(best[0]):
                best = (res, trial)
    joints = best[1]
    scales = {}
    for s1, s2 in itertools.product(SCALES, SCALES):
        res = run("fuzzy-fuzzy", joints, scaled(s1, s2))
        scales[f"{s1},{s2}"] = {k: res.get(k) for k in ("cost", "overshoot_pct", "diverged")}
        if admissible(res) and (best_flr is None or res["cost"] < best_flr[0]["cost"]):
            best_flr = (res, (s1, s2))
    if best_flr is None:
        raise SystemExit("no admissible FLR scaling")
    flr = scaled(*best_flr[1])
    variants = {name: run(name, joints, flr) for name in ARM_CONTROLLERS}
    gains = {k: [j[k] for j in joints] for k in BOX}
    elapsed = time.perf_counter() - start
    summary = {
        "plant": "two-link", "target_rad": list(TARGET), "grid": GRID, "max_overshoot_pct": MAX_OVERSHOOT_PCT,
        "grid_points": len(combos), "grid_points_stable": int(np.sum(rho < 1.0)),
        "grid_points_admissible": len(candidates), "episodes": episodes,
        "grid_lowest_cost": {"gains": lowest_c, **lowest_res}, "grid_best": grid_best, "gains": gains,
        "flr_scales": scales, "flr_scale": list(best_flr[1]),
        "flr1": flr["flr1"], "flr2": flr["flr2"],
        "variants": variants, "wall_time_s": round(elapsed, 1),
        "note": "oracle loop in plain Python on a shared machine; the wall time is indicative only",
    }
    out_dir = ROOT / "benchmarks" / "results"
    out_dir.mkdir(exist_ok=True)
    (out_dir / "arm_default_gains.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(f"grid: {len(combos)} points, {int(np.sum(rho < 1.0))} with a stable Euler map; "
          f"{episodes} episodes in {elapsed:.1f} s")
    print(f"grid choice (shared gains): {grid_best['gains']} cost {grid_best['cost']:.4f} "
          f"(best admissible {lowest:.4f}), peak torque {peak(grid_best):.1f} N·m")
    print(f"refined: {gains}")
    print("FLR scales (s1, s2) -> fuzzy-fuzzy cost, overshoot %: "
          + "; ".join(f"{k}: {v['cost']:.3f} {np.round(v['overshoot_pct'] or [], 1).tolist()}"
                      for k, v in scales.items())
          + f"; chosen {best_flr[1]}")
    for name, r in variants.items():
        print(f"  {name:12s} cost {r['cost']:.4f} per joint {np.round(r['cost_per_joint'], 4).tolist()} "
              f"overshoot % {np.round(r.get('overshoot_pct', [np.nan]), 2).tolist()} "
              f"settling s {r.get('settling_time_s')} "
              f"peak torque {np.round(r.get('peak_torque_per_joint', []), 2).tolist()}")
    if args.write_preset:
        spec = ArmGains(name="fuzzy-fuzzy", **{k: tuple(v) for k, v in gains.items()},
                        flr1=(flr["flr1"], flr["flr1"]), flr2=(flr["flr2"], flr["flr2"]))
        lines = [
            "# Default gains of the two-link preset (docs/arm.md, \"Default gains\"), found by the grid",
            "# search of benchmarks/arm_default_gains.py: base gains per joint; FLR bounds = the paper's",
            f"# scaled by {best_flr[1][0]} (FLR1) and {best_flr[1][1]} (FLR2), on every joint.",
        ]
        lines += [f"{k} = {list(getattr(spec, k))}" for k in BOX]
        for f in ("flr1", "flr2"):
            b = getattr(spec, f)
            lines += ["", f"[{f}]", f"kp = {[list(x.kp) for x in b]}", f"kd = {[list(x.kd) for x in b]}"]
        path = ROOT / "src" / "flexjoint" / "presets" / "two-link-gains.toml"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        if ArmGains.from_mapping("fuzzy-fuzzy", tomllib.loads(path.read_text("utf-8"))) != spec:
            raise SystemExit("the written preset does not read back")
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
