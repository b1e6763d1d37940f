"""The execution layer: chunking, targets, bit-identity, faults (``flexjoint.execution``).

Independent computations: one direct ``simulate_batch`` call over the whole batch (the
layer must return exactly its numbers whatever the chunking and the target), and, for
``peak_torque``, ``simulate()``'s :class:`~flexjoint.Trajectory` metrics per episode.
The Dask tests run on loopback only (a ``LocalCluster`` started by the fixture).
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import socket
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flexjoint.execution as ex_mod
from flexjoint import ControllerSpec, PlantParams, paper_preset, simulate, simulate_batch
from flexjoint.errors import ConfigError, ExecutionError
from flexjoint.execution import (
    CHUNKS_PER_SLOT,
    MAX_TASK_S,
    OVERHEAD_FRACTION,
    ArraySource,
    Executor,
    choose_chunk_size,
    environment_signature,
    parse_scheduler,
    run_episodes,
    run_tasks,
)
from flexjoint.simulate import SimConfig

SHORT = SimConfig(duration=2.0)


def _batch(n: int = 150, seed: int = 3) -> tuple[dict[str, Any], dict[str, Any]]:
    """Per-episode gains, plants, x0 and seeds of a mixed batch (some episodes diverge)."""
    rng = np.random.default_rng(seed)
    base = paper_preset("fuzzy-fuzzy").to_array()
    gains = np.tile(base, (n, 1))
    gains[:, :4] *= rng.uniform(0.3, 1.7, (n, 4))
    plants = np.tile(PlantParams().to_array(), (n, 1)) * rng.uniform(0.8, 1.2, (n, 7))
    x0 = rng.uniform(-0.2, 0.2, (n, 4))
    seeds = rng.integers(0, 2**63 - 1, n)
    per = {"gains": gains, "plant": plants, "x0": x0, "seeds": seeds}
    shared = {"controller": "fuzzy-fuzzy", "disturbance": "uniform", "config": SHORT}
    return per, shared


@pytest.fixture(scope="module")
def batch() -> tuple[dict[str, Any], dict[str, Any], Any]:
    per, shared = _batch()
    return per, shared, simulate_batch(**per, **shared)


# ------------------------------------------------------------------ targets
@pytest.mark.parametrize(("text", "kind", "shown"), [
    (None, "in-process", "in-process"),
    ("in-process", "in-process", "in-process"),
    ("local:3", "local", "local:3"),
    ("tcp://127.0.0.1:8786", "address", "tcp://127.0.0.1:8786"),
    ("10.1.2.3:8786", "address", "tcp://10.1.2.3:8786"),
    ("tls://sched.example.org:8786", "address", "tls://sched.example.org:8786"),
])
def test_parse_scheduler(text: str | None, kind: str, shown: str) -> None:
    target = parse_scheduler(text)
    assert target.kind == kind
    assert str(target) == shown


@pytest.mark.parametrize("text", ["local:0", "local:-1", "local:x", "tcp://host", "tcp://:80",
                                  "http://h:80", "tcp://h:99999", "gpu", "", "tcp://h:80/path"])
def test_parse_scheduler_refuses(text: str) -> None:
    with pytest.raises(ConfigError):
        parse_scheduler(text)


def test_local_alone_means_one_worker_per_cpu() -> None:
    assert parse_scheduler("local").workers == max(1, os.cpu_count() or 1)


# ------------------------------------------------------------------ inputs
def test_array_source_refuses_bad_inputs() -> None:
    with pytest.raises(ConfigError, match="not a simulate_batch argument"):
        ArraySource({"gainz": np.zeros((3, 14))})
    with pytest.raises(ConfigError, match="different lengths"):
        ArraySource({"gains": np.zeros((3, 14)), "seeds": np.arange(4)})
    with pytest.raises(ConfigError, match="one entry per episode"):
        ArraySource({"controller": "pd-pd"})
    with pytest.raises(ConfigError, match="non-empty"):
        ArraySource({})
    with pytest.raises(ConfigError, match="both per episode and shared"):
        run_episodes({"seeds": np.arange(3)}, {"seeds": 1, "controller": paper_preset("pd-pd")})
    with pytest.raises(ConfigError, match="shared input"):
        run_episodes({"seeds": np.arange(3)}, {"record": True})
    with pytest.raises(ConfigError, match="outputs"):
        run_episodes({"seeds": np.arange(3)}, {"controller": paper_preset("pd-pd")}, outputs=("power",))
    with pytest.raises(ConfigError, match="chunk size"):
        run_episodes({"seeds": np.arange(3)}, {"controller": paper_preset("pd-pd")}, chunk_size=0)


def test_sequence_inputs_are_sliced_too() -> None:
    """A per-episode sequence of ControllerSpec (not an array) is cut like an array."""
    names = ["pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy", "single-pd"]
    specs = [paper_preset(n) for n in names] * 3
    seeds = np.arange(len(specs))
    res = run_episodes({"controller": specs, "seeds": seeds}, {"disturbance": "uniform", "config": SHORT},
                       chunk_size=4)
    ref = simulate_batch(specs, seeds=seeds, disturbance="uniform", config=SHORT)
    assert np.array_equal(res["cost"], ref.cost)
    assert np.array_equal(res["diverged"], ref.diverged)


# ------------------------------------------------------------------ in-process
@pytest.mark.parametrize("chunk_size", [None, 1, 7, 64, 10_000])
def test_in_process_equals_one_batch_whatever_the_chunks(batch: Any, chunk_size: int | None) -> None:
    per, shared, ref = batch
    res = run_episodes(per, shared, outputs=("cost", "diverged", "final_state", "n_control_done"),
                       chunk_size=chunk_size)
    assert np.array_equal(res["cost"], ref.cost)  # bit-identical, +inf included
    assert np.array_equal(res["diverged"], ref.diverged)
    assert np.array_equal(res["final_state"], ref.final_state)
    assert np.array_equal(res["n_control_done"], ref.n_control_done)
    assert res.n_episodes == len(ref)
    expected = math.ceil(len(ref) / chunk_size) if chunk_size else res.n_chunks
    assert res.n_chunks == expected
    assert ref.diverged.any() and not ref.diverged.all()


def test_serial_and_threaded_in_process_agree(batch: Any) -> None:
    per, shared, ref = batch
    res = run_episodes(per, shared, chunk_size=33, parallel=False)
    assert np.array_equal(res["cost"], ref.cost)


def test_peak_torque_equals_the_trajectory_metric(batch: Any) -> None:
    """Independent: ``simulate()`` per episode (Trajectory → compute_metrics)."""
    per, shared, ref = batch
    res = run_episodes(per, shared, outputs=("peak_torque", "diverged"), chunk_size=40)
    rows = [0, 1, 2, *np.flatnonzero(ref.diverged)[:3].tolist(), *np.flatnonzero(~ref.diverged)[:3].tolist()]
    for b in rows:
        spec = ControllerSpec.from_flat("fuzzy-fuzzy", dict(zip(ControllerSpec.flat_fields("fuzzy-fuzzy"),
                                                                per["gains"][b][:12].tolist(), strict=True)))
        traj = simulate(spec, plant=PlantParams(*per["plant"][b].tolist()), x0=per["x0"][b],
                        seed=int(per["seeds"][b]), disturbance="uniform", config=SHORT)
        assert traj.diverged == bool(res["diverged"][b])
        assert traj.metrics.peak_torque == res["peak_torque"][b]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_ranges_and_chunk_sizes_give_each_episode_once(batch: Any, data: st.DataObject) -> None:
    """Property: a stream over random disjoint ranges returns each of their episodes once, unchanged."""
    per, shared, ref = batch
    n = len(ref)
    cuts = sorted(data.draw(st.sets(st.integers(0, n), min_size=2, max_size=8)))
    ranges = [(a, b) for a, b in itertools.pairwise(cuts) if data.draw(st.booleans())]
    size = data.draw(st.one_of(st.none(), st.integers(1, 60)))
    seen = np.zeros(n, dtype=int)
    with Executor() as ex:
        for chunk in ex.stream(per, shared, chunk_size=size, ranges=ranges):
            seen[chunk.start:chunk.stop] += 1
            assert np.array_equal(chunk.outputs["cost"], ref.cost[chunk.start:chunk.stop])
            if size is not None:
                assert len(chunk) <= size
    wanted = np.zeros(n, dtype=int)
    for a, b in ranges:
        wanted[a:b] = 1
    assert np.array_equal(seen, wanted)


def test_ranges_are_checked() -> None:
    per = {"seeds": np.arange(10)}
    shared = {"controller": paper_preset("pd-pd")}
    with Executor() as ex:
        with pytest.raises(ConfigError, match="overlap"):
            ex.stream(per, shared, ranges=[(0, 5), (4, 8)])
        with pytest.raises(ConfigError, match="inside"):
            ex.stream(per, shared, ranges=[(0, 11)])


def test_transform_runs_on_each_chunk_and_must_not_depend_on_it(batch: Any) -> None:
    per, shared, _ = batch
    doubled = simulate_batch(**{**per, "gains": per["gains"] * 1.01}, **shared)
    res = run_episodes(per, shared, chunk_size=17, transform=partial(_scale_gains, factor=1.01))
    assert np.array_equal(res["cost"], doubled.cost)


def _scale_gains(inputs: dict[str, Any], factor: float) -> dict[str, Any]:
    return {**inputs, "gains": inputs["gains"] * factor}


def test_tasks_in_process_keep_order() -> None:
    assert run_tasks([partial(pow, 2, k) for k in range(6)]) == [1, 2, 4, 8, 16, 32]


# ------------------------------------------------------------------ chunk size
def test_chunk_size_rule_by_hand() -> None:
    """The documented formula, computed by hand for the three regimes."""
    # overhead-bound: t_o / (0.02 t_ep) = 4e-3 / (0.02 * 1e-5) = 20 000 > N / (16 * 2)
    s = choose_chunk_size(100_000, 2, 4e-3, 1e-5)
    assert (s.chunk_size, s.rule) == (20_000, "overhead")
    # balance-bound: N / (16 W) = 10^6 / 32 = 31 250
    s = choose_chunk_size(10**6, 2, 4e-3, 3e-5)
    assert (s.chunk_size, s.rule) == (31_250, "balance")
    # cap-bound: 30 s / 3 ms = 10 000 < 10^7 / 32
    s = choose_chunk_size(10**7, 2, 1e-3, 3e-3)
    assert (s.chunk_size, s.rule) == (10_000, "cap")
    # never fewer chunks than slots: 10^5 / 200 = 500 although the overhead asks for 6667
    s = choose_chunk_size(10**5, 200, 4e-3, 3e-5)
    assert (s.chunk_size, s.rule) == (500, "slots")
    s = choose_chunk_size(50, 1, 1.0, 1e-5)
    assert (s.chunk_size, s.rule) == (50, "all")


@given(n=st.integers(1, 10**8), w=st.integers(1, 2000), t_o=st.floats(0, 1.0), t_ep=st.floats(1e-7, 10.0))
def test_chunk_size_properties(n: int, w: int, t_o: float, t_ep: float) -> None:
    s = choose_chunk_size(n, w, t_o, t_ep)
    c = s.chunk_size
    assert 1 <= c <= math.ceil(n / w)  # every slot can get a chunk
    if s.rule not in ("all", "slots"):
        # never below the size that keeps the overhead under OVERHEAD_FRACTION …
        assert c >= math.ceil(t_o / (OVERHEAD_FRACTION * t_ep))
    if s.rule in ("balance", "cap"):
        # … and otherwise no more than the balance size and the work cap
        assert c <= math.ceil(n / (CHUNKS_PER_SLOT * w))
        assert c <= max(1, math.floor(MAX_TASK_S / t_ep))


def test_automatic_size_is_measured(batch: Any) -> None:
    per, shared, _ = batch
    res = run_episodes(per, shared)
    s = res.sizing
    assert s.rule in ("overhead", "balance", "cap", "slots", "all")
    assert s.task_overhead_s is not None and s.task_overhead_s > 0
    assert s.episode_cost_s is not None and s.episode_cost_s > 0


# ------------------------------------------------------------------ environment
def test_environment_mismatch_is_a_clear_error() -> None:
    mine = environment_signature()
    other = tuple((k, "0.0.0-other" if k == "flexjoint" else v) for k, v in mine)
    with pytest.raises(ConfigError, match=r"runs flexjoint \S+ where the client has flexjoint 0\.0\.0-other"):
        ex_mod.check_environment(other)
    build = tuple((k, "0" * 16 if k == "flexjoint source" else v) for k, v in mine)
    with pytest.raises(ConfigError, match="different build of flexjoint"):
        ex_mod.check_environment(build)


def test_warm_up_locks_beside_numbas_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The warm-up lock sits in Numba's cache directory of flexjoint (NUMBA_CACHE_DIR here)."""
    import numba
    from numba.core.caching import FunctionCache

    from flexjoint.execution import _machine_lock
    from flexjoint.integrators import exact_step_link

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    with _machine_lock():
        locks = list(tmp_path.rglob("flexjoint-warm-up.lock"))
    assert len(locks) == 1
    # the compiled kernel's cache entries are written in that same folder
    assert Path(FunctionCache(exact_step_link.py_func).cache_path) == locks[0].parent


