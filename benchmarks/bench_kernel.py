"""Speed of the compiled simulation kernel.

What is timed (all episodes: fuzzy-fuzzy, paper gains, step reference, 10 s = 2000 Euler
steps, uniform ±10 rad/s² disturbance redrawn every Euler step, a new seed per episode):

1. ``kernel, 1 episode/call`` — the compiled batch driver (``compiled_kernel(SINGLE_LINK,
   CASCADE, "euler")``) called from Python with one pre-packed episode (B = 1): the
   compiled episode plus Numba's dispatch, on one core. Compared with the 85 µs target.
2. ``simulate_batch(B=1)`` — the public front end, ``simulate_batch(spec, seeds=s,
   disturbance="uniform", parallel=False)``: validation, packing and result objects included.
3. ``kernel, serial batch`` — one driver call over B episodes, per episode.
4. ``real-machine effects on`` — the paper's fuzzy-fuzzy episode with saturation, sensor
   noise, quantization, an input delay and a model mismatch all on, against the same episode
   with every effect off, serial, CPU time, interleaved: the ratio is compared with the 1.3×
   target. The loop is run at a 10 ms control period (1 ms Euler step) so that a one-period
   delay is 10 ms: at the paper's 50 ms period any delay destabilizes every tuned loop, and a
   diverging episode would be timed short.
5. ``plain-Python loop`` — the plain per-step loop of the same episode from
   ``tests/test_kernel.py`` (``reference_episode``, the test suite's independent oracle,
   Python floats and ``math``), with the disturbances drawn by
   ``numpy.random.default_rng(seed)``; and ``NumPy-array loop`` — the same episode with
   the state and the fuzzy rule evaluation as NumPy arrays per step
   (:func:`numpy_array_episode`). The speed-up target is checked against the faster of
   the two.
6. ``batch 1 thread`` / ``batch N threads`` — ``simulate_batch`` over B = 4096 episodes
   with ``numba.set_num_threads(1)`` and ``(N)`` (the front end runs chunks of the batch on
   that many threads; the compiled kernel releases the GIL), best of 7 runs each.
7. With ``--baseline SRC`` (the ``src`` folder of another flexjoint checkout, e.g. the
   previous kernel in a second git work tree), items 1 and 3 are also timed for that
   kernel in a subprocess, alternating with this one, so both are measured side by side.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_kernel.py            # full run (~40 s)
    PYTHONPATH=src python benchmarks/bench_kernel.py --quick    # smoke run (~8 s)
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flexjoint import Disturbance, Reference, SimConfig, paper_preset, simulate_batch
from flexjoint.controllers import CASCADE, fuzzy_domain_array
from flexjoint.kernel import SINGLE_LINK, BatchSettings, EpisodeInputs, EpisodeOutputs, compiled_kernel
from flexjoint.plant import PlantParams
from flexjoint.scenarios import Scenario
from flexjoint.simulate import CONTROL_SIGNALS

ROOT = Path(__file__).resolve().parents[1]
TARGET_EPISODE_US = 85.0
TARGET_SPEEDUP_NUMPY = 100.0
TARGET_SPEEDUP_THREADS = 1.8
TARGET_EFFECTS_RATIO = 1.3
#: Every real-machine effect on (item 4): one control period of delay (10 ms at EFFECTS_CONFIG).
ALL_EFFECTS = Scenario(torque_limit=250.0, sensor_noise=(1e-3, 1e-2, 1e-3, 1e-2), quantization=2 * math.pi / 4096,
                       delay=1, model_scale={"m": 1.1, "I_l": 0.9, "k": 0.9})
#: The time grid of item 4: 10 ms control period, 1 ms Euler step, 10 s.
EFFECTS_CONFIG = SimConfig(dt=0.001, control_period=0.01)


def load_oracle():
    """Import the independent reference loop from tests/test_kernel.py."""
    path = ROOT / "tests" / "test_kernel.py"
    spec = importlib.util.spec_from_file_location("flexjoint_test_kernel_oracle", path)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


class Packed:
    """A pre-packed batch of B episodes for the compiled driver (record off)."""

    def __init__(self, B: int, first_seed: int = 0, spec=None, scenario: Scenario | None = None,
                 config: SimConfig | None = None) -> None:
        spec = spec or paper_preset("fuzzy-fuzzy")
        cfg = config or SimConfig()
        sc = scenario or Scenario()
        nominal = PlantParams().to_array()[None, :]
        seeds = np.arange(first_seed, first_seed + B, dtype=np.int64)
        true, model, effects = sc.pack(nominal, seeds, cfg)
        self.B = B
        self.inp = EpisodeInputs(
            variant=np.array([CASCADE.variant(spec.name)], dtype=np.int64), params=spec.to_array()[None, :],
            plant=np.ascontiguousarray(true), model=np.ascontiguousarray(model), x0=np.zeros((1, 4)),
            seed=seeds.astype(np.uint64), ref=Reference("step").to_array()[None, None, :],
            effects=np.ascontiguousarray(effects),
        )
        self.cfg = BatchSettings(
            dist=Disturbance("uniform").to_array(), aux=fuzzy_domain_array(cfg.e_domain, cfg.de_domain),
            dt=cfg.dt, spc=cfg.steps_per_control, n_control=cfg.n_control, integrator=0,
            limit=cfg.divergence_limit, record=False,
        )
        self.out = EpisodeOutputs(
            cost=np.empty(B), diverged=np.zeros(B, dtype=np.bool_), n_control_done=np.zeros(B, dtype=np.int64),
            n_states=np.zeros(B, dtype=np.int64), final_state=np.empty((B, 4)), peak_torque=np.zeros(B),
            effort=np.zeros(B), energy=np.zeros(B), rec_x=np.zeros((1, 1, 4)),
            rec_c=np.zeros((1, 1, len(CONTROL_SIGNALS))), rec_d=np.zeros((1, 1, 2)),
        )
        self.kernel = compiled_kernel(SINGLE_LINK, CASCADE, "euler")

    def run(self) -> None:
        self.kernel(self.inp, self.cfg, self.out)

    @property
    def cost(self) -> np.ndarray:
        return self.out.cost


def best_of(repeats: int, fn, clock=time.perf_counter) -> float:
    """Best time (s, by ``clock``) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


