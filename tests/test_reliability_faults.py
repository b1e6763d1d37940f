"""Reliability under faults: killed and interrupted studies, concurrency, determinism.

* SIGKILL a ``flexjoint tune`` process at random moments — chosen by a seeded NumPy
  generator as "after k more committed episodes", watched by polling the study file
  read-only — and resume it each time: no finished episode is lost, none is duplicated,
  the indices stay contiguous and the final record (parameters, costs, seeds) equals an
  uninterrupted run with the same seed. The default run kills 3 times; the
  ``slow``-marked part kills more than 20 times.
* SIGINT (Ctrl-C) stops cleanly: exit status 130, a message saying how to resume, the
  study intact; rerunning the same command completes it identically.
* Two processes on one study: the second gets a clear error (exit 2) and the first is
  not disturbed (the study holds an exclusive lock).
* Determinism: the same command with the same seed gives byte-identical JSON and CSV
  (figures excepted; the measured timing fields of ``tune`` excepted), across separate
  processes with different hash seeds.

No fixed sleeps and no wall-clock assertions: the only timing is short polling of the
study file and generous hang guards. See ``docs/reliability.md``.
"""

from __future__ import annotations

import contextlib
import csv
import fnmatch
import io
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexjoint.cli import main
from flexjoint.errors import StudyError

SRC = Path(__file__).resolve().parents[1] / "src"
DATA_SUFFIXES = (".json", ".csv", ".toml", ".md", ".txt")
#: Columns of the ``trials`` table that must match between runs (not timings or timestamps).
ROW_COLUMNS = "idx, params, cost, objective, diverged, seed, seeds, costs"
#: Measured durations: the only fields of ``tune`` output that may differ between runs.
TIMING_KEYS = ("wall_time_s", "sim_time_s", "tuner_time_s")
HANG_GUARD_S = 300.0
POLL_S = 0.002
#: What ``reproduce --output DIR`` writes in DIR (as given to ``prepare_output_dir``).
REPRODUCE_WRITES = ("*.csv", "*.png", "*.svg", "report.md", "results.json", "studies/")
GOOD_SPACE = "[bounds]\nkp1 = [45.0, 60.0]\nkd1 = [8.0, 12.0]\nkp2 = [135.0, 150.0]\nkd2 = [7.0, 10.0]\n"


def _env(hash_seed: str = "0") -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(SRC), "PYTHONHASHSEED": hash_seed}


def _run(args: list[str], cwd: Path, hash_seed: str = "0") -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, env=_env(hash_seed),
                          cwd=cwd, check=False, timeout=HANG_GUARD_S)


def _spawn(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "flexjoint", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env(), cwd=cwd)


