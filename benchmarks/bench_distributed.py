"""Throughput of ``flexjoint sweep`` on the execution layer, and a projection to many machines.

The sweep: pd-pd, paper gains, a ``kp1 × kd1`` grid (``kp1`` 20 … 150, ``kd1`` 2 … 30,
about a third of it diverges), 10 s episodes (paper's Euler), no disturbance, the sweep's
columns ``cost, diverged, peak_torque``; ``--episodes`` episodes (default 10⁶).

Measured, one after the other in one run (each a full ``run_sweep`` without an output
file: inputs built in this process, chunks run, results assembled):

1. in-process, ``numba.set_num_threads(1)`` and ``(2)``;
2. ``local:1`` and ``local:2`` (LocalCluster of single-threaded worker processes; start-up
   timed apart); the speed-up of ``local:2`` over ``local:1`` (target ≥ 1.7× here);
3. in-process, 1 thread, ``cost, diverged`` only — the price of the ``peak_torque`` column
   (the kernel reports it, so this should be the same as item 1);
4. per-task overhead on ``local:2``: the median round trip of a one-episode chunk, minus
   one episode, and the scheduler's rate on trivial tasks;
5. what stays in the client: building chunk inputs, and writing the Parquet file.

Every target's table is checked to be bit-identical to the first. From the measured
per-task overhead ``t_o``, episode cost ``t_ep`` (``local:2``'s, per slot) and the
client's serial costs, the script projects the throughput of 10 and 100 machines of two
task slots each (a model, stated as such; see docs/distributed.md).

Run from the repository root (the machine should be idle; the script prints the load)::

    PYTHONPATH=src python benchmarks/bench_distributed.py                    # 10⁶ episodes
    PYTHONPATH=src python benchmarks/bench_distributed.py --episodes 100000  # shorter

Writes ``benchmarks/results/distributed.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numba
import numpy as np

from flexjoint import SimConfig
from flexjoint.execution import Executor, choose_chunk_size, warm_up
from flexjoint.sweep import GridAxis, SweepDefinition, SweepSource, run_sweep, write_table

OUT = Path(__file__).resolve().parent / "results" / "distributed.json"
TARGET_SPEEDUP = 1.7
#: Projection: machines of this many task slots, and the network the scheduler talks over.
SLOTS_PER_MACHINE = 2
NETWORK_BYTES_PER_S = 125e6  # 1 Gbit/s


def definition(episodes: int) -> SweepDefinition:
    n0 = max(1, round(math.sqrt(episodes)))
    n1 = max(1, episodes // n0)
    return SweepDefinition(controller="pd-pd", grid=(GridAxis("kp1", 20.0, 150.0, n0),
                                                     GridAxis("kd1", 2.0, 30.0, n1)))


def timed_sweep(defn: SweepDefinition, scheduler) -> tuple[float, object]:
    t0 = time.perf_counter()
    res = run_sweep(defn, None, scheduler=scheduler)
    return time.perf_counter() - t0, res


def chunk_round_trip(ex: Executor, source: SweepSource, repeats: int = 30) -> tuple[float, float]:
    """Median round trip of a one-episode chunk and median in-worker time of it, s."""
    trips, inside = [], []
    for i in range(repeats):
        t0 = time.perf_counter()
        (chunk,) = ex.stream(source, source.shared, outputs=("cost", "diverged", "peak_torque"),
                             chunk_size=1, ranges=[(i, i + 1)])
        trips.append(time.perf_counter() - t0)
        inside.append(chunk.compute_s)
    return statistics.median(trips), statistics.median(inside)


def scheduler_rate(ex: Executor, n: int = 400) -> float:
    """Trivial tasks per second through the scheduler (all submitted at once)."""
    t0 = time.perf_counter()
    ex.run_tasks([partial(int, 0)] * n)
    return n / (time.perf_counter() - t0)


def client_costs(defn: SweepDefinition, chunk: int) -> dict:
    """Per-episode time of what only the client does: cut inputs, and write the table."""
    source = SweepSource(defn)
    n = len(source)
    t0 = time.perf_counter()
    nbytes = 0
    for a in range(0, n, chunk):
        part = source.slice(a, min(n, a + chunk))
        nbytes += sum(getattr(v, "nbytes", 0) for v in part.values())
    t_slice = (time.perf_counter() - t0) / n
    res = run_sweep(SweepDefinition(controller="pd-pd", grid=defn.grid, config=SimConfig(duration=0.05)))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.parquet"
        writes = []
        for _ in range(3):  # the first one also imports pyarrow
            t0 = time.perf_counter()
            write_table(res, path, "parquet")
            writes.append(time.perf_counter() - t0)
        t_write = min(writes) / n
        file_bytes = path.stat().st_size
    return {"slice_s_per_episode": t_slice, "write_s_per_episode": t_write,
            "input_bytes_per_episode": nbytes / n, "output_bytes_per_episode": 17.0,
            "file_bytes_per_episode": file_bytes / n}


def projection(n: int, machines: int, t_o: float, t_ep: float, t_task_sched: float, client: dict,
               startup_s: float) -> dict:
    """Modelled wall time of ``n`` episodes on ``machines`` × SLOTS_PER_MACHINE slots."""
    slots = machines * SLOTS_PER_MACHINE
    c = choose_chunk_size(n, slots, t_o, t_ep).chunk_size
    tasks = math.ceil(n / c)
    compute = math.ceil(tasks / slots) * (c * t_ep + t_o)  # waves of equal chunks
    scheduler = tasks * t_task_sched
    network = n * (client["input_bytes_per_episode"] + client["output_bytes_per_episode"]) * 2 / NETWORK_BYTES_PER_S
    serial = n * (client["slice_s_per_episode"] + client["write_s_per_episode"])
    wall = max(compute, scheduler, network) + serial + startup_s
    return {"machines": machines, "slots": slots, "chunk_size": c, "tasks": tasks, "compute_s": compute,
            "scheduler_s": scheduler, "network_s": network, "client_serial_s": serial, "startup_s": startup_s,
            "wall_s": wall, "episodes_per_s": n / wall, "bound": max(
                ("compute", compute), ("scheduler", scheduler), ("network", network), key=lambda kv: kv[1])[0]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1_000_000)
    ap.add_argument("--output", default=str(OUT))
    args = ap.parse_args(argv)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cpus = os.cpu_count()
    print(f"{platform.processor() or platform.machine()}, {cpus} CPUs, load average {load:.2f}", flush=True)
    if load > 0.5 * (cpus or 1):
        print("warning: the machine is busy; these numbers are not an idle-machine measurement", flush=True)
    defn = definition(args.episodes)
    n = defn.n_episodes
    print(f"pd-pd sweep, {n} episodes ({defn.grid[0].count} × {defn.grid[1].count})", flush=True)
    warm_up()
    numba.set_num_threads(1)
    run_sweep(definition(300), None)  # warm the threaded kernel and the sweep path
    rows, first = [], None

    def record(label: str, wall: float, res, startup: float | None = None) -> None:
        nonlocal first
        same = True
        if first is None:
            first = res
        else:
            same = all(np.array_equal(first.table[k], res.table[k]) for k in first.table)
        s = res.sizing
        rows.append({"target": label, "wall_s": wall, "episodes_per_s": n / wall, "startup_s": startup,
                     "chunk_size": s.chunk_size, "chunk_rule": s.rule, "task_overhead_s": s.task_overhead_s,
                     "episode_cost_s": s.episode_cost_s, "identical": same})
        print(f"  {label:28s} {n / wall:10.0f} episodes/s  ({wall:.2f} s; chunk {s.chunk_size} [{s.rule}], "
              f"t_o {1e3 * (s.task_overhead_s or 0):.2f} ms, t_ep {1e6 * (s.episode_cost_s or 0):.1f} µs)"
              f"{'' if same else '  NOT IDENTICAL'}", flush=True)

    for threads in (1, 2):
        numba.set_num_threads(threads)
        wall, res = timed_sweep(defn, None)
        record(f"in-process, {threads} thread{'s' if threads > 1 else ''}", wall, res)
    numba.set_num_threads(1)
    extra: dict = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        with Executor(f"local:{workers}") as ex:
            startup = time.perf_counter() - t0
            wall, res = timed_sweep(defn, ex)
            record(f"local:{workers}", wall, res, startup)
            if workers == 2:
                source = SweepSource(defn)
                trip, inside = chunk_round_trip(ex, source)
                extra = {"round_trip_s": trip, "one_episode_in_worker_s": inside,
                         "scheduler_tasks_per_s": scheduler_rate(ex), "startup_s": startup}
    t0 = time.perf_counter()
    with Executor(None) as ex:
        source = SweepSource(defn)
        bare = ex.run_episodes(source, source.shared, outputs=("cost", "diverged"))
    bare_wall = time.perf_counter() - t0
    same = np.array_equal(bare["cost"], first.table["cost"]) and np.array_equal(bare["diverged"],
                                                                                first.table["diverged"])
    print(f"  {'in-process, 1 thread, no peak_torque':28s} {n / bare_wall:10.0f} episodes/s  ({bare_wall:.2f} s)"
          f"{'' if same else '  NOT IDENTICAL'}", flush=True)
    rows.append({"target": "in-process, 1 thread, cost and diverged only", "wall_s": bare_wall,
                 "episodes_per_s": n / bare_wall, "identical": same})
    by = {r["target"]: r for r in rows}
    speedup = by["local:1"]["wall_s"] / by["local:2"]["wall_s"]
    local2 = by["local:2"]
    t_ep_slot = local2["episode_cost_s"]
    t_o = max(extra["round_trip_s"] - t_ep_slot, 0.0)
    t_sched = 1.0 / extra["scheduler_tasks_per_s"]
    client = client_costs(defn, local2["chunk_size"])
    print(f"speed-up local:2 / local:1: {speedup:.2f}× (target ≥ {TARGET_SPEEDUP}×"
          f"{', met' if speedup >= TARGET_SPEEDUP else ', NOT met'})")
    print(f"per-task overhead (local:2): one-episode chunk round trip {1e3 * extra['round_trip_s']:.2f} ms "
          f"(in the worker {1e3 * extra['one_episode_in_worker_s']:.2f} ms) -> t_o = {1e3 * t_o:.2f} ms; "
          f"scheduler {extra['scheduler_tasks_per_s']:.0f} trivial tasks/s")
    print(f"client, per episode: inputs {1e6 * client['slice_s_per_episode']:.2f} µs "
          f"({client['input_bytes_per_episode']:.0f} B), Parquet {1e6 * client['write_s_per_episode']:.2f} µs")
    proj = [projection(n, m, t_o, t_ep_slot, t_sched, client, extra["startup_s"]) for m in (1, 10, 100)]
    print(f"PROJECTION (a model, not a measurement) for {n} episodes, {SLOTS_PER_MACHINE} slots per machine, "
          f"t_ep = {1e6 * t_ep_slot:.1f} µs, t_o = {1e3 * t_o:.2f} ms, 1 Gbit/s to the scheduler:")
    for p in proj:
        print(f"  {p['machines']:4d} machines: {p['episodes_per_s']:10.0f} episodes/s, {p['wall_s']:.2f} s "
              f"(compute {p['compute_s']:.2f} s, scheduler {p['scheduler_s']:.2f} s, network {p['network_s']:.2f} s, "
              f"client {p['client_serial_s']:.2f} s, start-up {p['startup_s']:.1f} s; chunk {p['chunk_size']}, "
              f"bound by {p['bound']})")
    out = {"episodes": n, "load_average": load, "cpus": cpus, "rows": rows, "speedup_local2_over_local1": speedup,
           "per_task": {**extra, "task_overhead_s": t_o, "scheduler_task_s": t_sched}, "client": client,
           "projection": proj, "projection_assumptions": {
               "slots_per_machine": SLOTS_PER_MACHINE, "network_bytes_per_s": NETWORK_BYTES_PER_S,
               "episode_cost_s": t_ep_slot, "note": "model from the measured costs; not a measurement"}}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.output}")
    return 0 if all(r.get("identical", True) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
