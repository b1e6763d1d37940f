"""``flexjoint sweep`` (``flexjoint.sweep``): definitions, files, resume, targets, faults.

Independent computations: every checked row is recomputed with ``simulate()`` (one
episode, its own Trajectory metrics) from gains and plants the test builds itself; random
points and randomized plants are re-drawn here with NumPy from the documented recipe; the
stability boundary is checked against per-point ``spectral_radius_batch`` calls. Files from
different targets (in-process, ``local:2``, an external scheduler with two ``dask worker``
processes on 127.0.0.1) are compared byte for byte.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("pyarrow")  # Parquet output: flexjoint[sweep]

from flexjoint import PlantParams, paper_preset, simulate
from flexjoint.analysis import spectral_radius_batch
from flexjoint.cli import build_parser, main
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.kernel import effect_names
from flexjoint.scenarios import Randomization, Scenario
from flexjoint.simulate import SimConfig, simulate_batch
from flexjoint.sweep import (
    PARAMETERS,
    PER_BATCH,
    RANDOMIZED,
    GridAxis,
    SweepDefinition,
    load_sweep,
    plot_sweep,
    randomize_plants,
    run_sweep,
    stability_grid,
)

SRC = Path(__file__).resolve().parents[1] / "src"
FAST = ["--duration", "2", "--no-progress"]
HANG_GUARD_S = 300.0


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(["sweep", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(SRC), **extra}


def _episode(spec: Any, table: dict[str, Any], i: int, plant: PlantParams | None = None,
             **kw: Any) -> None:
    """Row ``i`` of a sweep table equals one ``simulate()`` episode."""
    traj = simulate(spec, plant=plant, seed=int(table["seed"][i]), config=SimConfig(duration=2.0), **kw)
    assert bool(table["diverged"][i]) == traj.diverged
    assert table["cost"][i] == traj.cost
    assert table["peak_torque"][i] == traj.metrics.peak_torque


# ------------------------------------------------------------------ what a sweep runs
def test_grid_rows_are_simulate_episodes_in_c_order(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "g.parquet"
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=20:150:4", "--grid", "kd1=2:30:3",
                       "--output", str(out), *FAST], capsys)
    assert rc == 0, err
    t = load_sweep(out)
    assert list(t) == ["kp1", "kd1", "seed", "cost", "diverged", "peak_torque"]
    assert np.array_equal(t["kp1"], np.repeat(np.linspace(20, 150, 4), 3))  # the last --grid varies fastest
    assert np.array_equal(t["kd1"], np.tile(np.linspace(2, 30, 3), 4))
    assert np.array_equal(t["seed"], np.zeros(12, dtype=np.int64))
    assert t["diverged"].any() and not t["diverged"].all()
    base = paper_preset("pd-pd")
    for i in range(12):
        _episode(base.with_flat(kp1=t["kp1"][i], kd1=t["kd1"][i]), t, i)


def test_fixed_and_plant_and_flr_parameters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "f.csv"
    rc, _, err = _cli(["--grid", "flr1_kp_l=0:20:3", "--grid", "I_m=0.2:0.4:2", "--fixed", "kd2=7.5",
                       "--fixed", "m=1.5", "--disturbance", "uniform", "--seed", "4",
                       "--output", str(out), *FAST], capsys)
    assert rc == 0, err
    t = load_sweep(out)
    assert list(t) == ["flr1_kp_l", "I_m", "kd2", "m", "seed", "cost", "diverged", "peak_torque"]
    assert np.all(t["kd2"] == 7.5) and np.all(t["m"] == 1.5) and np.all(t["seed"] == 4)
    base = paper_preset("fuzzy-fuzzy")
    for i in range(6):
        spec = base.with_flat(flr1_kp_l=t["flr1_kp_l"][i], kd2=7.5)
        _episode(spec, t, i, plant=PlantParams(m=1.5, I_m=t["I_m"][i]), disturbance="uniform")


def test_random_points_are_the_documented_draw(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.parquet"
    rc, _, err = _cli(["--controller", "pd-pd", "--random", "7", "--bounds", "kp1=40:120",
                       "--bounds", "kd1=5:15", "--seed", "11", "--output", str(out), *FAST], capsys)
    assert rc == 0, err
    t = load_sweep(out)
    draw = np.random.default_rng([11, 0x73776565]).uniform([40.0, 5.0], [120.0, 15.0], size=(7, 2))
    assert np.array_equal(np.column_stack([t["kp1"], t["kd1"]]), draw)
    for i in (0, 6):
        _episode(paper_preset("pd-pd").with_flat(kp1=t["kp1"][i], kd1=t["kd1"][i]), t, i)


def _drawn_plant(seed: int, pct: float, nominal: PlantParams) -> PlantParams:
    """The documented draw, written again: SeedSequence(seed, spawn_key=(2,)), uniform(lo, hi) per parameter."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    values = nominal.to_dict()
    for name in ("m", "l", "I_l", "I_m", "k", "mu"):
        values[name] = rng.uniform(values[name] * (1.0 - pct / 100.0), values[name] * (1.0 + pct / 100.0))
    return PlantParams(**values)