def _data_files(root: Path) -> dict[str, bytes]:
    """JSON/CSV/TOML/Markdown files under ``root`` with their bytes (figures excluded)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.suffix in DATA_SUFFIXES}


def _all_names(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


# ------------------------------------------------------------------ study helpers

def tune_argv(study: Path, budget: int, seed: int = 5, *extra: str) -> list[str]:
    return ["tune", "--controller", "pd-pd", "--tuner", "paper", "--seed", str(seed), "--budget", str(budget),
            "--study", str(study), "--no-progress", "--json", *extra]


def committed(db: Path) -> int:
    """Committed episodes, read through a read-only connection (-1 if not readable yet)."""
    if not db.exists():
        return -1
    try:
        conn = sqlite3.connect(db.resolve().as_uri() + "?mode=ro", uri=True, timeout=0.05)
        try:
            return int(conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        finally:
            conn.close()
    except sqlite3.Error:
        return -1


def trial_rows(db: Path) -> list[tuple[Any, ...]]:
    conn = sqlite3.connect(db.resolve().as_uri() + "?mode=ro", uri=True)
    try:
        return conn.execute(f"SELECT {ROW_COLUMNS} FROM trials ORDER BY idx").fetchall()
    finally:
        conn.close()


def integrity(db: Path) -> str:
    conn = sqlite3.connect(db.resolve().as_uri() + "?mode=ro", uri=True)
    try:
        return str(conn.execute("PRAGMA integrity_check").fetchone()[0])
    finally:
        conn.close()


def lock_holder(db: Path) -> str:
    try:
        return db.with_name(db.name + ".lock").read_text(encoding="ascii").strip()
    except OSError:
        return ""


def wait_for(proc: subprocess.Popen[bytes], cond: Callable[[], bool]) -> bool:
    """Poll until ``cond()`` or the process ends; True if ``cond()`` held while it ran."""
    deadline = time.monotonic() + HANG_GUARD_S
    while proc.poll() is None:
        if cond():
            return True
        if time.monotonic() > deadline:  # hang guard, not a timing assertion
            proc.kill()
            pytest.fail("tune process hung")
        time.sleep(POLL_S)
    return False


def strip_timing(obj: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in obj.items() if k not in (*TIMING_KEYS, "study")}


def check_rows(rows: list[tuple[Any, ...]], reference: list[tuple[Any, ...]]) -> None:
    """Contiguous indices 0…n-1, no duplicates, and a prefix of the reference record."""
    idx = [r[0] for r in rows]
    assert idx == list(range(len(rows)))
    assert rows == reference[: len(rows)]


def reference_run(tmp: Path, budget: int, seed: int, capsys: pytest.CaptureFixture[str],
                  *extra: str) -> tuple[list[tuple[Any, ...]], dict[str, Any]]:
    """An uninterrupted in-process run: (trial rows, --json output)."""
    db = tmp / f"reference-{seed}-{budget}.db"
    capsys.readouterr()
    assert main(tune_argv(db, budget, seed, *extra)) == 0
    out = json.loads(capsys.readouterr().out)
    rows = trial_rows(db)
    assert len(rows) == budget
    return rows, out


def kill_moments(seed: int, n_kills: int) -> list[int]:
    """Kill moments as "after k more committed episodes"; k = 0 kills as soon as the study is open."""
    return [int(k) for k in np.random.default_rng(seed).integers(0, 4, size=n_kills)]


def budget_for(increments: list[int]) -> int:
    """Enough episodes that every kill happens before the study ends (polling may overshoot by one)."""
    return sum(increments) + len(increments) + 4


DEFAULT_KILLS = kill_moments(20240607, 3)
DEFAULT_BUDGET, DEFAULT_SEED = max(12, budget_for(DEFAULT_KILLS)), 5


@pytest.fixture(scope="module")
def default_reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[tuple[Any, ...]], dict[str, Any]]:
    """The uninterrupted run the default kill and Ctrl-C tests compare with."""
    db = tmp_path_factory.mktemp("reference") / "reference.db"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(tune_argv(db, DEFAULT_BUDGET, DEFAULT_SEED)) == 0
    rows = trial_rows(db)
    assert len(rows) == DEFAULT_BUDGET
    return rows, json.loads(buf.getvalue())


# ============================================================ SIGKILL at random moments

def kill_and_resume(tmp: Path, budget: int, seed: int, increments: list[int],
                    reference: list[tuple[Any, ...]], *extra: str, step: int = 1) -> tuple[int, dict[str, Any]]:
    """Run ``tune`` in subprocesses, SIGKILL each at a random moment, then resume to the end.

    ``step`` is the number of episodes the tuner commits per transaction: after every
    kill the stored count must be a whole number of them (a transaction is all or nothing).
    Returns the number of kills and the ``--json`` output of the run that finished.
    """
    db = tmp / "killed.db"
    argv = tune_argv(db, budget, seed, *extra)
    kills = 0
    final: dict[str, Any] | None = None
    for inc in [*increments, None]:
        if inc is None:  # last run: resume to the end (in this process: the imports are paid already)
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                assert main(argv) == 0
            final = json.loads(buf.getvalue())
            break
        proc = _spawn(argv, tmp)
        before = max(committed(db), 0)
        if inc == 0:
            alive = wait_for(proc, lambda p=proc: lock_holder(db) == str(p.pid))
        else:
            alive = wait_for(proc, lambda t=before + inc: committed(db) >= t)
        if not alive:  # finished before the chosen moment
            out, err = proc.communicate()
            assert proc.returncode == 0, err.decode()
            final = json.loads(out)
            break
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
        assert proc.returncode == -signal.SIGKILL
        kills += 1
        rows = trial_rows(db) if db.exists() else []
        assert len(rows) >= before, "a finished episode was lost"
        assert len(rows) % step == 0, f"part of a transaction was kept: {len(rows)} rows"
        check_rows(rows, reference)
    assert final is not None
    rows = trial_rows(db)
    assert len(rows) == budget
    check_rows(rows, reference)
    assert integrity(db) == "ok"
    return kills, final


def test_sigkill_then_resume_equals_uninterrupted(tmp_path: Path, default_reference: Any) -> None:
    reference, ref_json = default_reference
    kills, final = kill_and_resume(tmp_path, DEFAULT_BUDGET, DEFAULT_SEED, DEFAULT_KILLS, reference)
    assert kills == len(DEFAULT_KILLS) == 3
    assert strip_timing(final) == strip_timing(ref_json)
    assert final["episodes"] == DEFAULT_BUDGET and final["interrupted"] is False


@pytest.mark.slow
def test_sigkill_many_times_paper_tuner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    moments = kill_moments(7, 12)
    budget = budget_for(moments)
    reference, ref_json = reference_run(tmp_path, budget, 11, capsys)
    kills, final = kill_and_resume(tmp_path, budget, 11, moments, reference)
    assert kills == len(moments) == 12
    assert strip_timing(final) == strip_timing(ref_json)


@pytest.mark.slow
def test_sigkill_noisy_repeated_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Uniform disturbance, two repeats per parameter set: the seeds survive kills too."""
    extra = ("--disturbance", "uniform", "--repeats", "2")
    moments = kill_moments(99, 5)
    budget = budget_for(moments)
    reference, ref_json = reference_run(tmp_path, budget, 3, capsys, *extra)
    kills, final = kill_and_resume(tmp_path, budget, 3, moments, reference, *extra)
    assert kills == len(moments) == 5
    assert strip_timing(final) == strip_timing(ref_json)


