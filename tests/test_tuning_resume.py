"""Fault injection: a study process killed with SIGKILL resumes without loss or re-runs."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexjoint.tuning import Study, default_space, run_study

SRC = str(Path(__file__).resolve().parents[1] / "src")
SPACE = default_space("pd-pd")


def _count(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=1.0)
        try:
            return int(con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _rows(path: Path) -> list[tuple]:
    con = sqlite3.connect(path)
    try:
        return con.execute(
            "SELECT idx, params, cost, objective, diverged, seed, seeds, costs, created "
            "FROM trials ORDER BY idx").fetchall()
    finally:
        con.close()


def _record(res):
    return (res.params, res.cost.tolist(), res.objective.tolist(), res.diverged.tolist(),
            res.seeds.tolist())


@pytest.mark.parametrize(("tuner", "budget", "kill_at"), [("paper", 16, 7), ("tpe", 150, 40)])
def test_sigkill_then_resume_equals_uninterrupted(tmp_path, tuner, budget, kill_at):
    path = tmp_path / "study.sqlite"
    cmd = [sys.executable, "-m", "flexjoint.tuning.cli", "--controller", "pd-pd", "--study", str(path),
           "--budget", str(budget), "--seed", "11", "--tuner", tuner, "--disturbance", "uniform",
           "--no-progress", "--json"]
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        while _count(path) < kill_at and proc.poll() is None:
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:  # pragma: no cover
            proc.kill()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    before = _rows(path)
    k = len(before)
    assert kill_at <= k < budget, "the study finished before it could be killed"

    # The lock died with the process: resume in this process.
    with Study(path, SPACE, tuner=tuner, seed=11, budget=budget, disturbance="uniform") as st:
        assert st.n_done == k
        resumed = st.run(progress=False)
    after = _rows(path)
    assert after[:k] == before  # nothing lost, nothing re-run (same rows, same timestamps)
    assert len(after) == budget and [r[0] for r in after] == list(range(budget))

    straight = run_study(SPACE, tuner=tuner, seed=11, budget=budget, disturbance="uniform")
    assert _record(resumed) == _record(straight)


@pytest.mark.slow
def test_paper_150_episode_study_is_bit_for_bit_reproducible(tmp_path):
    a = run_study(SPACE, tmp_path / "a.sqlite", tuner="paper", seed=0, budget=150)
    b = run_study(SPACE, tuner="paper", seed=0, budget=150)
    assert _record(a) == _record(b)
    assert a.best_params == b.best_params and a.best_cost == b.best_cost
