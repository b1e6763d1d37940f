"""Speed of the two-link arm in the batch kernel, side by side with the single link.

What is timed (every episode: fuzzy-fuzzy, 10 s = 2000 Euler steps of 5 ms, 200 control steps,
the uniform ±10 rad/s² disturbance redrawn every Euler step, a new seed per episode; CPU time
of the calling thread, best of several blocks, the two plants alternating block by block so
that both see the same machine load):

1. ``kernel, 1 episode/call`` — the compiled batch driver with one pre-packed episode (B = 1):
   the single link (``compiled_kernel(SINGLE_LINK, CASCADE, "euler")``, the paper's gains)
   and the two-link arm (``compiled_kernel(arm_plant_family(2), arm_controller_family(2),
   "euler")``, the preset's default gains, the documented step to (1.0, 0.5) rad);
2. ``kernel, serial batch`` — one driver call over B episodes, per episode;
3. ``simulate_batch(B=1)`` — the public front end for each.

The target: the two-link episode costs at most 4× the single-link one (item 1).

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_arm.py            # full run
    PYTHONPATH=src python benchmarks/bench_arm.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flexjoint import Disturbance, Reference, SimConfig, paper_preset, simulate_batch
from flexjoint.arm import ArmGains, ArmParams
from flexjoint.arm.kernel import arm_controller_family, arm_plant_family
from flexjoint.arm.simulate import ARM_PLANT_SIGNALS, arm_default_targets
from flexjoint.controllers import CASCADE, fuzzy_domain_array
from flexjoint.kernel import SINGLE_LINK, BatchSettings, EpisodeInputs, EpisodeOutputs, compiled_kernel
from flexjoint.plant import PlantParams
from flexjoint.simulate import CONTROL_SIGNALS

TARGET_RATIO = 4.0
EFFECTS_OFF = [math.inf, math.inf, 0.0, 0.0]


class Packed:
    """A pre-packed batch of B episodes of one plant for the compiled driver (record off)."""

    def __init__(self, plant: str, B: int) -> None:
        cfg = SimConfig()
        seeds = np.arange(B, dtype=np.uint64)
        if plant == "single":
            spec = paper_preset("fuzzy-fuzzy")
            p = PlantParams().to_array()[None, :]
            n, params, ref = 1, spec.to_array()[None, :], Reference("step").to_array()[None, None, :]
            cols = len(CONTROL_SIGNALS)
            self.kernel = compiled_kernel(SINGLE_LINK, CASCADE, "euler")
        else:
            arm = ArmParams.preset("two-link")
            n = arm.n
            p = arm.to_array()[None, :]
            params = ArmGains.preset("fuzzy-fuzzy").to_array()[None, :]
            ref = np.stack([Reference("step", amplitude=a).to_array() for a in arm_default_targets(n)])[None]
            fam = arm_controller_family(n)
            cols = (len(ARM_PLANT_SIGNALS) + len(fam.signal_names)) * n
            self.kernel = compiled_kernel(arm_plant_family(n), fam, "euler")
        nx = 4 * n
        self.B = B
        self.inp = EpisodeInputs(
            variant=np.array([CASCADE.variant("fuzzy-fuzzy")], dtype=np.int64), params=params, plant=p, model=p,
            x0=np.zeros((1, nx)), seed=seeds, ref=np.ascontiguousarray(ref),
            effects=np.array([EFFECTS_OFF + [0.0] * nx]),
        )
        self.cfg = BatchSettings(
            dist=Disturbance("uniform").to_array(), aux=fuzzy_domain_array(cfg.e_domain, cfg.de_domain),
            dt=cfg.dt, spc=cfg.steps_per_control, n_control=cfg.n_control, integrator=0,
            limit=cfg.divergence_limit, record=False,
        )
        self.out = EpisodeOutputs(
            cost=np.empty(B), diverged=np.zeros(B, dtype=np.bool_), n_control_done=np.zeros(B, dtype=np.int64),
            n_states=np.zeros(B, dtype=np.int64), final_state=np.empty((B, nx)), peak_torque=np.zeros(B),
            effort=np.zeros(B), energy=np.zeros(B), rec_x=np.zeros((1, 1, nx)), rec_c=np.zeros((1, 1, cols)),
            rec_d=np.zeros((1, 1, 2 * n)),
        )

    def run(self) -> None:
        self.kernel(self.inp, self.cfg, self.out)


def best_of(repeats: int, fn) -> float:
    """Best CPU time (s) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def per_episode_single(packed: Packed, calls: int, repeats: int) -> float:
    def loop() -> None:
        for i in range(calls):
            packed.inp.seed[0] = i
            packed.run()

    return best_of(repeats, loop) / calls