#: Episodes the ``de`` tuner asks (and the study commits) at once: popsize 15 x 4 free gains.
DE_GENERATION = 15 * 4


@pytest.mark.slow
def test_sigkill_de_tuner_commits_whole_generations(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``de`` commits a whole generation (60 episodes) in one transaction.

    Killed at random moments (after k = 0 … 3 more committed generations), the study
    keeps every committed generation and never part of one; the resumed record and the
    ``--json`` summary equal an uninterrupted run.
    """
    extra = ("--tuner", "de")
    generations = kill_moments(4242, 6)
    moments = [k * DE_GENERATION for k in generations]
    budget = DE_GENERATION * (sum(generations) + len(generations) + 2)
    reference, ref_json = reference_run(tmp_path, budget, 13, capsys, *extra)
    kills, final = kill_and_resume(tmp_path, budget, 13, moments, reference, *extra, step=DE_GENERATION)
    assert kills == len(moments) == 6
    assert strip_timing(final) == strip_timing(ref_json)
    assert final["tuner"] == "de" and final["episodes"] == budget


# ============================================================ SIGINT (Ctrl-C)

def test_sigint_stops_cleanly_and_resumes(tmp_path: Path, default_reference: Any,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    budget = DEFAULT_BUDGET
    reference, ref_json = default_reference
    db = tmp_path / "interrupted.db"
    argv = tune_argv(db, budget, DEFAULT_SEED)
    proc = _spawn(argv, tmp_path)
    assert wait_for(proc, lambda: committed(db) >= 3), "finished before Ctrl-C"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=HANG_GUARD_S)
    text = err.decode()
    assert proc.returncode == 130, text
    assert "rerun the same command to resume" in text
    assert "Traceback" not in text
    assert out, text
    assert json.loads(out)["interrupted"] is True
    assert integrity(db) == "ok"
    rows = trial_rows(db)
    assert 3 <= len(rows) < budget
    check_rows(rows, reference)
    assert lock_holder(db) == ""  # released cleanly
    # the same command resumes and completes identically
    assert main(argv) == 0
    assert strip_timing(json.loads(capsys.readouterr().out)) == strip_timing(ref_json)
    assert trial_rows(db) == reference


# ============================================================ two processes, one study

def test_second_process_on_an_open_study_gets_a_clear_error(tmp_path: Path) -> None:
    """This process holds the study open; ``flexjoint tune`` on it in another process is refused."""
    from flexjoint.tuning import Study, default_space

    db = tmp_path / "shared.db"
    with Study(db, default_space("pd-pd"), tuner="paper", seed=2, budget=3) as held:
        before = db.read_bytes()
        res = _run(tune_argv(db, 3, 2), tmp_path)
        err = res.stderr.decode()
        assert res.returncode == 2, err
        assert res.stdout == b""
        assert err.count("\n") == 1 and err.startswith("flexjoint: error: ")
        assert "open in another process" in err and f"pid {os.getpid()}" in err
        assert "Traceback" not in err
        assert db.read_bytes() == before
        result = held.run(progress=False)  # the holder is not disturbed
    assert result.episodes == 3
    assert [r[0] for r in trial_rows(db)] == [0, 1, 2]


@pytest.mark.slow
def test_second_process_while_the_first_is_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "shared.db"
    argv = tune_argv(db, 1000, 2)
    first = _spawn(argv, tmp_path)
    try:
        assert wait_for(first, lambda: committed(db) >= 1)
        capsys.readouterr()
        assert main(argv) == 2
        cap = capsys.readouterr()
        assert cap.out == ""
        assert cap.err.count("\n") == 1 and cap.err.startswith("flexjoint: error: ")
        assert "open in another process" in cap.err and f"pid {first.pid}" in cap.err
        # the first process is not disturbed: it keeps committing
        n = committed(db)
        assert wait_for(first, lambda: committed(db) > n)
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=HANG_GUARD_S)
    assert first.returncode == 130
    assert integrity(db) == "ok"
    rows = trial_rows(db)
    assert [r[0] for r in rows] == list(range(len(rows)))


def test_second_study_object_in_one_process_is_refused(tmp_path: Path) -> None:
    from flexjoint.tuning import Study, default_space

    db = tmp_path / "s.db"
    with Study(db, default_space("pd-pd"), tuner="random", budget=2), \
            pytest.raises(StudyError, match="open in another process"):
        Study(db, default_space("pd-pd"), tuner="random", budget=2)
    with Study(db, default_space("pd-pd"), tuner="random", budget=2) as again:  # released on close
        assert again.n_done == 0


# ============================================================ determinism

def test_simulate_output_is_byte_identical(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``simulate --output DIR --json`` twice (same path; in this process, then a fresh one): same bytes."""
    out = tmp_path / "run"
    argv = ["simulate", "--controller", "fuzzy-fuzzy", "--disturbance", "uniform", "--seed", "12345",
            "--reference", "sine", "--output", str(out), "--json"]
    assert main(argv) == 0
    first = (capsys.readouterr().out.encode(), _data_files(out), _all_names(out))
    shutil.rmtree(out)
    res = _run(argv, tmp_path, "2")
    assert res.returncode == 0, res.stderr
    second = (res.stdout, _data_files(out), _all_names(out))
    assert set(first[1]) >= {"trajectory.csv", "states.csv", "run.json", "gains.toml"}
    assert first == second


ANALYZE_ARGV = ["analyze", "--controller", "fuzzy-fuzzy", "--set-point", "0.7", "--json"]


def test_analyze_json_is_byte_identical(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(ANALYZE_ARGV) == 0
    first = capsys.readouterr().out
    assert main(ANALYZE_ARGV) == 0
    assert capsys.readouterr().out == first
    assert main(["analyze", "--controller", "pd-pd", "--json"]) == 0
    assert capsys.readouterr().out != first


@pytest.mark.slow
def test_analyze_json_is_byte_identical_across_processes(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A fresh process with another hash seed (SymPy builds the formulas anew) gives the same bytes."""
    assert main(ANALYZE_ARGV) == 0
    first = capsys.readouterr().out.encode()
    seed = "12" if os.environ.get("PYTHONHASHSEED") == "11" else "11"
    other = _run(ANALYZE_ARGV, tmp_path, seed)
    assert other.returncode == 0
    assert other.stdout == first


def _csv_without_timing(data: bytes) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
    keep = [i for i, name in enumerate(rows[0]) if name not in TIMING_KEYS]
    return [[r[i] for i in keep] for r in rows]


def _without_measured(obj: dict[str, Any]) -> dict[str, Any]:
    """The ``--json`` object without its measured durations (the keys ending in ``_time_s``)."""
    return {k: v for k, v in obj.items() if not k.endswith("_time_s")}


def test_tune_outputs_are_identical_for_the_same_command(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """``tune --json --export --gains-out`` twice from scratch: the CSV and TOML are the same
    bytes; the JSON is the same but for the measured durations (``*_time_s``)."""
    space = tmp_path / "space.toml"
    space.write_text(GOOD_SPACE, encoding="utf-8")
    db, export, gains = tmp_path / "s.db", tmp_path / "episodes.csv", tmp_path / "best.toml"
    timed = tmp_path / "timed.csv"
    argv = tune_argv(db, 8, 21, "--space", str(space), "--disturbance", "uniform", "--export", str(export),
                     "--gains-out", str(gains))
    runs = []
    for _ in range(2):
        for p in (db, export, gains):
            p.unlink(missing_ok=True)
        capsys.readouterr()
        assert main(argv) == 0
        out = json.loads(capsys.readouterr().out)
        runs.append((out, export.read_bytes(), gains.read_bytes(), trial_rows(db)))
    (j1, e1, g1, r1), (j2, e2, g2, r2) = runs
    assert j1["best_cost"] is not None
    assert sorted(set(j1) - set(_without_measured(j1))) == sorted(TIMING_KEYS)
    assert _without_measured(j1) == _without_measured(j2)
    assert e1 == e2  # the default export has no timing columns: byte-identical
    assert not set(TIMING_KEYS) & set(e1.decode("utf-8").splitlines()[0].split(","))
    assert g1 == g2
    assert r1 == r2
    # resuming a finished study reproduces the same answer without running anything
    capsys.readouterr()
    assert main(argv) == 0
    assert _without_measured(json.loads(capsys.readouterr().out)) == _without_measured(j1)
    assert trial_rows(db) == r1
    assert export.read_bytes() == e1
    # --export-timing adds the measured columns, and only they differ from the default export
    capsys.readouterr()
    assert main([*argv, "--export", str(timed), "--export-timing"]) == 0
    capsys.readouterr()
    header = timed.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert [c for c in header if c in TIMING_KEYS] == list(TIMING_KEYS)
    assert _csv_without_timing(timed.read_bytes()) == _csv_without_timing(e1)


def _without_timing(obj: Any) -> Any:
    """Drop measured durations (``timing_s``, ``*_time_s``) anywhere in a JSON object."""
    if isinstance(obj, dict):
        return {k: _without_timing(v) for k, v in obj.items()
                if k != "timing_s" and not k.endswith("_time_s")}
    if isinstance(obj, list):
        return [_without_timing(v) for v in obj]
    return obj


def _report_without_timing(data: bytes) -> list[str]:
    return [line for line in data.decode("utf-8").splitlines() if " took " not in line]


@pytest.mark.slow
def test_reproduce_quick_is_deterministic(tmp_path: Path) -> None:
    """``reproduce --quick`` twice, same command and path (fresh process each).

    The first run tunes from scratch; the second finds the studies and resumes them
    (nothing to re-tune) and recomputes everything else. Tables (CSV) are
    byte-identical; ``results.json`` and ``report.md`` are identical but for the
    measured durations.
    """
    out = tmp_path / "results"
    argv = ["reproduce", "--quick", "--output", str(out), "--seed", "1", "--no-progress"]
    runs = []
    studies = []
    victims: dict[Path, bytes] = {}
    for hash_seed in ("3", "4"):
        if victims == {} and out.exists():
            # every top-level entry the first run wrote is one prepare_output_dir covers
            names = [p.name for p in out.iterdir()]
            assert names and all(any(fnmatch.fnmatchcase(n, pat.rstrip("/")) for pat in REPRODUCE_WRITES)
                                 for n in names), names
            # links planted where the second run writes are replaced, not followed
            for name in ("results.json", "report.md", "tuned_values.csv", "step_x1.png"):
                victim = tmp_path / f"victim-{name}"
                victim.write_bytes((out / name).read_bytes())
                victims[victim] = victim.read_bytes()
                (out / name).unlink()
                (out / name).symlink_to(victim)
        res = _run(argv, tmp_path, hash_seed)
        assert res.returncode == 0, res.stderr.decode()
        runs.append(_data_files(out))
        studies.append({str(p.relative_to(out)): trial_rows(p) for p in sorted((out / "studies").rglob("*"))
                        if p.is_file() and p.suffix in (".sqlite", ".db")})
    a, b = runs
    assert victims and all(v.read_bytes() == data for v, data in victims.items())
    assert not any(p.is_symlink() for p in out.rglob("*"))
    assert "results.json" in a and "report.md" in a
    assert sorted(a) == sorted(b)
    assert studies[0] and studies[0] == studies[1]  # resumed, not re-tuned
    assert _without_timing(json.loads(a["results.json"])) == _without_timing(json.loads(b["results.json"]))
    assert _report_without_timing(a["report.md"]) == _report_without_timing(b["report.md"])
    csvs = [n for n in a if n.endswith(".csv")]
    assert csvs
    for name in csvs:
        assert a[name] == b[name], name