def time_single_kernel(calls: int, repeats: int) -> float:
    one = Packed(1)

    def loop() -> None:
        for i in range(calls):
            one.inp.seed[0] = i
            one.run()

    return best_of(repeats, loop) / calls


def time_effects(B: int, repeats: int) -> tuple[float, float, float]:
    """Serial per-episode CPU time with every effect off and on, and the diverged fraction (item 4)."""
    off, on = Packed(B, config=EFFECTS_CONFIG), Packed(B, scenario=ALL_EFFECTS, config=EFFECTS_CONFIG)
    off.run()
    on.run()
    t_off = t_on = math.inf
    for _ in range(repeats):  # interleaved, CPU time: robust to other load
        t_off = min(t_off, best_of(1, off.run, time.process_time))
        t_on = min(t_on, best_of(1, on.run, time.process_time))
    return t_off / B, t_on / B, float(np.mean(on.out.diverged))


def time_front_end(calls: int, repeats: int) -> float:
    spec = paper_preset("fuzzy-fuzzy")

    def loop() -> None:
        for i in range(calls):
            simulate_batch(spec, seeds=i, disturbance="uniform", parallel=False)

    return best_of(repeats, loop) / calls


def time_numpy_loop(oracle, episodes: int) -> tuple[float, float]:
    gains = {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636,
             "flr1": {"kp": (15.27, -11.61), "kd": (0.1, -3.228)},
             "flr2": {"kp": (2.997, -16.94), "kd": (0.9537, -0.1)}}
    plant = PlantParams().to_dict()
    costs = []
    t0 = time.perf_counter()
    for seed in range(episodes):
        d = np.random.default_rng(seed).uniform(-10, 10, size=(2000, 2))
        res = oracle.reference_episode("fuzzy-fuzzy", gains, plant, (0, 0, 0, 0),
                                       oracle.ref_step, d)
        costs.append(res.cost)
    per = (time.perf_counter() - t0) / episodes
    # sanity: the loop computes the same episodes as the kernel
    check = Packed(episodes)
    check.run()
    err = float(np.max(np.abs(check.cost - np.array(costs)) / np.abs(check.cost)))
    return per, err


