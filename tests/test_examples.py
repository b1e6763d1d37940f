"""Run every script in examples/ with small settings, as CI does (STYLE.md)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: Small settings per example, and the figures each writes with ``--output``.
CASES: dict[str, tuple[list[str], list[str]]] = {
    "quickstart.py": (["--reference", "sine"], ["quickstart.png"]),
    "batch_sweep.py": (["--points", "5", "--seeds", "2"], []),
    "user_law.py": (["--episodes", "20"], []),
    "baselines.py": (["--no-sampling"], []),
    "gym_rollout.py": (
        ["--episodes", "1", "--disturbance", "none"], ["gym_rollout.png", "gym_frame.png"]
    ),
}


def run_example(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=300, check=False,
    )


def test_every_example_is_covered() -> None:
    assert {p.name for p in EXAMPLES.glob("*.py")} == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name: str, tmp_path: Path) -> None:
    args, figures = CASES[name]
    if figures:
        args = [*args, "--output", str(tmp_path)]
    proc = run_example(name, *args)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
    for fig in figures:
        assert (tmp_path / fig).is_file(), fig
    if name == "gym_rollout.py":  # the env's return is minus the batch simulator's cost
        lines = proc.stdout.splitlines()
        ret = float(lines[0].split("return ")[1].split(",")[0])
        cost = float(next(ln for ln in lines if "J = " in ln).split("J = ")[1].split()[0])
        assert ret == pytest.approx(-cost, abs=1e-4)
    if name == "user_law.py":  # both user-law paths reproduce the built-in law exactly
        assert proc.stdout.count("identical costs: True") == 2, proc.stdout