# ------------------------------------------------------------------ Dask (loopback)
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_unreachable_scheduler_is_one_clear_error() -> None:
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(ConfigError) as info:
        Executor(address, connect_timeout=1.0).start()
    message = str(info.value)
    assert address in message and "dask scheduler" in message and "local:N" in message


@pytest.fixture(scope="module")
def local2() -> Iterator[Executor]:
    pytest.importorskip("distributed")
    with Executor("local:2") as ex:
        yield ex


def test_local_cluster_equals_in_process(local2: Executor, batch: Any) -> None:
    per, shared, ref = batch
    assert local2.slots == 2
    for size in (None, 9):
        res = local2.run_episodes(per, shared, outputs=("cost", "diverged", "peak_torque"), chunk_size=size)
        local = run_episodes(per, shared, outputs=("cost", "diverged", "peak_torque"), chunk_size=50)
        assert np.array_equal(res["cost"], ref.cost)
        assert np.array_equal(res["diverged"], ref.diverged)
        assert np.array_equal(res["peak_torque"], local["peak_torque"])
        assert res.scheduler == "local:2"


def test_tasks_on_the_cluster_keep_order(local2: Executor) -> None:
    assert local2.run_tasks([partial(pow, 3, k) for k in range(7)]) == [3**k for k in range(7)]
    assert sorted(i for i, _ in local2.iter_tasks([partial(abs, -k) for k in range(5)])) == list(range(5))