def test_randomized_plants_and_samples(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mc.parquet"
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=50:80:2", "--randomize", "20", "--samples", "3",
                       "--seed", "5", "--output", str(out), *FAST], capsys)
    assert rc == 0, err
    t = load_sweep(out)
    assert np.array_equal(t["seed"], np.tile([5, 6, 7], 2))  # sample j has seed SEED + j, at every point
    assert np.array_equal(t["kp1"], np.repeat([50.0, 80.0], 3))
    assert len(set(t["cost"][:3].tolist())) == 3  # three different plants
    for i in range(6):
        plant = _drawn_plant(int(t["seed"][i]), 20.0, PlantParams())
        _randomized_episode(paper_preset("pd-pd").with_flat(kp1=t["kp1"][i]), t, i, plant)


def _randomized_episode(spec: Any, table: dict[str, Any], i: int, plant: PlantParams) -> None:
    """Row ``i`` is one episode of the drawn ``plant`` whose controller keeps the nominal model."""
    res = simulate_batch(spec, plant=plant, seeds=int(table["seed"][i]), config=SimConfig(duration=2.0),
                         scenario=Scenario(model_plant=PlantParams()), parallel=False)
    assert table["cost"][i] == res.cost[0] and table["peak_torque"][i] == res.peak_torque[0]
    # … which is what ``simulate --randomize`` runs: the scenario's randomization, drawn from the seed
    assert not np.array_equal(res.plants[0], PlantParams().to_array())


def test_randomize_plants_keeps_g_and_stays_in_the_band() -> None:
    nominal = np.tile(PlantParams(mu=0.0).to_array(), (500, 1))
    out = randomize_plants(nominal, np.arange(500), 30.0)
    ratio = out / np.where(nominal == 0, 1.0, nominal)
    assert np.all(out[:, 0] == nominal[:, 0])  # g
    assert np.all(out[:, 6] == 0.0)  # mu = 0 stays 0
    cols = [1, 2, 3, 4, 5]
    assert np.all(np.abs(ratio[:, cols] - 1.0) <= 0.3)
    assert np.all(np.abs(ratio[:, cols] - 1.0).max(axis=0) > 0.29)  # the band is used
    assert RANDOMIZED == ("m", "l", "I_l", "I_m", "k", "mu")


def test_stability_boundary_is_the_fast_check_at_each_point() -> None:
    d = SweepDefinition(controller="pd-pd", grid=(GridAxis("kp1", 20.0, 150.0, 5), GridAxis("kd2", 2.0, 12.0, 4)),
                        fixed=(("k", 90.0),))
    res = run_sweep(d)
    rho = stability_grid(res)
    plant = PlantParams(k=90.0)
    for i, kp1 in enumerate(np.linspace(20, 150, 5)):
        for j, kd2 in enumerate(np.linspace(2, 12, 4)):
            g = paper_preset("pd-pd").with_flat(kp1=kp1, kd2=kd2).to_array()
            # the larger radius of the simulator's (Euler) map and the exact zero-order-hold map
            both = max(spectral_radius_batch("pd-pd", g, plant=plant, method=m)[0] for m in ("euler", "zoh"))
            assert rho[i, j] == both
    assert (rho < 1).any() and (rho >= 1).any()


