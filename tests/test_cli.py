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


# ---- --help: every default shown; reference parameters -----------------------------------
import argparse  # noqa: E402
import math  # noqa: E402

from flexjoint import Disturbance, Reference, SimConfig  # noqa: E402
from flexjoint.cli import build_parser  # noqa: E402


def _subparser(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("command", ["simulate", "analyze", "tune", "reproduce", "benchmark"])
def test_help_shows_every_default(command: str) -> None:
    parser = _subparser(command)
    formatter = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._StoreTrueAction)) or action.required:
            continue
        text = formatter._expand_help(action) if action.help else ""
        assert text, f"{command} {action.option_strings} has no help text"
        assert "(default: " in text, f"{command} {action.option_strings}: {text!r}"
    if command == "reproduce":
        tuning = next(a for a in parser._actions if "--tuning-disturbance" in a.option_strings)
        assert tuning.help and "uniform" in tuning.help


def test_help_names_the_controller_defaults_and_the_figure_formats(capsys: pytest.CaptureFixture[str]) -> None:
    for command, default in (("simulate", "fuzzy-fuzzy"), ("analyze", "pd-pd")):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert f"controller (default: {default})" in text
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "trajectory.png and trajectory.svg" in text
    for option in ("--ref-amplitude", "--ref-frequency", "--ref-phase", "--ref-switch-time", "--ref-period",
                   "--ref-start", "--ref-start-time", "--ref-move-time"):
        assert option in text


@pytest.mark.parametrize(("argv", "reference"), [
    (["--reference", "sine", "--ref-amplitude", "0.5", "--ref-frequency", "2", "--ref-phase", "0.3"],
     Reference("sine", 0.5, omega=2.0, phase=0.3)),
    (["--reference", "square", "--ref-amplitude", "0.8", "--ref-period", "3"], Reference("square", 0.8, period=3.0)),
    (["--ref-amplitude", "-0.5", "--ref-switch-time", "4"], Reference("step", -0.5, switch_time=4.0)),
    (["--ref-switch-time", "inf"], Reference("step", switch_time=math.inf)),
    (["--reference", "quintic", "--ref-amplitude", "0.8", "--ref-start", "0.1", "--ref-start-time", "0.5",
      "--ref-move-time", "3"], Reference("quintic", 0.8, start=0.1, t_start=0.5, move_time=3.0)),
])
def test_reference_options_give_that_reference(argv: list[str], reference: Reference,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, ["simulate", "--controller", "pd-pd", *argv, "--json"])
    assert data["cost"] == simulate(paper_preset("pd-pd"), reference=reference).cost


def test_long_episode_keeps_the_step_on(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--duration 60``: the default step's switch time follows the duration (no hidden 10 s pulse)."""
    run_json(capsys, ["simulate", "--controller", "pd-pd", "--duration", "60", "--output", str(tmp_path / "o"),
                      "--json"])
    with (tmp_path / "o" / "trajectory.csv").open(encoding="utf-8") as fh:
        rows = list(__import__("csv").DictReader(fh))
    assert len(rows) == 1200 and {float(r["x1d"]) for r in rows} == {1.0}
    run = json.loads((tmp_path / "o" / "run.json").read_text(encoding="utf-8"))
    assert run["reference"]["switch_time"] == 60.0
    long = simulate(paper_preset("pd-pd"), reference=Reference("step", switch_time=math.inf),
                    config=SimConfig(duration=60.0))
    assert run["metrics"]["cost"] == long.cost
    # an explicit pulse is still available
    pulse = run_json(capsys, ["simulate", "--controller", "pd-pd", "--duration", "60", "--ref-switch-time", "10",
                              "--json"])
    assert pulse["cost"] > 1.5 * long.cost  # the return to 0 at 10 s is a second transient


@pytest.mark.parametrize(("argv", "needle"), [
    (["--ref-frequency", "2"], "--ref-frequency applies to --reference sine, not step"),
    (["--reference", "sine", "--ref-period", "2"], "--ref-period applies to --reference square"),
    (["--reference", "square", "--ref-switch-time", "2"], "--ref-switch-time applies to --reference step"),
    (["--ref-switch-time", "nan"], "--ref-switch-time"),
    (["--ref-switch-time=-inf"], "switch_time must be finite"),
    (["--ref-amplitude", "inf"], "amplitude must be finite"),
    (["--reference", "square", "--ref-period", "0"], "period must be positive"),
    (["--amplitude", "3"], "--amplitude sets the disturbance amplitude, but --disturbance is none"),
])
def test_inapplicable_or_bad_reference_and_disturbance_options(argv: list[str], needle: str,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_tune_takes_reference_options_and_refuses_a_lone_amplitude(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["tune", "--controller", "pd-pd", "--tuner", "random", "--budget", "2", "--no-progress", "--json"]
    assert main([*argv, "--study", str(tmp_path / "a.db"), "--amplitude", "4"]) == 2
    assert "--disturbance is none" in capsys.readouterr().err
    assert not (tmp_path / "a.db").exists()
    data = run_json(capsys, [*argv, "--study", str(tmp_path / "b.db"), "--reference", "sine",
                             "--ref-amplitude", "0.5", "--ref-frequency", "2"])
    assert data["config"]["reference"] == Reference("sine", 0.5, omega=2.0).to_dict()
    data = run_json(capsys, [*argv, "--study", str(tmp_path / "c.db"), "--ref-switch-time", "inf",
                             "--disturbance", "uniform", "--amplitude", "4"])
    assert data["config"]["reference"]["switch_time"] is None
    assert data["config"]["disturbance"] == Disturbance("uniform", 4.0).to_dict()
    # the stored study resumes with the same options (inf round-trips through the file)
    again = run_json(capsys, [*argv, "--study", str(tmp_path / "c.db"), "--ref-switch-time", "inf",
                              "--disturbance", "uniform", "--amplitude", "4"])
    assert again["best_cost"] == data["best_cost"] and again["episodes"] == 2
