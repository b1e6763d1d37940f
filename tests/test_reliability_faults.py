"""Reliability under faults (issue 7): killed and interrupted studies, concurrency, determinism.

* Determinism: the same command with the same seed gives byte-identical JSON and CSV
  (figures excepted), across separate processes with different hash seeds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flexjoint.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"
DATA_SUFFIXES = (".json", ".csv", ".toml", ".md", ".txt")


def _env(hash_seed: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(SRC), "PYTHONHASHSEED": hash_seed}


def _run(args: list[str], cwd: Path, hash_seed: str = "0", **kw: object) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, env=_env(hash_seed),
                          cwd=cwd, check=False, timeout=600, **kw)  # type: ignore[call-overload, no-any-return]


def _data_files(root: Path) -> dict[str, bytes]:
    """JSON/CSV/TOML/Markdown files under ``root`` with their bytes (figures excluded)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.suffix in DATA_SUFFIXES}


def _all_names(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


# ============================================================ determinism

def test_simulate_output_is_byte_identical_across_processes(tmp_path: Path) -> None:
    """``simulate --output DIR --json`` twice (same path, fresh process each): same bytes."""
    out = tmp_path / "run"
    argv = ["simulate", "--controller", "fuzzy-fuzzy", "--disturbance", "uniform", "--seed", "12345",
            "--reference", "sine", "--output", str(out), "--json"]
    runs = []
    for hash_seed in ("1", "2"):
        if out.exists():
            shutil.rmtree(out)
        res = _run(argv, tmp_path, hash_seed)
        assert res.returncode == 0, res.stderr
        runs.append((res.stdout, _data_files(out), _all_names(out)))
    (out1, files1, names1), (out2, files2, names2) = runs
    assert out1 == out2
    assert names1 == names2
    assert set(files1) >= {"trajectory.csv", "states.csv", "run.json", "gains.toml"}
    assert files1 == files2


def test_simulate_in_process_equals_subprocess(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["simulate", "--controller", "pd-fuzzy", "--disturbance", "uniform", "--redraw", "control",
            "--seed", "3", "--json"]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert main(argv) == 0
    assert capsys.readouterr().out == first
    res = _run(argv, tmp_path, "7")
    assert res.returncode == 0
    assert res.stdout.decode() == first


def test_analyze_json_is_byte_identical(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["analyze", "--controller", "fuzzy-fuzzy", "--set-point", "0.7", "--json"]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert main(argv) == 0
    assert capsys.readouterr().out == first
    a = _run(argv, tmp_path, "11")
    b = _run(argv, tmp_path, "12")
    assert a.returncode == b.returncode == 0
    assert a.stdout == b.stdout == first.encode()
