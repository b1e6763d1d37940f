"""The command line: JSON contract, outputs, and bad input (exit 2, one line, no traceback)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexjoint import paper_preset, simulate
from flexjoint.cli import main

SIMULATE_KEYS = {"cost", "diverged", "overshoot_pct", "settling_time_s", "final_error", "peak_torque"}


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)


def test_simulate_json_matches_api(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, ["simulate", "--controller", "pd-pd", "--json"])
    assert data.keys() >= SIMULATE_KEYS
    traj = simulate(paper_preset("pd-pd"))
    assert data["cost"] == traj.cost
    assert data["diverged"] is False
    assert data["peak_torque"] == traj.metrics.peak_torque


def test_simulate_diverged_cost_is_null(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, ["simulate", "--controller", "single-pd", "--json"])
    assert data["diverged"] is True
    assert data["cost"] is None


def test_simulate_uniform_seeded(capsys: pytest.CaptureFixture[str]) -> None:
    a = run_json(capsys, ["simulate", "--disturbance", "uniform", "--seed", "5", "--json"])
    b = run_json(capsys, ["simulate", "--disturbance", "uniform", "--seed", "5", "--json"])
    c = run_json(capsys, ["simulate", "--disturbance", "uniform", "--seed", "6", "--json"])
    assert a == b
    assert a["cost"] != c["cost"]


def test_simulate_output_dir(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    run_json(capsys, ["simulate", "--controller", "fuzzy-fuzzy", "--output", str(out), "--json"])
    for name in ("trajectory.csv", "states.csv", "run.json", "gains.toml", "trajectory.png", "trajectory.svg"):
        assert (out / name).stat().st_size > 0, name
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t", "x1", "x2", "x3", "x4"]
    assert {"x1d", "x3d", "u", "dkp1", "dkd1", "dkp2", "dkd2"} <= set(header)
    assert len((out / "trajectory.csv").read_text().splitlines()) == 201
    # The saved gains file is readable by --gains and gives the same run.
    again = run_json(capsys, ["simulate", "--controller", "fuzzy-fuzzy", "--gains", str(out / "gains.toml"),
                              "--json"])
    assert again["cost"] == simulate(paper_preset("fuzzy-fuzzy")).cost


def test_simulate_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--controller", "pd-pd"]) == 0
    assert "cost J" in capsys.readouterr().out


BAD = [
    (["simulate", "--controller", "nope"], "invalid choice"),
    (["simulate", "--gains", "/does/not/exist.toml"], "not found"),
    (["simulate", "--reference", "triangle"], "invalid choice"),
    (["simulate", "--disturbance", "gaussian"], "invalid choice"),
    (["simulate", "--seed", "-1"], "seed"),
    (["simulate", "--seed", "abc"], "invalid int"),
    (["simulate", "--dt", "0.003"], "whole number"),
    (["simulate", "--dt", "nan"], "dt"),
    (["simulate", "--control-period", "-0.05"], "control_period"),
    (["simulate", "--x0", "nan", "0", "0", "0"], "x0"),
    (["simulate", "--amplitude", "-3", "--disturbance", "uniform"], "amplitude"),
    (["simulate", "--bogus"], "unrecognized"),
    ([], "required"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD)
def test_bad_input_exit_2(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == ""
    assert len(err.splitlines()) == 1, err
    assert err.startswith("flexjoint: error:")
    assert needle in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("kp1 = 1\nkd1 = 1\nkp2 = 1\nkd2 = 1\nbogus = 3\n", "unknown key"),
        ("kp1 = 1\nkd1 = 1\n", "needs kp2, kd2"),
        ("kp1 = [1\n", "not valid TOML"),
        ("kp1 = 'a'\nkd1 = 1\nkp2 = 1\nkd2 = 1\n", "must be a number"),
        ("kp1 = nan\nkd1 = 1\nkp2 = 1\nkd2 = 1\n", "finite"),
        ("kp1 = 1\nkd1 = 1\nkp2 = 1\nkd2 = 1\n[flr1]\nkp = [1]\nkd = [1, 2]\n[flr2]\nkp=[1,2]\nkd=[1,2]\n", "pair"),
        ("kp1 = 1\nkd1 = 1\nkp2 = 1\nkd2 = 1\n[flr1]\nkp = [1, 2]\n[flr2]\nkp=[1,2]\nkd=[1,2]\n", "missing kd"),
    ],
)
def test_bad_gains_file(tmp_path: Path, content: str, needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "g.toml"
    f.write_text(content)
    assert main(["simulate", "--controller", "fuzzy-fuzzy", "--gains", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert needle in err, err


def test_output_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("keep me")
    assert main(["simulate", "--output", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_console_subprocess(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    ok = subprocess.run([sys.executable, "-m", "flexjoint", "simulate", "--controller", "pd-pd", "--json"],
                        capture_output=True, text=True, env=env, check=False)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["diverged"] is False
    bad = subprocess.run([sys.executable, "-m", "flexjoint", "simulate", "--gains", str(tmp_path / "x.toml")],
                         capture_output=True, text=True, env=env, check=False)
    assert bad.returncode == 2
    assert bad.stdout == ""
    assert len(bad.stderr.strip().splitlines()) == 1


def test_ctrl_c_outside_a_running_study_still_says_how_to_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Ctrl-C while a study file is opened or replayed: exit 130, resume hint, no traceback."""
    from flexjoint.tuning.study import Study

    def interrupted_open(self: Study) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(Study, "_open", interrupted_open)
    rc = main(["tune", "--controller", "pd-pd", "--budget", "3", "--study", str(tmp_path / "s.db"),
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 130
    assert err.strip() == "flexjoint: interrupted; rerun the same command to resume"


def test_ctrl_c_in_simulate_has_no_resume_hint(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    import flexjoint.cli as cli

    def interrupted(args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_run_simulate", interrupted)  # bound when main() builds the parser
    assert main(["simulate", "--controller", "pd-pd"]) == 130
    assert capsys.readouterr().err.strip() == "flexjoint: interrupted"