def test_figure_does_not_touch_the_backend(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import matplotlib

    before = matplotlib.get_backend()
    fig_path = tmp_path / "map.png"
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=20:150:6", "--grid", "kd1=2:30:5",
                         "--output", str(tmp_path / "m.parquet"), "--figure", str(fig_path), *FAST], capsys)
    assert rc == 0, err
    assert fig_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.get_backend() == before
    assert not list(tmp_path.glob(".*tmp*"))
    one_d = run_sweep(SweepDefinition(controller="pd-pd", grid=(GridAxis("kp1", 20.0, 150.0, 3),)))
    with pytest.raises(ConfigError, match="2-D grid"):
        plot_sweep(one_d)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(("args", "needle"), [
    (["--grid", "kq1=0:1:3"], "unknown parameter 'kq1'"),
    (["--controller", "pd-pd", "--grid", "flr1_kp_l=0:1:3"], "does not use flr1_kp_l"),
    (["--grid", "kp1=0:1"], "NAME=START:STOP:COUNT"),
    (["--grid", "kp1=0:1:x"], "COUNT"),
    (["--grid", "kp1=0:1:0"], "COUNT"),
    (["--grid", "kp1=0:1:1"], "COUNT 1 needs START = STOP"),
    (["--grid", "kp1=0:nan:3"], "finite"),
    (["--grid", "kp1=0:1:3", "--fixed", "kp1=2"], "given twice"),
    (["--grid", "m=-1:1:3"], "m must be positive"),
    (["--fixed", "mu=-0.1"], "mu must be >= 0"),
    (["--random", "5"], "needs --bounds"),
    (["--bounds", "kp1=1:2"], "add --random"),
    (["--random", "5", "--bounds", "kp1=2:1"], "LO < HI"),
    (["--random", "5", "--bounds", "kp1=1:2", "--grid", "kd1=1:2:2"], "either --grid or --random"),
    (["--samples", "3"], "changes nothing"),
    (["--randomize", "100"], "--randomize must be a percentage"),
    (["--randomize", "missing.toml"], "randomization file 'missing.toml' not found"),
    (["--grid", "torque_limit=0:40:3"], "torque_limit must be positive"),
    (["--fixed", "slew_limit=-5"], "slew_limit must be positive"),
    (["--grid", "quantization=-0.1:0:2"], "quantization must be >= 0"),
    (["--fixed", "sensor_noise_x2=-1"], "sensor_noise_x2 must be >= 0"),
    (["--grid", "delay=0:3:3"], "delay must be a whole number of control periods, got 1.5"),
    (["--fixed", "delay=0.5"], "delay must be a whole number"),
    (["--random", "3", "--bounds", "delay=0:3"], "sweep it with --grid"),
    (["--grid", "delay=0:40:2"], "not shorter than the episode (40 control periods"),
    (["--grid", "amplitude=1:5:3", "--disturbance", "uniform"], "one setting of the whole batch"),
    (["--fixed", "disturbance_amplitude=2", "--disturbance", "uniform"], "amplitude cannot be swept"),
    (["--torque-limit", "20", "--grid", "torque_limit=10:30:2"], "torque_limit is given twice (--torque-limit"),
    (["--sensor-noise", "0", "0", "0", "0", "--fixed", "sensor_noise_x4=0.1"], "given twice (--sensor-noise"),
    (["--scenario", "hard", "--randomize", "10"], "randomizes the plant already"),
    (["--seed", "-1"], "seed"),
    (["--chunk-size", "0"], "chunk-size"),
    (["--format", "csv", "--output-suffix", ".parquet"], "does not match"),
    (["--output-suffix", ".txt"], "cannot tell the format"),
    (["--grid", "kp1=1:2:2", "--figure", "f.png"], "2-D grid"),
    (["--scheduler", "local:0"], "local:N"),
])
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                      needle: str) -> None:
    suffix = ".parquet"
    if "--output-suffix" in args:
        i = args.index("--output-suffix")
        suffix = args[i + 1]
        args = args[:i] + args[i + 2:]
    args = [a if a != "f.png" else str(tmp_path / "f.png") for a in args]
    rc, _, err = _cli([*args, "--output", str(tmp_path / f"o{suffix}"), *FAST], capsys)
    assert rc == 2
    assert err.startswith("flexjoint: error: ") and err.count("\n") == 1, err
    assert needle in err
    assert not list(tmp_path.iterdir())  # nothing written, no journal left


def test_options_mirror_simulate() -> None:
    """Every simulation option of ``simulate`` exists on ``sweep`` with the same default and choices."""
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    sim = {a.dest: a for a in sub.choices["simulate"]._actions}
    swp = {a.dest: a for a in sub.choices["sweep"]._actions}
    for dest, action in sim.items():
        # --targets: n-link arms, which sweeps do not run; --randomize: the sweep's own (a percentage);
        # the interval type-2 options: sweeps vary the GAIN_FIELDS of type-1 regulators (docs/type2.md)
        if dest in ("help", "output", "json", "targets", "randomize", "flr_type", "fou_blur", "fou_height",
                    "type_reduction"):
            continue
        assert dest in swp, dest
        assert swp[dest].default == action.default, dest
        assert swp[dest].choices == action.choices, dest
    assert set(PARAMETERS) >= {"kp1", "kd1", "kp2", "kd2", "flr2_kd_u", "kp", "kd", "g", "mu"}