def test_a_task_error_reaches_the_client(local2: Executor) -> None:
    per = {"seeds": np.arange(4), "gains": np.full((4, 14), np.nan)}
    with pytest.raises(Exception, match="gains must be finite"):
        local2.run_episodes(per, {"controller": "pd-pd"}, chunk_size=2)
    with pytest.raises(ExecutionError, match="ZeroDivisionError"):
        local2.run_tasks([partial(divmod, 1, 0)])


def test_a_worker_of_another_version_is_refused_per_task(local2: Executor, batch: Any,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The client's signature travels with every task; the workers' own one differs here."""
    per, shared, _ = batch
    fake = tuple((k, "9.9.9" if k == "flexjoint" else v) for k, v in environment_signature())
    monkeypatch.setattr(ex_mod, "environment_signature", lambda: fake)
    with pytest.raises(ConfigError, match="install the same flexjoint"):
        local2.run_episodes(per, shared, chunk_size=50)


def _kill_worker_once(inputs: dict[str, Any], marker: str, trigger: int) -> dict[str, Any]:
    """Chunk transform: the first chunk holding seed ``trigger`` kills its worker process (SIGKILL)."""
    if trigger in set(np.asarray(inputs["seeds"]).tolist()):
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return inputs
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)
    return inputs


def test_killed_worker_reruns_its_chunk_elsewhere(local2: Executor, batch: Any, tmp_path: Path) -> None:
    """SIGKILL a LocalCluster worker process in the middle of a chunk: every episode comes back once."""
    import sys

    import cloudpickle

    per, shared, ref = batch
    marker = tmp_path / "killed"
    trigger = int(per["seeds"][len(ref) // 2])
    pids_before = set(local2._backend.client.run(os.getpid).values())
    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)  # the workers need not import this test file
    try:
        res = local2.run_episodes(per, shared, outputs=("cost", "diverged"), chunk_size=10,
                                  transform=partial(_kill_worker_once, marker=str(marker), trigger=trigger))
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert marker.exists()  # a worker really died mid-chunk …
    assert int(marker.read_text()) in pids_before
    assert np.array_equal(res["cost"], ref.cost)  # … and the result is complete and unchanged
    assert np.array_equal(res["diverged"], ref.diverged)
    assert res.n_chunks == math.ceil(len(ref) / 10)


def test_region_of_attraction_on_the_cluster_is_the_same_grid(local2: Executor) -> None:
    from flexjoint.analysis import region_of_attraction

    spec = paper_preset("pd-pd")
    kw: dict[str, Any] = {"ranges": ((-3.0, 3.0), (-10.0, 10.0)), "n": (9, 8), "config": SHORT}
    here = region_of_attraction(spec, **kw)
    there = region_of_attraction(spec, **kw, scheduler=local2, chunk_size=5)
    assert np.array_equal(here.converged, there.converged)
    assert np.array_equal(here.final_error, there.final_error)
    assert here.converged.any() and not here.converged.all()


@pytest.mark.parametrize("module", ["flexjoint.execution", "flexjoint.sweep"])
def test_docstring_examples_run(module: str) -> None:
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def _always_kill(inputs: dict[str, Any]) -> dict[str, Any]:
    """Chunk transform that kills its worker every time (a chunk that crashes any worker)."""
    os.kill(os.getpid(), signal.SIGKILL)
    return inputs


@pytest.mark.slow
def test_a_chunk_that_kills_every_worker_is_an_execution_error() -> None:
    import sys

    import cloudpickle

    pytest.importorskip("distributed")
    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    try:
        with Executor("local:2") as ex, pytest.raises(ExecutionError, match="died each time"):
            ex.run_episodes({"seeds": np.arange(4)}, {"controller": paper_preset("pd-pd")}, chunk_size=4,
                            transform=_always_kill)
    finally:
        cloudpickle.unregister_pickle_by_value(module)