def numpy_array_episode(oracle, d: np.ndarray) -> float:
    """The same fuzzy-fuzzy episode with NumPy arrays per step (state, membership, rules).

    Written here for timing only, from docs/method.md (the rule tables come from the test
    oracle): ``x`` is a length-4 array updated by array arithmetic, and each FLR is
    ``outer(mu_e, mu_de)`` against the singleton matrices. Returns the cost J.
    """
    p = PlantParams()
    kp_table, kd_table = np.array(oracle.KP_TABLE), np.array(oracle.KD_TABLE)
    terms = np.arange(5)

    def flr(e, de, kp_b, kd_b):
        def grades(v, lo, hi):
            w = (hi - lo) / 4.0
            return np.maximum(0.0, 1.0 - np.abs(np.clip(v, lo, hi) - (lo + terms * w)) / w)

        weights = np.outer(grades(e, -np.pi, np.pi), grades(de, -5.0, 5.0))
        c_kp = kp_b[0] + kp_table * (kp_b[1] - kp_b[0]) / 4.0
        c_kd = kd_b[0] + kd_table * (kd_b[1] - kd_b[0]) / 4.0
        total = weights.sum()
        return (weights * c_kp).sum() / total, (weights * c_kd).sum() / total

    mgl = p.m * p.g * p.l
    a = np.array([[0.0, 1.0, 0.0, 0.0], [-p.k / p.I_l, 0.0, p.k / p.I_l, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [p.k / p.I_m, 0.0, -p.k / p.I_m, -p.mu / p.I_m]])
    x = np.zeros(4)
    cost, j = 0.0, 0
    for n in range(200):
        x1d = 1.0 if n * 0.05 < 10.0 else 0.0
        e1, e2 = x1d - x[0], -x[1]
        cost += abs(e1)
        dkp1, dkd1 = flr(e1, e2, (15.27, -11.61), (0.1, -3.228))
        u_pd1 = (52.19 + dkp1) * e1 + (10.18 + dkd1) * e2
        x3d = u_pd1 * p.I_l / p.k + x[0] + mgl * np.cos(x[0]) / p.k
        e3, e4 = x3d - x[2], -x[3]
        dkp2, dkd2 = flr(e3, e4, (2.997, -16.94), (0.9537, -0.1))
        u = (144.5 + dkp2) * e3 + (8.636 + dkd2) * e4 + u_pd1 * p.I_l + mgl * np.cos(x[0])
        for _ in range(10):
            f = a @ x
            f[1] += -(mgl / p.I_l) * np.cos(x[0]) + d[j, 0]
            f[3] += u / p.I_m + d[j, 1]
            x = x + 0.005 * f
            j += 1
    return cost


def time_numpy_array_loop(oracle, episodes: int) -> tuple[float, float]:
    costs = []
    t0 = time.perf_counter()
    for seed in range(episodes):
        d = np.random.default_rng(seed).uniform(-10, 10, size=(2000, 2))
        costs.append(numpy_array_episode(oracle, d))
    per = (time.perf_counter() - t0) / episodes
    check = Packed(episodes)
    check.run()
    err = float(np.max(np.abs(check.cost - np.array(costs)) / np.abs(check.cost)))
    return per, err


def time_batches(B: int, thread_counts: tuple[int, ...], repeats: int) -> list[tuple[float, float]]:
    """Best wall time of a threaded ``simulate_batch`` per thread count, and CPU time / wall time.

    Each thread count is timed in its own block of ``repeats`` runs after one warm-up run;
    the best run of each block is kept.
    """
    spec = paper_preset("fuzzy-fuzzy")
    seeds = np.arange(B)
    best = [(math.inf, math.nan) for _ in thread_counts]
    try:
        for k, threads in enumerate(thread_counts):
            numba.set_num_threads(threads)
            simulate_batch(spec, seeds=seeds, disturbance="uniform")
            for _ in range(repeats):
                c0, w0 = time.process_time(), time.perf_counter()
                simulate_batch(spec, seeds=seeds, disturbance="uniform")
                wall = time.perf_counter() - w0
                if wall < best[k][0]:
                    best[k] = (wall, (time.process_time() - c0) / wall)
        return best
    finally:
        numba.set_num_threads(1)


#: Timing snippet for the previous kernel API (``run_batch_serial`` with 22 positional arrays).
_BASELINE_SNIPPET = r"""
import json, sys, time
import numpy as np
from flexjoint import paper_preset, SimConfig, Reference, Disturbance
from flexjoint.plant import PlantParams
from flexjoint.controllers import fuzzy_domain_array
from flexjoint.kernel import run_batch_serial, N_CONTROL_SIGNALS
B, calls, repeats = (int(v) for v in sys.argv[1:4])
spec = paper_preset("fuzzy-fuzzy")
def pack(b):
    return [np.full(b, spec.mode, dtype=np.int64), np.tile(spec.to_array(), (b, 1)),
            np.tile(PlantParams().to_array(), (b, 1)), fuzzy_domain_array(), np.zeros((b, 4)),
            np.arange(b, dtype=np.uint64), Reference("step").to_array(), Disturbance("uniform").to_array(),
            0.005, 10, 200, 0, 1e6, False, np.zeros((1, 1, 4)), np.zeros((1, 1, N_CONTROL_SIGNALS)),
            np.zeros((1, 1, 2)), np.empty(b), np.zeros(b, dtype=np.bool_), np.zeros(b, dtype=np.int64),
            np.zeros(b, dtype=np.int64), np.empty((b, 4))]
big, one = pack(B), pack(1)
run_batch_serial(*big); run_batch_serial(*one)
def best(fn):
    ts = []
    for _ in range(repeats):
        t0 = time.process_time(); fn(); ts.append(time.process_time() - t0)
    return min(ts)
def loop():
    for i in range(calls):
        one[5][0] = i
        run_batch_serial(*one)
print(json.dumps({"serial": best(lambda: run_batch_serial(*big)) / B, "single": best(loop) / calls}))
"""


#: Timing snippet for a baseline with the reshaped kernel API (``compiled_kernel`` and the packed
#: episode spec): this file's :class:`Packed`, imported with the baseline's flexjoint.
_BASELINE_SNIPPET_SPEC = r"""
import importlib.util, json, sys, time
spec = importlib.util.spec_from_file_location("bench_kernel_baseline", sys.argv[4])
mod = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = mod
spec.loader.exec_module(mod)
B, calls, repeats = (int(v) for v in sys.argv[1:4])
big, one = mod.Packed(B), mod.Packed(1)
big.run(); one.run()
def loop():
    for i in range(calls):
        one.inp.seed[0] = i
        one.run()
print(json.dumps({"serial": mod.best_of(repeats, big.run, time.process_time) / B,
                  "single": mod.best_of(repeats, loop, time.process_time) / calls}))
"""


def time_baseline(src: str, B: int, calls: int, repeats: int, rounds: int) -> tuple[dict, dict]:
    """Per-episode CPU times of this kernel and of the kernel in ``src``, alternating ``rounds`` times.

    A baseline with the reshaped kernel (``compiled_kernel``) runs this file's :class:`Packed`;
    an older one the ``run_batch_serial`` snippet.
    """
    env = {**os.environ, "PYTHONPATH": src}
    reshaped = "def compiled_kernel" in (Path(src) / "flexjoint" / "kernel.py").read_text(encoding="utf-8")
    snippet = [_BASELINE_SNIPPET_SPEC, str(B), str(calls), str(repeats), str(Path(__file__).resolve())] \
        if reshaped else [_BASELINE_SNIPPET, str(B), str(calls), str(repeats)]
    mine = Packed(B)
    one = Packed(1)
    mine.run()
    ours: dict[str, float] = {"serial": math.inf, "single": math.inf}
    theirs: dict[str, float] = {"serial": math.inf, "single": math.inf}

    def loop() -> None:
        for i in range(calls):
            one.inp.seed[0] = i
            one.run()

    for _ in range(rounds):
        ours["serial"] = min(ours["serial"], best_of(repeats, mine.run, time.process_time) / B)
        ours["single"] = min(ours["single"], best_of(repeats, loop, time.process_time) / calls)
        out = subprocess.run([sys.executable, "-c", *snippet], env=env, capture_output=True, text=True, check=True)
        got = json.loads(out.stdout.strip().splitlines()[-1])
        theirs = {k: min(theirs[k], got[k]) for k in theirs}
    return ours, theirs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fast smoke run (fewer repetitions)")
    ap.add_argument("--batch", type=int, default=4096, help="episodes in the threaded batch")
    ap.add_argument("--threads", type=int, default=min(2, numba.config.NUMBA_NUM_THREADS),
                    help="threads for the parallel batch")
    ap.add_argument("--baseline", default=None, metavar="SRC",
                    help="the src folder of a checkout with the previous kernel, timed side by side")
    args = ap.parse_args(argv)
    quick = args.quick
    calls, repeats = (200, 3) if quick else (2000, 7)
    fe_calls = 50 if quick else 500
    numpy_episodes = 3 if quick else 20
    batch_repeats = 2 if quick else 7
    B = min(args.batch, 512) if quick else args.batch

    numba.set_num_threads(1)
    t0 = time.perf_counter()
    Packed(1).run()  # compile or load from cache
    simulate_batch(paper_preset("fuzzy-fuzzy"), disturbance="uniform", parallel=False)
    warm = time.perf_counter() - t0
    oracle = load_oracle()

    single = time_single_kernel(calls, repeats)
    front = time_front_end(fe_calls, repeats)
    serial_batch = Packed(B)
    serial = best_of(batch_repeats, serial_batch.run) / B
    eff_off, eff_on, eff_div = time_effects(min(B, 512), batch_repeats)
    numpy_loop, numpy_err = time_numpy_loop(oracle, numpy_episodes)
    array_loop, array_err = time_numpy_array_loop(oracle, max(2, numpy_episodes // 4))
    (one_thread, usage_1), (n_thread, usage_n) = time_batches(B, (1, args.threads), batch_repeats)

    us = 1e6
    rows = [
        ("kernel, 1 episode/call (compiled driver, B=1)", single * us, "µs/episode"),
        ("simulate_batch(B=1, parallel=False)", front * us, "µs/episode"),
        (f"kernel, serial batch (B={B})", serial * us, "µs/episode"),
        ("fuzzy-fuzzy at Tc = 10 ms, every effect off (CPU time)", eff_off * us, "µs/episode"),
        ("fuzzy-fuzzy at Tc = 10 ms, every effect on (CPU time)", eff_on * us,
         f"µs/episode  ({100 * eff_div:.0f} % diverged)"),
        ("plain-Python per-step loop (tests/test_kernel.py)", numpy_loop * us, "µs/episode"),
        ("NumPy-array per-step loop (numpy_array_episode)", array_loop * us, "µs/episode"),
        (f"batch B={B}, 1 thread (simulate_batch)", one_thread * 1e3,
         f"ms/batch  (CPU/wall {usage_1:.2f})"),
        (f"batch B={B}, {args.threads} threads (simulate_batch)", n_thread * 1e3,
         f"ms/batch  (CPU/wall {usage_n:.2f})"),
    ]
    if args.baseline:
        ours, theirs = time_baseline(args.baseline, min(B, 2048), calls // 4, repeats, 2 if quick else 4)
        rows += [
            ("this kernel, serial batch (CPU time, alternating)", ours["serial"] * us, "µs/episode"),
            ("baseline kernel, serial batch (CPU time)", theirs["serial"] * us,
             f"µs/episode  (this / baseline {ours['serial'] / theirs['serial']:.3f})"),
            ("this kernel, 1 episode/call (CPU time)", ours["single"] * us, "µs/episode"),
            ("baseline kernel, 1 episode/call (CPU time)", theirs["single"] * us,
             f"µs/episode  (this / baseline {ours['single'] / theirs['single']:.3f})"),
        ]
    print(f"flexjoint kernel benchmark{' (--quick)' if quick else ''}: fuzzy-fuzzy, 10 s episode, "
          "uniform disturbance redrawn every Euler step")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}, compile/cache load {warm:.1f} s")
    if load > 1.0:
        print("warning: the machine is busy; timings (the thread speed-up above all) are pessimistic")
    print()
    width = max(len(r[0]) for r in rows)
    for name, value, unit in rows:
        print(f"  {name:<{width}}  {value:12.1f} {unit}")
    print()
    speed_numpy = min(numpy_loop, array_loop) / single  # the faster of the two loops
    speed_threads = one_thread / n_thread
    checks = [
        ("single episode", f"{single * us:.1f} µs", f"<= {TARGET_EPISODE_US:.0f} µs",
         single * us <= TARGET_EPISODE_US),
        ("faster loop / kernel", f"{speed_numpy:.0f}x", f">= {TARGET_SPEEDUP_NUMPY:.0f}x",
         speed_numpy >= TARGET_SPEEDUP_NUMPY),
        (f"1 thread / {args.threads} threads", f"{speed_threads:.2f}x",
         f">= {TARGET_SPEEDUP_THREADS}x", speed_threads >= TARGET_SPEEDUP_THREADS),
        ("effects on / off", f"{eff_on / eff_off:.2f}x", f"<= {TARGET_EFFECTS_RATIO}x",
         eff_on / eff_off <= TARGET_EFFECTS_RATIO and eff_div == 0.0),
    ]
    for name, value, target, ok in checks:
        print(f"  {name:<24} {value:>10}   target {target:<10} {'ok' if ok else 'MISSED'}")
    print(f"\n  loops vs kernel cost, max relative difference: plain Python {numpy_err:.1e}, "
          f"NumPy arrays {array_err:.1e}")
    print("\nrerun: PYTHONPATH=src python benchmarks/bench_kernel.py" + (" --quick" if quick else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