# ------------------------------------------------------------------ files
def test_output_files_are_atomic_and_never_clobbered(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--controller", "pd-pd", "--grid", "kp1=40:90:5", "--disturbance", "uniform", *FAST]
    pq_path, csv_path = tmp_path / "s.parquet", tmp_path / "s.csv"
    assert _cli([*args, "--output", str(pq_path)], capsys)[0] == 0
    assert _cli([*args, "--output", str(csv_path), "--chunk-size", "2"], capsys)[0] == 0
    a, b = load_sweep(pq_path), load_sweep(csv_path)
    assert list(a) == list(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    import pyarrow.parquet as pq

    meta = pq.read_schema(pq_path).metadata
    assert b"flexjoint.sweep" in meta
    # the same finished sweep: nothing to do
    rc, out, _ = _cli([*args, "--output", str(pq_path)], capsys)
    assert rc == 0 and "already complete" in out
    # another sweep onto it, or any other existing file: refused without --overwrite
    other = tmp_path / "notes.csv"
    other.write_text("precious\n")
    for target in (pq_path, other):
        rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=40:90:6", *FAST, "--output", str(target)], capsys)
        assert rc == 2 and "--overwrite" in err
    assert other.read_text() == "precious\n"
    # a link is replaced, not written through
    outside = tmp_path / "outside.csv"
    outside.write_text("keep\n")
    link = tmp_path / "link.csv"
    link.symlink_to(outside)
    assert _cli([*args, "--output", str(link), "--overwrite"], capsys)[0] == 0
    assert outside.read_text() == "keep\n" and not link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "notes.csv", "outside.csv", "s.csv", "s.parquet"]


def test_resume_after_an_interrupt_keeps_every_episode_once(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    import flexjoint.sweep as sweep_mod

    args = ["--controller", "pd-pd", "--grid", "kp1=20:150:9", "--grid", "kd1=2:30:5", "--chunk-size", "4",
            "--disturbance", "uniform", *FAST]
    clean = tmp_path / "clean.parquet"
    assert _cli([*args, "--output", str(clean)], capsys)[0] == 0
    out = tmp_path / "cut.parquet"
    real_add = sweep_mod._Journal.add
    calls = {"n": 0}

    def add_then_interrupt(self: Any, start: int, stop: int, outputs: Any) -> None:
        real_add(self, start, stop, outputs)
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(sweep_mod._Journal, "add", add_then_interrupt)
    rc, _, err = _cli([*args, "--output", str(out)], capsys)
    assert rc == 130 and "rerun the same command to resume" in err
    assert not out.exists()
    journal = tmp_path / "cut.parquet.journal"
    assert len(list(journal.glob("chunk-*.npz"))) == 3
    # another sweep cannot take over the journal …
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=20:150:3", *FAST, "--output", str(out)], capsys)
    assert rc == 2 and "unfinished sweep with other settings" in err
    monkeypatch.setattr(sweep_mod._Journal, "add", real_add)
    # a damaged chunk file (a disk error, a copy cut short) is dropped and its episodes rerun
    damaged = sorted(journal.glob("chunk-*.npz"))[1]
    damaged.write_bytes(damaged.read_bytes()[:50])
    # … the same command resumes it
    rc, text, err = _cli([*args, "--output", str(out), "--json"], capsys)
    assert rc == 0, err
    assert '"resumed_episodes": 8' in text
    assert out.read_bytes() == clean.read_bytes()
    assert not journal.exists()


def _wait_for(cond: Any, proc: subprocess.Popen[bytes]) -> None:
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"process ended early: {proc.stderr.read().decode() if proc.stderr else ''}")
        if time.monotonic() - t0 > HANG_GUARD_S:
            raise AssertionError("timed out")
        time.sleep(0.01)


def _chunks(journal: Path) -> int:
    return len(list(journal.glob("chunk-*.npz"))) if journal.is_dir() else 0


@pytest.mark.slow
def test_sigkill_then_rerun_gives_the_clean_file(tmp_path: Path) -> None:
    args = [sys.executable, "-m", "flexjoint", "sweep", "--controller", "fuzzy-fuzzy", "--grid", "kp1=20:150:40",
            "--grid", "kd1=2:30:25", "--chunk-size", "10", "--disturbance", "uniform", *FAST]
    out = tmp_path / "k.csv"
    proc = subprocess.Popen([*args, "--output", str(out)], env=_env(), stderr=subprocess.PIPE)
    try:
        _wait_for(lambda: _chunks(tmp_path / "k.csv.journal") >= 3, proc)
    finally:
        proc.kill()
        proc.wait()
    assert not out.exists()
    subprocess.run([*args, "--output", str(out)], env=_env(), check=True, timeout=HANG_GUARD_S)
    subprocess.run([*args, "--output", str(tmp_path / "clean.csv"), "--chunk-size", "333"], env=_env(),
                   check=True, timeout=HANG_GUARD_S)
    assert out.read_bytes() == (tmp_path / "clean.csv").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clean.csv", "k.csv"]


# ------------------------------------------------------------------ targets
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_unreachable_scheduler_exits_2_naming_the_address(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=20:150:3", "--scheduler", address,
                       "--output", str(tmp_path / "x.parquet"), *FAST], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and address in err and "dask scheduler" in err
    assert not list(tmp_path.iterdir())


# Gains, a real-machine setting swept and one fixed over a scenario option, plant randomization.
SWEEP = ["--controller", "fuzzy-fuzzy", "--grid", "kp1=20:150:12", "--grid", "torque_limit=30:90:5",
         "--fixed", "sensor_noise_x3=0.002", "--quantization", "0.001",
         "--randomize", "10", "--samples", "2", "--disturbance", "uniform", *FAST]


@pytest.fixture(scope="module")
def in_process_file(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("ref") / "ref.parquet"
    assert main(["sweep", *SWEEP, "--output", str(out)]) == 0
    return out.read_bytes()


def test_local_cluster_file_is_byte_identical(tmp_path: Path, in_process_file: bytes,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "local.parquet"
    rc, _, err = _cli([*SWEEP, "--scheduler", "local:2", "--output", str(out)], capsys)
    assert rc == 0, err
    assert out.read_bytes() == in_process_file


@contextlib.contextmanager
def dask_cluster(tmp: Path, workers: int, pythonpath: Path = SRC) -> Iterator[str]:
    """``dask scheduler`` and ``workers`` × ``dask worker`` on 127.0.0.1, torn down at exit."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask_cli = str(Path(sys.executable).with_name("dask"))
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    procs = [subprocess.Popen([dask_cli, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for i in range(workers):
            procs.append(subprocess.Popen([dask_cli, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--name", f"w{i}", "--host", "127.0.0.1"],
                                          env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout=120, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=HANG_GUARD_S)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_external_scheduler_file_is_byte_identical(tmp_path: Path, in_process_file: bytes,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    with dask_cluster(tmp_path, 2) as address:
        out = tmp_path / "ext.parquet"
        rc, _, err = _cli([*SWEEP, "--scheduler", address, "--output", str(out), "--chunk-size", "5"], capsys)
        assert rc == 0, err
        assert out.read_bytes() == in_process_file


@pytest.mark.slow
def test_a_worker_running_another_flexjoint_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    other = tmp_path / "other"
    shutil.copytree(SRC / "flexjoint", other / "flexjoint", ignore=shutil.ignore_patterns("__pycache__"))
    init = other / "flexjoint" / "__init__.py"
    init.write_text(init.read_text().replace('__version__ = "', '__version__ = "0.0.0+other'), encoding="utf-8")
    with dask_cluster(tmp_path, 1, pythonpath=other) as address:
        rc, _, err = _cli([*SWEEP, "--scheduler", address, "--output", str(tmp_path / "x.parquet")], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert "runs flexjoint 0.0.0+other" in err and "install the same flexjoint" in err


@pytest.mark.slow
def test_ctrl_c_shuts_the_cluster_down_and_leaves_nothing_half_written(tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("distributed")
    out = tmp_path / "c.parquet"
    sweep = [sys.executable, "-m", "flexjoint", "sweep", "--controller", "fuzzy-fuzzy", "--grid", "kp1=20:150:60",
             "--grid", "kd1=2:30:50", "--chunk-size", "20", "--disturbance", "uniform", *FAST]
    args = [*sweep, "--scheduler", "local:2", "--output", str(out)]
    proc = subprocess.Popen(args, env=_env(), stderr=subprocess.PIPE, start_new_session=True)
    try:
        _wait_for(lambda: _chunks(tmp_path / "c.parquet.journal") >= 2, proc)
        group = []
        for pid in psutil.pids():
            if pid != proc.pid and _session(pid) == proc.pid:
                with contextlib.suppress(psutil.NoSuchProcess):  # a helper that already ended
                    group.append(psutil.Process(pid))
        assert group  # the worker processes of the cluster it started
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        rc = proc.wait(HANG_GUARD_S)
        err = proc.stderr.read().decode() if proc.stderr else ""
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 130, err
    assert err.strip().splitlines()[-1] == "flexjoint: interrupted; rerun the same command to resume", err
    assert "Traceback" not in err, err
    _, alive = psutil.wait_procs(group, timeout=60)
    assert not alive, [p.pid for p in alive]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.parquet.journal"], list(tmp_path.iterdir())
    for f in (tmp_path / "c.parquet.journal").glob("chunk-*.npz"):
        with np.load(f) as data:
            assert set(data.files) == {"cost", "diverged", "peak_torque"}
    subprocess.run(args, env=_env(), check=True, timeout=HANG_GUARD_S)
    clean = tmp_path / "clean.parquet"
    subprocess.run([*sweep, "--output", str(clean)], env=_env(), check=True, timeout=HANG_GUARD_S)
    assert out.read_bytes() == clean.read_bytes()


def _session(pid: int) -> int | None:
    try:
        return os.getsid(pid)
    except OSError:
        return None


# ------------------------------------------------------------------ real-machine settings
#: Each real-machine sweep parameter: (--grid value, the Scenario of one of its values).
_SETTINGS: dict[str, tuple[str, Any]] = {
    "torque_limit": ("10:50:3", lambda v: {"torque_limit": v}),
    "slew_limit": ("200:2000:2", lambda v: {"slew_limit": v}),
    "quantization": ("0:0.02:2", lambda v: {"quantization": v}),
    "delay": ("0:1:2", lambda v: {"delay": int(v)}),
    **{f"sensor_noise_x{k}": ("0:0.01:2", lambda v, k=k: {"sensor_noise": tuple(v if i == k else 0.0
                                                                                  for i in range(1, 5))})
       for k in range(1, 5)},
}


def test_effect_parameters_are_the_kernel_row_and_the_scenario_options() -> None:
    row = effect_names(("x1", "x2", "x3", "x4"))
    effects = {n: p for n, p in PARAMETERS.items() if p.argument == "effects"}
    assert set(effects) == set(_SETTINGS)
    for name, par in effects.items():
        assert row[par.column] == name.replace("sensor_", ""), name  # noise_x1 …: the kernel's names
    assert PARAMETERS["delay"].integer and not PARAMETERS["torque_limit"].integer
    assert set(PER_BATCH) == {"amplitude", "disturbance_amplitude"}
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    dests = {a.dest for a in sub.choices["sweep"]._actions}
    assert {"torque_limit", "slew_limit", "quantization", "delay", "sensor_noise"} <= dests


@pytest.mark.parametrize("name", list(_SETTINGS))
def test_each_swept_setting_is_simulate_batch_with_that_scenario(name: str, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    grid, scenario = _SETTINGS[name]
    noisy = name.startswith("sensor_noise")
    out = tmp_path / "e.csv"
    args = ["--controller", "pd-pd", "--grid", "kp1=40:80:2", "--grid", f"{name}={grid}", "--seed", "3",
            *(["--samples", "2"] if noisy else ["--disturbance", "uniform"]), "--output", str(out), *FAST]
    rc, _, err = _cli(args, capsys)
    assert rc == 0, err
    t = load_sweep(out)
    assert list(t) == ["kp1", name, "seed", "cost", "diverged", "peak_torque"]
    values = np.linspace(*[float(x) for x in grid.split(":")[:2]], int(grid.split(":")[2]))
    per_point = 2 if noisy else 1
    assert np.array_equal(t[name], np.tile(np.repeat(values, per_point), 2))
    cfg = SimConfig(duration=2.0)
    for i in range(len(t["cost"])):
        scen = Scenario(**scenario(float(t[name][i])))
        res = simulate_batch(paper_preset("pd-pd").with_flat(kp1=t["kp1"][i]), seeds=int(t["seed"][i]),
                             config=cfg, scenario=scen, disturbance="none" if noisy else "uniform",
                             parallel=False)
        assert t["cost"][i] == res.cost[0] and bool(t["diverged"][i]) == bool(res.diverged[0]), (name, i)
        assert t["peak_torque"][i] == res.peak_torque[0]
    if name != "slew_limit":  # every setting changes the episodes (a 200 N·m/s slew limit too, checked below)
        assert len(set(t["cost"].tolist())) > 2
    else:
        assert t["cost"][0] != t["cost"][1]


def test_swept_settings_replace_the_scenario_value_and_keep_the_rest(tmp_path: Path) -> None:
    """--scenario medium (noise, encoder, 50 N·m, ±20 % plants, uniform disturbance) with torque_limit swept."""
    d = SweepDefinition(controller="pd-pd", grid=(GridAxis("torque_limit", 20.0, 80.0, 3),),
                        fixed=(("sensor_noise_x2", 0.05),), scenario="medium", disturbance=Scenario.preset(
                            "medium").disturbance, samples=2, seed=9, config=SimConfig(duration=2.0))
    t = run_sweep(d).table
    medium = Scenario.preset("medium")
    for i in range(6):
        noise = list(medium.sensor_noise)
        noise[1] = 0.05
        scen = medium.replace(torque_limit=float(t["torque_limit"][i]), sensor_noise=tuple(noise))
        res = simulate_batch(paper_preset("pd-pd"), seeds=int(t["seed"][i]), config=SimConfig(duration=2.0),
                             scenario=scen, disturbance="uniform", parallel=False)
        assert t["cost"][i] == res.cost[0]
        assert t["peak_torque"][i] == res.peak_torque[0] <= t["torque_limit"][i]


def test_simulate_batch_effects_per_episode() -> None:
    """The per-episode route: row b of ``effects`` is the scenario of episode b."""
    cfg = SimConfig(duration=1.0)
    scens = [Scenario(), Scenario(torque_limit=15.0, delay=1), Scenario(sensor_noise=(1e-3, 0.0, 2e-3, 0.0),
                                                                          quantization=1e-3, slew_limit=300.0)]
    spec = paper_preset("fuzzy-fuzzy")
    res = simulate_batch(spec, seeds=[4, 5, 6], config=cfg, disturbance="uniform",
                         effects=np.stack([s.effects_row() for s in scens]))
    for b, scen in enumerate(scens):
        one = simulate_batch(spec, seeds=4 + b, config=cfg, disturbance="uniform", scenario=scen)
        assert res.cost[b] == one.cost[0] and res.peak_torque[b] == one.peak_torque[0]
        assert np.array_equal(res.effects[b], scen.effects_row())
    with pytest.raises(ParameterError, match="delay must be a whole number"):
        simulate_batch(spec, config=cfg, effects=[np.inf, np.inf, 0.0, 0.5, 0, 0, 0, 0])
    with pytest.raises(ParameterError, match="torque_limit must be > 0"):
        simulate_batch(spec, config=cfg, effects=[np.nan, np.inf, 0.0, 0.0, 0, 0, 0, 0])
    with pytest.raises(ParameterError, match="shape"):
        simulate_batch(spec, config=cfg, effects=[1.0, 2.0])
    with pytest.raises(ParameterError, match="batch sizes"):
        simulate_batch(spec, seeds=[1, 2, 3], config=cfg, effects=np.tile(Scenario().effects_row(), (2, 1)))


_limit = st.one_of(st.just(np.inf), st.floats(1.0, 300.0))
_std = st.one_of(st.just(0.0), st.floats(0.0, 0.02))
_setting = st.tuples(_limit, st.one_of(st.just(np.inf), st.floats(10.0, 5000.0)),
                     st.one_of(st.just(0.0), st.floats(0.0, 0.02)), st.integers(0, 3), _std, _std, _std, _std)


@settings(max_examples=25, deadline=None)
@given(rows=st.lists(_setting, min_size=1, max_size=3), seed=st.integers(0, 2**63 - 1))
def test_effects_rows_are_their_scenarios(rows: list[tuple[Any, ...]], seed: int) -> None:
    """Property: episode b of a batch with ``effects`` rows is the episode of the Scenario of row b."""
    cfg = SimConfig(duration=0.5)
    spec = paper_preset("pd-pd")
    seeds = [(seed + b) % 2**63 for b in range(len(rows))]
    res = simulate_batch(spec, seeds=seeds, config=cfg, disturbance="uniform", effects=np.array(rows), parallel=False)
    for b, (tl, sl, q, delay, *noise) in enumerate(rows):
        scen = Scenario(torque_limit=tl, slew_limit=sl, quantization=q, delay=delay, sensor_noise=tuple(noise))
        one = simulate_batch(spec, seeds=seeds[b], config=cfg, disturbance="uniform", scenario=scen, parallel=False)
        assert res.cost[b] == one.cost[0] or (np.isinf(res.cost[b]) and np.isinf(one.cost[0]))
        assert res.peak_torque[b] == one.peak_torque[0] and res.diverged[b] == one.diverged[0]


def test_effects_are_refused_for_an_arm() -> None:
    from flexjoint.arm import ArmParams

    with pytest.raises(ConfigError, match="single link"):
        simulate_batch("pd-pd", plant=ArmParams.from_single_link(), effects=Scenario().effects_row())


_RZ_TOML = "[m]\npct = 20\n[k]\nlow = 80.0\nhigh = 120.0\n[mu]\nlow = 0.0\nhigh = 0.3\n"


def test_randomize_takes_a_toml_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rz = tmp_path / "rz.toml"
    rz.write_text(_RZ_TOML, encoding="utf-8")
    out = tmp_path / "rz.parquet"
    rc, _, err = _cli(["--controller", "pd-pd", "--grid", "kp1=50:80:2", "--randomize", str(rz), "--samples", "3",
                       "--seed", "2", "--output", str(out), *FAST], capsys)
    assert rc == 0, err
    t = load_sweep(out)
    for i in range(6):
        # the documented draw, written again: SeedSequence(seed, spawn_key=(2,)), parameters in
        # PLANT_FIELDS order (m, k, mu): uniform ±20 % on m, uniform on k and mu
        rng = np.random.default_rng(np.random.SeedSequence(int(t["seed"][i]), spawn_key=(2,)))
        m0 = PlantParams().m
        m = rng.uniform(m0 * 0.8, m0 * 1.2)
        k = rng.uniform(80.0, 120.0)
        mu = rng.uniform(0.0, 0.3)
        _randomized_episode(paper_preset("pd-pd").with_flat(kp1=t["kp1"][i]), t, i, PlantParams(m=m, k=k, mu=mu))
    assert len(set(t["cost"][:3].tolist())) == 3
    # the same numbers as simulate --randomize FILE (the scenario's randomization)
    res = simulate_batch(paper_preset("pd-pd").with_flat(kp1=50.0), seeds=[2, 3, 4], config=SimConfig(duration=2.0),
                         scenario=Scenario(randomize=Randomization.from_toml(rz)))
    assert np.array_equal(res.cost, t["cost"][:3])


def test_effect_sweeps_are_identical_whatever_the_chunks(tmp_path: Path) -> None:
    rz = tmp_path / "rz.toml"
    rz.write_text(_RZ_TOML, encoding="utf-8")
    d = SweepDefinition(controller="fuzzy-fuzzy", grid=(GridAxis("delay", 0.0, 1.0, 2), GridAxis("slew_limit",
                        500.0, 3000.0, 3)), fixed=(("sensor_noise_x1", 0.003), ("torque_limit", 60.0)),
                        randomize=str(rz), samples=3, disturbance=Scenario.preset("uniform").disturbance,
                        config=SimConfig(duration=2.0))
    files = []
    for k, chunk in enumerate((None, 1, 7)):
        out = tmp_path / f"c{k}.parquet"
        run_sweep(d, out, chunk_size=chunk)
        files.append(out.read_bytes())
    assert files[0] == files[1] == files[2]


def test_help_shows_every_default(capsys: pytest.CaptureFixture[str]) -> None:
    import re

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    out = capsys.readouterr().out
    # one entry per option: from its line "  --name …" to the next such line, joined
    entries = {m.group(1): " ".join(m.group(0).split())
               for m in re.finditer(r"^  (--[\w-]+)(?:.*\n)(?:(?!  -).*\n)*", out, flags=re.M)}
    for option, default in (("--controller", "fuzzy-fuzzy"), ("--gains", "paper"), ("--plant", "paper"),
                            ("--reference", "step"), ("--seed", "0"), ("--integrator", "euler"), ("--dt", "0.005"),
                            ("--control-period", "0.05"), ("--duration", "10.0"), ("--x0", "zero"),
                            ("--samples", "1"), ("--randomize", "none"), ("--random", "0"), ("--figure", "no figure")):
        assert f"(default: {default})" in entries[option], (option, entries[option])
    for option, text in entries.items():
        if option not in ("--help", "--output", "--overwrite", "--no-progress", "--json"):
            assert "default" in text, (option, text)  # every option with a value states its default
    assert "default 1" not in out
    assert "torque_limit" in out and "sensor_noise_x4" in out