def per_episode_front(plant: str, calls: int, repeats: int) -> float:
    if plant == "single":
        spec, kw = paper_preset("fuzzy-fuzzy"), {}
    else:
        spec, kw = ArmGains.preset("fuzzy-fuzzy"), {"plant": ArmParams.preset("two-link")}

    def loop() -> None:
        for i in range(calls):
            simulate_batch(spec, seeds=i, disturbance="uniform", parallel=False, **kw)

    return best_of(repeats, loop) / calls


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fast smoke run (fewer repetitions)")
    ap.add_argument("--batch", type=int, default=1024, help="episodes of the serial batch")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args(argv)
    calls, repeats, rounds = (100, 3, 2) if args.quick else (400, 5, 4)
    fe_calls = 30 if args.quick else 200
    B = min(args.batch, 256) if args.quick else args.batch
    numba.set_num_threads(1)
    t0 = time.perf_counter()
    one = {k: Packed(k, 1) for k in ("single", "two-link")}
    big = {k: Packed(k, B) for k in ("single", "two-link")}
    for k in one:
        one[k].run()
        big[k].run()
        per_episode_front(k, 1, 1)
    warm = time.perf_counter() - t0
    res: dict[str, dict[str, float]] = {k: {"single": math.inf, "serial": math.inf, "front": math.inf}
                                        for k in one}
    for _ in range(rounds):  # alternate the plants so both see the same load
        for k in one:
            res[k]["single"] = min(res[k]["single"], per_episode_single(one[k], calls, repeats))
            res[k]["serial"] = min(res[k]["serial"], best_of(repeats, big[k].run) / B)
            res[k]["front"] = min(res[k]["front"], per_episode_front(k, fe_calls, repeats))
    ratio = {m: res["two-link"][m] / res["single"][m] for m in ("single", "serial", "front")}
    us = 1e6
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"flexjoint arm benchmark{' (--quick)' if args.quick else ''}: fuzzy-fuzzy, 10 s episode, uniform "
          "disturbance redrawn every Euler step; CPU time per episode, best of blocks, plants alternating")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}, compile/cache load {warm:.1f} s")
    if load > 1.0:
        print("warning: the machine is busy; the absolute times are pessimistic (the ratios less so)")
    print()
    rows = [("kernel, 1 episode/call (B=1)", "single"), (f"kernel, serial batch (B={B})", "serial"),
            ("simulate_batch(B=1, parallel=False)", "front")]
    for label, key in rows:
        print(f"  {label:<38} single link {res['single'][key] * us:9.1f} µs   two-link arm "
              f"{res['two-link'][key] * us:9.1f} µs   ratio {ratio[key]:5.2f}")
    ok = ratio["single"] <= TARGET_RATIO
    print(f"\n  two-link / single-link episode {ratio['single']:.2f}x   target <= {TARGET_RATIO:g}x "
          f"{'ok' if ok else 'MISSED'}")
    print("\nrerun: PYTHONPATH=src python benchmarks/bench_arm.py" + (" --quick" if args.quick else ""))
    if args.json is not None:
        args.json.write_text(json.dumps({
            "per_episode_us": {k: {m: v * us for m, v in r.items()} for k, r in res.items()},
            "ratio": ratio, "target_ratio": TARGET_RATIO, "load_average": load, "quick": args.quick,
            "python": platform.python_version(), "numba": numba.__version__,
        }, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
